#pragma once
/// @file deploy_adapter.h
/// Deploy mode (docs/design.md §5, "Deploy mode"): one robot's PolicyNode driven by a real (or
/// simulated) base instead of world_node, in the same process (deploy_node). The adapter
/// - reads the robot's own pose from tf (`~world_frame` -> `robot_<i>/base_link`) or from
///   `nav_msgs/Odometry` on `robot_<i>/odom` (`~pose_source`), its velocity from the odometry
///   twist (or from successive tf poses);
/// - reads the other robots' goals from `robot_<j>/goal` (`geometry_msgs/PoseStamped`, latched,
///   any frame tf can transform into the world frame); it never subscribes to its own goal;
/// - once per control period (tick k at time k / `~rate_hz` of ros::Time, sim time or
///   synchronized clocks) builds the observation exactly as the arena does (DeployMapping) and
///   hands it to the PolicyNode directly (PolicyNode::observe), keyed by the team's step id
///   (below);
/// - when the step's action comes back (PolicyNode::setStepCallback), publishes
///   `geometry_msgs/Twist` on `robot_<i>/cmd_vel`: the velocity the arena's dynamics give after
///   the action, in m/s, in the base frame, clamped to `~max_speed_mps`.
///
/// Step ids: a goal set is an episode. Whoever issues goals stamps every goal of a set with the
/// same header.stamp T (and re-publishes the whole set, with a new stamp, to change any goal);
/// the set takes effect at the first tick at or after T, k0 = that tick is the episode id and
/// step = k - k0 (sim::teamStep). Every robot sees at least one goal of the set, so all agree on
/// (episode, step) without talking, given a common clock; a set published ahead of its stamp
/// waits in the robot until its tick. What an arriving goal may do is sim::GoalBook's rule
/// (goal_book.h): never replace a held set of its stamp, never push out the set in effect, at
/// most `~goal_max_ahead_s` ahead. With `~goal_auth` the robot takes goals only as whole sets
/// tagged with the team key (fcmnet/GoalSet on `goal_set` in the team's namespace, from
/// goal_relay_node); untagged and forged sets are dropped and counted.
///
/// Safety (DeployControl, deploy_control.h): a zero Twist (and no observation) when the own pose
/// is older than `~stale_s` or a needed goal is missing; a zero Twist when `~max_missed_steps`
/// steps in a row lost a channel message to its deadline or produced no action before the next
/// tick; a zero Twist while a goal was not re-received within `~goal_stale_s`, and while stopped
/// through `~stop` (`std_srvs/SetBool`): in both the robot keeps computing its steps on the goals
/// it holds, so the team's chain and step window stay whole and it acts at its first tick after
/// the goals are received again or the stop is lifted; and on shutdown. Anyone
/// may stop the robot; with a team key only `~resume` (fcmnet/DeployResume) with a tag over the
/// stop's challenge lifts it (fcmnet::StopLatch, deploy_auth.h); `~stop false` does not.
/// `~status` (diagnostic_msgs/DiagnosticStatus, latched) counts stops, lifts and goals by verdict.
///
/// Latency: with every cmd_vel that carries a step's action the adapter publishes
/// `fcmnet/DeployLatency` on `~latency` (the newest pose used arriving -> cmd_vel, the control
/// tick -> cmd_vel, wall clock) and logs their median and p99 at shutdown
/// (bench/bench_deploy_latency collects them).

#include <diagnostic_msgs/DiagnosticStatus.h>
#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/Twist.h>
#include <nav_msgs/Odometry.h>
#include <ros/ros.h>
#include <std_srvs/SetBool.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <atomic>
#include <chrono>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "fcmnet/DeployResume.h"
#include "fcmnet/GoalSet.h"
#include "fcmnet/PolicyStep.h"
#include "fcmnet/bridge/deploy_control.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/core/deploy_auth.h"
#include "fcmnet/core/settings_pin.h"
#include "fcmnet/sim/deploy_mapping.h"
#include "fcmnet/sim/goal_book.h"

namespace fcmnet::bridge {

/// Where a deployed robot's own pose and velocity come from (~pose_source): odom | tf.
enum class PoseSource { kOdom, kTf };
/// The base's drive (~drive): holonomic (linear.x, linear.y) | diff (linear.x, angular.z).
enum class Drive { kHolonomic, kDiff };
std::string toString(PoseSource s);
std::string toString(Drive d);
/// The value spelled `s`; else std::invalid_argument naming `field`, `s` and the words allowed.
PoseSource parsePoseSource(std::string_view field, const std::string& s);
Drive parseDrive(std::string_view field, const std::string& s);

struct DeployAdapterOptions {
  PoseSource pose_source = PoseSource::kOdom;
  std::string world_frame = "world";
  std::string base_frame;  ///< "" : robot_<i>/base_link
  sim::DeployMappingOptions mapping;
  int max_missed_steps = 3;  ///< consecutive degraded or missing steps before a zero Twist
  /// holonomic: linear.x, linear.y; diff: the team steers the point lookahead_m ahead of the
  /// base (sim/diff_drive.h), commands linear.x and angular.z.
  Drive drive = Drive::kHolonomic;
  double lookahead_m = 0.2;
  /// Goals only as whole sets tagged with the team key (fcmnet/GoalSet on goal_set); needs the key.
  bool goal_auth = false;
  double goal_max_ahead_s = 10.0;  ///< a goal stamped further ahead of now is dropped [s]
  /// The team key and require_auth (the policy's: DeployNodeOptions::fromParams): goal tags and
  /// the stop's lift.
  std::shared_ptr<const TeamKey> team_key;
  bool require_auth = false;

  /// The adapter's parameters (deploy_adapter.cpp; the defaults are the initialisers above and
  /// sim::DeployMappingOptions').
  static const ParamTable<DeployAdapterOptions>& paramTable();
  /// Reads the deploy parameters and checks them (not finish(): deploy_node reads the policy's
  /// after these). @throw std::invalid_argument naming the parameter, its value and what is
  /// allowed.
  static DeployAdapterOptions fromParams(ParamReader& params);
};

/// deploy_node's parameters: the adapter's, then policy_node's (which ends with finish()).
struct DeployNodeOptions {
  DeployAdapterOptions deploy;
  PolicyNodeOptions policy;
  /// Also hands the policy's key to the adapter; ~goal_auth needs it.
  static DeployNodeOptions fromParams(ParamReader& params);
};

/// The deploy adapter's security settings beside the policy's (settings_pin.h): goal_auth.
std::vector<PinnedSetting> deploySecuritySettings(const DeployAdapterOptions& o);

class DeployAdapter {
 public:
  /// `nh`: the robot's namespace (robot_<i>); `pnh`: the node's private one (for ~stop). Starts
  /// the control thread.
  DeployAdapter(ros::NodeHandle nh, ros::NodeHandle pnh, const DeployAdapterOptions& options,
                int index, int robots, PolicyNode& policy);
  /// Stops the control thread and publishes a zero Twist.
  ~DeployAdapter();
  DeployAdapter(const DeployAdapter&) = delete;
  DeployAdapter& operator=(const DeployAdapter&) = delete;

  /// Stops the control thread, publishes a zero Twist (call before ros::shutdown()).
  void shutdown();

 private:
  using SteadyTime = std::chrono::steady_clock::time_point;
  struct Pending {  ///< the step whose action is awaited (while control_.pending())
    uint64_t episode = 0;
    uint32_t step = 0;
    sim::Pose2 pose;
    sim::Vec2 v_world = sim::Vec2::Zero();
    double tick_s = 0.0;       ///< the tick's time (ros::Time)
    double tick_late_s = 0.0;  ///< ros::Time at the tick's start minus tick_s
    SteadyTime tick_start;     ///< the tick starting in the node
    SteadyTime pose_rx;        ///< the pose it used arriving
  };

  void onOdom(const nav_msgs::Odometry::ConstPtr& msg);
  // deploy_inputs.cpp: goals, the stop and ~status.
  void onGoal(int j, const geometry_msgs::PoseStamped::ConstPtr& msg);
  void onGoalSet(const fcmnet::GoalSet::ConstPtr& msg);
  /// Logs a goal that was dropped (mutex_ held).
  void noteGoal(sim::GoalVerdict v, const std::string& from, int64_t stamp_ns);
  bool onStop(std_srvs::SetBool::Request& req, std_srvs::SetBool::Response& res);
  bool onResume(fcmnet::DeployResume::Request& req, fcmnet::DeployResume::Response& res);
  /// The others' goals (world frame) in effect at tick k (time t) and the tick their set began:
  /// kFresh; kHeld with `problem` when one is stale (~goal_stale_s); kNone with `problem` when
  /// one is missing or cannot be transformed (mutex_ held).
  DeployInputs goalsAt(uint64_t k, double t, std::vector<sim::Vec2>* goals, uint64_t* episode_tick,
                       std::string* problem);
  /// Publishes ~status when a counter or the stop changed (mutex_ held).
  void publishStatus(bool force = false);
  void onStep(const fcmnet::PolicyStep& s);
  void controlLoop();
  void tick(uint64_t k);
  /// The own pose and world velocity at tick time t; false (with `why`) when unavailable.
  /// `pose_rx`: when that pose arrived (odom: its receipt; tf: when first seen, at the earliest
  /// `since`).
  bool ownState(double t, SteadyTime since, sim::Pose2* pose, double* stamp, sim::Vec2* v_world,
                SteadyTime* pose_rx, std::string* why);
  /// A frame's transform into the world frame at its latest time; false when tf has none.
  bool toWorld(const std::string& frame, const ros::Time& at, sim::Pose2* pose) const;
  void publish(const sim::Vec2& v_base);
  void publishZero() { publish(sim::Vec2::Zero()); }
  /// Publishes ~latency for the pending step whose command just went out, and keeps the sample.
  void recordLatency(SteadyTime published);
  void logLatencySummary() const;

  DeployAdapterOptions opt_;
  sim::DeployMapping map_;
  int index_, n_;
  PolicyNode& policy_;
  std::string base_frame_;

  tf2_ros::Buffer tf_;
  std::unique_ptr<tf2_ros::TransformListener> tf_listener_;
  ros::Subscriber odom_sub_;
  std::vector<ros::Subscriber> goal_subs_;
  ros::Subscriber goal_set_sub_;
  ros::ServiceServer stop_srv_, resume_srv_;
  ros::Publisher status_pub_;
  ros::Publisher cmd_pub_;
  ros::Publisher latency_pub_;

  std::mutex mutex_;
  nav_msgs::Odometry::ConstPtr odom_;
  SteadyTime odom_rx_;                             ///< odom_'s receipt
  std::vector<double> from_pose_s_, from_tick_s_;  ///< latency samples (at most kMaxSamples)
  std::string team_ns_;                            ///< the team's namespace ("/" or "/team_a/")
  std::vector<sim::GoalBook> books_;  ///< [j]: robot j's goal topic; [0] alone: goal_set
  StopLatch stop_;
  std::string status_sig_;  ///< what ~status last said
  DeployControl control_;   ///< the step's rules: observe or not, what goes out, missed steps
  Pending pending_;
  bool have_prev_tf_ = false;  ///< tf mode: the pose at the previous tick, for the velocity
  double prev_tf_t_ = 0.0;
  sim::Vec2 prev_tf_p_ = sim::Vec2::Zero();
  sim::Vec2 prev_tf_v_ = sim::Vec2::Zero();

  std::atomic<bool> quit_{false};
  bool shut_down_ = false;
  std::thread thread_;
};

}  // namespace fcmnet::bridge
