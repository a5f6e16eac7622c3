#pragma once
/// @file ros_test_util.h
/// Helpers shared by the rostest nodes under test/ros.

#include <ros/ros.h>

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

}  // namespace fcmnet::test
