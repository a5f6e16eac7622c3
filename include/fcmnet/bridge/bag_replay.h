#pragma once
/// @file bag_replay.h
/// Offline replay of a recorded team run: reads a rosbag holding the robots' observations
/// (`robot_<i>/observation`), inboxes (`robot_<i>/fcmnet/inbox`) and step reports
/// (`robot_<i>/fcmnet/step`), feeds each robot's observation and the messages it actually used
/// through the same per-robot inference (fcmnet::RobotStep) and compares the decisions with the
/// recorded ones. Needs no master.
///
///   rosbag record -O run.bag -e '/robot_[0-9]+/(observation|fcmnet/inbox|fcmnet/step|action)'
///   rosrun fcmnet replay_bag_node _bag:=run.bag _weights:=models/fcmnet.safetensors _robots:=5

#include <string>
#include <vector>

#include "fcmnet/ChannelMessage.h"
#include "fcmnet/bridge/policy_node.h"

namespace fcmnet::bridge {

struct ReplayReport {
  int robot = 0;
  int steps = 0;       ///< steps replayed (complete: observation, report, every used message)
  int incomplete = 0;  ///< steps skipped because something was missing from the bag
  int action_mismatches = 0;
  double max_abs_logit_error = 0.0;
};

/// Whether robot `robot`'s policy node accepted a recorded inbox message, as replayBag counts it:
/// well-formed for `config` (validateChannelMessage) and published by the peer node it claims to
/// be (`caller_id`, the publisher's node name, against `options.peer_node_name`).
bool acceptedInboxMessage(const fcmnet::ChannelMessage& msg, const std::string& caller_id,
                          const PolicyNodeOptions& options, const ModelConfig& config, int robot);

/// Replays robot `robot` of the bag (the model and step-key options as given to the robot's policy
/// node; only the model fields and seed are used). Inbox messages not published by the expected
/// peer node (spoofed) are ignored, as the node ignored them. @throw std::runtime_error on an
/// unreadable bag.
ReplayReport replayBag(const std::string& bag_path, const PolicyNodeOptions& options, int robot);

}  // namespace fcmnet::bridge
