#pragma once
/// @file bag_replay.h
/// Offline replay of a recorded team run: reads a rosbag holding the robots' observations
/// (`robot_<i>/observation`), inboxes (`robot_<i>/fcmnet/inbox`) and step reports
/// (`robot_<i>/fcmnet/step`), possibly under the team's namespace, recorded from policy nodes or
/// from team_node; feeds each robot's observation and the messages it actually used through the
/// same per-robot inference (fcmnet::RobotStep) and compares the decisions with the recorded
/// ones. Which inbox messages the robot accepted is decided by the policy node's own rule
/// (fcmnet::checkChainMessage). Needs no master. Tested in test/unit/test_bridge_bag_replay.cpp.
///
///   rosbag record -O run.bag -e '(/.*)?/robot_[0-9]+/(observation|fcmnet/(inbox|step)|action)'
///   rosrun fcmnet replay_bag_node run.bag weights:=models/fcmnet.safetensors robots:=5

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
  /// How the recorded team named its nodes (found in the bag; see recordedTeam).
  std::string team_prefix = "/";
  bool peers_in_process = false;
};

/// The caller ids robot `robot`'s peers published from in a recorded run, as its policy node
/// expected them (fcmnet::peerCallerId). `team_prefix`: the namespace before robot_<i>/ in the
/// bag's topics ("/" or e.g. "/team/"). The robots ran in one process (team_node) when
/// `options.peers_in_process` says so or when the node that published robot `robot`'s step reports
/// (`report_caller_id`) also published its observations (`observation_caller_id`: team_node's
/// world); that node's name is then every peer's caller id.
std::vector<std::string> recordedPeerCallerIds(const std::string& team_prefix,
                                               const std::string& report_caller_id,
                                               const std::string& observation_caller_id,
                                               const PolicyNodeOptions& options,
                                               bool* in_process = nullptr);

/// Whether robot `robot`'s policy node accepts a recorded inbox message: fcmnet::checkChainMessage,
/// the rule the node applies (well-formed for `model`, from the sender's chain slot of that step,
/// published by `peer_caller_ids[sender]`; `caller_id`: the publisher's node name); with
/// `options.team_key` also its tag (as `options.require_auth` says), else tags are not checked.
bool acceptedInboxMessage(const fcmnet::ChannelMessage& msg, const std::string& caller_id,
                          const PolicyNodeOptions& options, const ActorModel& model, int robot,
                          const std::vector<std::string>& peer_caller_ids);

/// Replays robot `robot` of the bag (the model and step-key options as given to the robot's policy
/// node; only the model fields, seed, peer_node_name and peers_in_process are used). The team's
/// topics may be under a namespace (the first robot_<robot>/ topic's prefix is the team's; other
/// teams in the bag are ignored); inbox messages the node would not have accepted (malformed,
/// spoofed) are ignored, as the node ignored them. @throw std::runtime_error on an unreadable bag.
ReplayReport replayBag(const std::string& bag_path, const PolicyNodeOptions& options, int robot);

}  // namespace fcmnet::bridge
