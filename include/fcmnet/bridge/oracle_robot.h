#pragma once
/// @file oracle_robot.h
/// A scripted robot for a team that runs before any learning exists: it reads its critic state
/// (which, unlike the observation, contains its own goal), picks the scripted oracle's action
/// (fcmnet::sim::oracleAction) and publishes it for the same (episode, step).

#include <ros/ros.h>

#include <string>

#include "fcmnet/CriticState.h"
#include "fcmnet/bridge/inline_callback_queue.h"
#include "fcmnet/bridge/message_auth.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/sim/arena.h"

namespace fcmnet::bridge {

struct OracleRobotOptions {
  int index = 0;            ///< this robot's index i (namespace robot_<i>)
  int robots = 5;           ///< team size n
  sim::ArenaOptions arena;  ///< dynamics the oracle plans with
  /// The world's task (~task): the oracle plans path-finding only; there is no scripted SMAC
  /// player, so `smac` is refused by name at start-up (team.launch passes the launch's task).
  std::string task = "pathfinding";
  TeamAuthOptions auth;  ///< critic states checked, actions tagged (message_auth.h)
  /// The node's parameters (oracle_robot.cpp; the defaults are the initialisers above).
  static const ParamTable<OracleRobotOptions>& paramTable();
  /// Reads the table, checks the rules across parameters, loads the key, then finish().
  /// @throw std::invalid_argument naming the parameter, its value and what is allowed.
  static OracleRobotOptions fromParams(ParamReader& params);
};

class OracleRobot {
 public:
  OracleRobot(ros::NodeHandle nh, const OracleRobotOptions& options);
  uint64_t actionsSent() const { return sent_; }

 private:
  void onState(const fcmnet::CriticState::ConstPtr& msg);
  OracleRobotOptions opt_;
  InlineCallbackQueue inline_queue_;  ///< critic states handled as read: no queue to flood
  ros::Publisher action_pub_;
  ros::Subscriber state_sub_;
  uint64_t sent_ = 0, dropped_ = 0, unauthenticated_ = 0, stale_ = 0;
  bool have_step_ = false;  ///< the newest authenticated step (older ones are replays)
  uint64_t run_nonce_ = 0;  ///< the run of that step
  uint64_t episode_ = 0;
  uint32_t step_ = 0;
};

}  // namespace fcmnet::bridge
