#pragma once
/// @file ros_test_util.h
/// Helpers shared by the rostest nodes under test/ros.

#include <ros/network.h>
#include <ros/ros.h>
#include <xmlrpcpp/XmlRpcClient.h>

#include <string>

namespace fcmnet::test {

/// Polls `pred` every 10 ms (wall clock: the launches use simulated time) until it is true or
/// `timeout_s` passed; returns its last value. The caller does its own locking inside `pred`.
template <typename Pred>
bool waitFor(Pred pred, double timeout_s) {
  const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(timeout_s);
  while (ros::ok() && ros::WallTime::now() < until) {
    if (pred()) return true;
    ros::WallDuration(0.01).sleep();
  }
  return pred();
}

/// The pid of a node, asked through its XML-RPC API (getPid); -1 when it is not there.
inline int nodePid(const std::string& name) {
  XmlRpc::XmlRpcValue args, result, payload;
  args[0] = ros::this_node::getName();
  args[1] = name;
  if (!ros::master::execute("lookupNode", args, result, payload, false)) return -1;
  const std::string uri = static_cast<std::string>(payload);
  std::string host;
  uint32_t port = 0;
  if (!ros::network::splitURI(uri, host, port)) return -1;
  XmlRpc::XmlRpcClient client(host.c_str(), static_cast<int>(port), "/");
  XmlRpc::XmlRpcValue a, res;
  a[0] = ros::this_node::getName();
  if (!client.execute("getPid", a, res) || res.getType() != XmlRpc::XmlRpcValue::TypeArray ||
      res.size() < 3)
    return -1;
  return static_cast<int>(res[2]);
}

}  // namespace fcmnet::test
