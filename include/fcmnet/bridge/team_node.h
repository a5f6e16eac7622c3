#pragma once
/// @file team_node.h
/// team_node: the world and every robot's policy node in one process (team.launch
/// single_process:=true; docs/design.md §5). Each robot is still its own PolicyNode with its own
/// parameters (/robot_<i>/policy/*, where policy_node would read them) and topics; what changes
/// is the transport: every message between them is handed over in-process (a shared pointer, no
/// serialization, no socket) and handled on one team thread (team_queue.h), so a control step
/// costs the cells plus a queue push per hop instead of a TCPROS hop per message. The world's
/// parameters are the node's own (~robots, ~seed, ... as world_node's). Observers (rviz, rosbag,
/// tests) still see every topic over TCPROS.

#include <ros/ros.h>

#include <memory>
#include <string>
#include <vector>

#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/bridge/world_node.h"

namespace fcmnet::bridge {

struct TeamNodeOptions {
  WorldNodeOptions world;                 ///< the node's own parameters, on the team queue
  std::vector<PolicyNodeOptions> robots;  ///< [i]: /robot_<i>/policy/*, peers in process

  /// Every robot's options before anything starts, so that a bad value stops the node first: the
  /// world's from `pnh`, robot i's from `nh`'s robot_<i>/policy (~callbacks defaults to team
  /// there). @throw std::invalid_argument naming the parameter: a robot without parameters, or
  /// one whose ~robots differs from the world's.
  static TeamNodeOptions fromParams(ros::NodeHandle& nh, ros::NodeHandle& pnh);
};

class TeamNode {
 public:
  /// Starts every robot side by side (each waits for its peers' inboxes while it starts), then
  /// the world. @throw std::runtime_error naming the robot that failed to start.
  TeamNode(ros::NodeHandle nh, const TeamNodeOptions& options);
  /// The world's episodes (WorldNode::run).
  void run() { world_->run(); }
  std::string summaryJson() const { return world_->summaryJson(); }

 private:
  std::vector<std::unique_ptr<PolicyNode>> robots_;
  std::unique_ptr<WorldNode> world_;  ///< stops before the robots
};

/// team_node's main body: reads the options, spins the process's other callbacks (services,
/// weights, the world's) on two threads, runs the team and prints the world's summary.
int runTeamNode(ros::NodeHandle& nh, ros::NodeHandle& pnh);

}  // namespace fcmnet::bridge
