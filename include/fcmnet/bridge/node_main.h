#pragma once
/// @file node_main.h
/// The few lines every node's main() shares: init, build the node from its `~` parameters (which
/// throws on a bad value), spin, and turn an exception into ROS_FATAL and a non-zero exit.

#include <ros/ros.h>

#include <exception>
#include <functional>
#include <string>

namespace fcmnet::bridge {

/// `body` constructs and runs the node; it returns the exit status.
inline int runNode(int argc, char** argv, const std::string& name,
                   const std::function<int(ros::NodeHandle&, ros::NodeHandle&)>& body) {
  ros::init(argc, argv, name);
  ros::NodeHandle nh;
  ros::NodeHandle pnh("~");
  try {
    return body(nh, pnh);
  } catch (const std::exception& e) {
    ROS_FATAL("%s: %s", ros::this_node::getName().c_str(), e.what());
    return 1;
  }
}

}  // namespace fcmnet::bridge
