#pragma once
/// @file world_markers.h
/// The world node's rviz markers, built from a plain snapshot of the world (sim::WorldSnapshot)
/// and the robots' latest step reports: a sphere per robot, a disc per goal (the success
/// radius), a line from each robot to its goal, the messages of the last reported step (a line
/// from sender to receiver per channel, green when it flowed, red when it was lost) and a status
/// text. Needs no node; tested in test/unit/test_bridge_world_markers.cpp.

#include <ros/time.h>
#include <visualization_msgs/MarkerArray.h>

#include <string>
#include <vector>

#include "fcmnet/PolicyStep.h"
#include "fcmnet/sim/world_stepper.h"

namespace fcmnet::bridge {

/// The markers of `world` in `frame` at `stamp`. `reports[i]`: robot i's latest fcmnet/PolicyStep
/// (null: none yet; a report whose predecessor and status differ in size draws nothing).
visualization_msgs::MarkerArray worldMarkers(
    const sim::WorldSnapshot& world, const std::vector<fcmnet::PolicyStep::ConstPtr>& reports,
    const std::string& frame, const ros::Time& stamp);

}  // namespace fcmnet::bridge
