#pragma once
/// @file world_node.h
/// The world node: owns one arena and steps it in lockstep with the team (or at a fixed rate).
///
/// Per step: publish each robot's observation and critic state; wait for every robot's action for
/// this (episode, step) until the deadline (wall time); publish /clock, tf for every robot and
/// goal, markers; step the arena; publish the step's stats and, at an episode's end, its result.
/// A missing action is applied as a no-op and counted. Topics, services and parameters:
/// docs/ros_api.md#world_node.
///
/// What the node decides is ROS-free (fcmnet/sim/world_stepper.h): sim::ActionGate accepts a
/// step's actions and says when they are all in, sim::WorldStepper steps the arena, paces the
/// steps and keeps the episodes' results and the summary; the markers are built by worldMarkers
/// (world_markers.h). The node reads its parameters, converts messages, waits and publishes.

#include <ros/ros.h>
#include <tf2_ros/transform_broadcaster.h>

#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <std_srvs/Empty.h>
#include <std_srvs/SetBool.h>

#include "fcmnet/Action.h"
#include "fcmnet/PolicyStep.h"
#include "fcmnet/bridge/inline_callback_queue.h"
#include "fcmnet/bridge/message_auth.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/sim/world_stepper.h"
#include "fcmnet/train/smac_world.h"

namespace fcmnet::bridge {

/// Start-up options of the world node, filled from `~` parameters in one place.
struct WorldNodeOptions {
  /// The task stepped (~task): pathfinding (the arena: `arena`) | smac (the map `smac_map` of
  /// `smac_data_dir`, loaded at start-up into `smac`; ~robots must be its agent count).
  std::string task = "pathfinding";
  std::string smac_map = "3m";
  std::string smac_data_dir;
  std::shared_ptr<const train::SmacMapData> smac;
  bool isSmac() const { return task == "smac"; }
  sim::ArenaOptions arena;
  uint64_t seed = 0;
  double rate_hz = 0.0;  ///< 0: lockstep, step as soon as all actions are in [Hz]
  /// Lockstep only: start a step at most this often (wall time) [Hz], so that observers (rosbag,
  /// a replaying test) keep up with a team that steps thousands of times a second; 0 = no cap.
  double max_rate_hz = 0.0;
  double deadline_s = 1.0;          ///< wait for actions at most this long per step [s]
  double wait_for_robots_s = 10.0;  ///< at start, wait this long for every robot to connect [s]
  int64_t max_episodes = 0;         ///< stop (exit 0) after this many episodes; 0 = run forever
  std::string world_frame = "world";
  bool publish_markers = true;
  double marker_rate_hz = 30.0;  ///< markers at most this often (wall time) [Hz]; 0 = every step
  /// Actions and policy steps on the process's team queue (team_queue.h): set by team_node.
  bool team_queue = false;
  /// The team key (message_auth.h): observations and critic states are tagged with it, and a
  /// robot's action is accepted only with a valid tag (docs/security.md).
  TeamAuthOptions auth;
  /// Offer ~pause and ~reset (std_srvs: they cannot carry a tag, so they are off by default).
  bool enable_services = false;

  /// The node's parameters (world_node.cpp; the defaults are the initialisers above and
  /// sim::ArenaOptions').
  static const ParamTable<WorldNodeOptions>& paramTable();
  /// Reads the table, checks the rules across parameters, loads the key, then finish().
  /// @throw std::invalid_argument naming the parameter, its value and what is allowed.
  static WorldNodeOptions fromParams(ParamReader& params);
  /// What the ROS-free stepper needs of them.
  sim::WorldStepperOptions stepper() const;
  /// The task's stepper: a WorldStepper (pathfinding) or a train::SmacWorldStepper (smac).
  std::unique_ptr<sim::SteppedWorld> makeWorld() const;
};

class WorldNode {
 public:
  WorldNode(ros::NodeHandle nh, const WorldNodeOptions& options);
  /// Shuts the subscriptions and services down first: their callbacks (roscpp's threads, the
  /// team queue's in team_node) may still run while the node goes, and they use the members
  /// declared after them.
  ~WorldNode();
  WorldNode(const WorldNode&) = delete;
  WorldNode& operator=(const WorldNode&) = delete;
  /// Runs the simulation loop until ROS shuts down or max_episodes episodes are done.
  /// Needs a spinner running (main() starts an AsyncSpinner).
  void run();

  /// Summary of the episodes so far, as one JSON line.
  std::string summaryJson() const;

 private:
  using Clock = sim::WorldStepper::Clock;

  void onAction(int robot, const ros::MessageEvent<const fcmnet::Action>& event);
  void onPolicyStep(int robot, const fcmnet::PolicyStep::ConstPtr& msg);
  bool onReset(std_srvs::Empty::Request&, std_srvs::Empty::Response&);
  bool onPause(std_srvs::SetBool::Request& req, std_srvs::SetBool::Response& res);
  /// Advertises run_announcement (latched) and publishes this run's announcement (tagged with a
  /// key; docs/security.md, "Runs").
  void announceRun();
  void waitForRobots();
  /// Waits up to 0.1 s while paused (then false), carries out a reset request and opens the
  /// gate for the arena's current step.
  bool prepareStep();
  void publishStep();          ///< observations and critic states: starts a step
  void publishForObservers();  ///< clock, tf, markers of the current step
  void publishSmacStep();      ///< publishStep of a SMAC world (world_node_smac.cpp)
  void publishSmacObservers(const ros::Time& stamp);  ///< tf and markers of a SMAC world
  void publishEpisodeEnd(const sim::EpisodeEnd& e);
  void publishStats(const sim::StepOutcome& step, double wait_s);

  ros::NodeHandle nh_;
  WorldNodeOptions opt_;
  /// The action subscriptions run in roscpp's receiving thread: no queue that a flood could fill
  /// and empty of the robot's own action; every message is checked and counted as it is read.
  InlineCallbackQueue inline_queue_;
  int n_;
  /// The task (the loop thread's): world_ is arena_ or smac_, the other null.
  std::unique_ptr<sim::SteppedWorld> world_;
  sim::WorldStepper* arena_ = nullptr;
  train::SmacWorldStepper* smac_ = nullptr;

  ros::Publisher clock_pub_, result_pub_, stats_pub_, marker_pub_, run_pub_;
  RunIdentity run_;  ///< this run (drawn at start; its nonce is in every tag with a key)
  std::vector<ros::Publisher> obs_pub_, state_pub_;
  std::vector<ros::Subscriber> action_sub_, policy_step_sub_;
  ros::ServiceServer reset_srv_, pause_srv_;
  tf2_ros::TransformBroadcaster tf_;

  // Shared with the callbacks (guarded by mutex_).
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  sim::ActionGate gate_;
  bool reset_requested_ = false;
  bool paused_ = false;
  std::vector<fcmnet::PolicyStep::ConstPtr> policy_steps_;  ///< latest report of each robot

  Clock::time_point last_markers_{};  ///< the loop thread's
};

/// world_node's body (node_main.h's runNode): the node from its `~` parameters, a spinner, the
/// loop, then the summary on stdout ("fcmnet world summary: {...}") and in the log. Returns 0.
int runWorldNode(ros::NodeHandle& nh, ros::NodeHandle& pnh);

}  // namespace fcmnet::bridge
