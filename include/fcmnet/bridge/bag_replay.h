#pragma once
/// @file bag_replay.h
/// Offline replay of a recorded team run: reads a rosbag holding the robots' observations
/// (`robot_<i>/observation`), inboxes (`robot_<i>/fcmnet/inbox`) and step reports
/// (`robot_<i>/fcmnet/step`), possibly under the team's namespace, recorded from policy nodes or
/// from team_node; feeds each robot's observation and the inbox messages of the inputs its report
/// says it received through the robot's own chain protocol (fcmnet::ChainProtocol, with the
/// policy node's options and the peers' recorded caller ids: the node's acceptance rule,
/// checkChainMessage, decides which messages count), gives up on its other inputs at their
/// deadlines, and compares the decisions with the recorded ones. Needs no master. Tested in
/// test/unit/test_bridge_bag_replay.cpp.
///
///   rosbag record -O run.bag -e '(/.*)?/robot_[0-9]+/(observation|fcmnet/(inbox|step)|action)'
///   rosrun fcmnet replay_bag_node run.bag weights:=models/fcmnet.safetensors robots:=5

#include <ostream>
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

/// Replays robot `robot` of the bag (the options as given to the robot's policy node, whatever
/// their index: the model fields, seed, greedy, peer_node_name, peers_in_process and the team key
/// are used). The team's topics may be under a namespace (the first robot_<robot>/ topic's prefix
/// is the team's; other teams in the bag are ignored); inbox messages the node would not have
/// accepted (malformed, spoofed, without a valid tag under the options' team key) are ignored, as
/// the node ignored them. A step is replayed when the robot's memory is known (from an episode's
/// step 0 on, no step missing), its observation and report are in the bag and every input the
/// report says was received is among the accepted messages; otherwise it counts as incomplete.
/// @throw std::runtime_error on an unreadable bag.
ReplayReport replayBag(const std::string& bag_path, const PolicyNodeOptions& options, int robot);

/// One report as replay_bag_node prints it: a JSON line.
std::string replayReportJson(const ReplayReport& report);

/// replay_bag_node's command line: `BAG [key:=value ...]`, the policy node's parameters
/// (validated as the node validates them) plus `robot` (default: every robot).
struct ReplayBagCommand {
  std::string bag;
  PolicyNodeOptions options;
  int robot = -1;  ///< -1: every robot
};
/// @throw std::invalid_argument naming the bad argument, its value and what is allowed.
ReplayBagCommand parseReplayBagCommand(const std::vector<std::string>& args);
/// Replays the command's robots, one JSON line each on `out`; returns the exit status: 0 when
/// every replayed action matches and every robot replayed a step, else 3.
/// @throw std::runtime_error on an unreadable bag.
int runReplayBag(const ReplayBagCommand& command, std::ostream& out);

}  // namespace fcmnet::bridge
