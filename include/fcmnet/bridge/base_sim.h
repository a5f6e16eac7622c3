#pragma once
/// @file base_sim.h
/// base_sim_node: n simulated holonomic bases for deploy mode (docs/ros_api.md#base_sim_node).
/// The bases (sim::BaseTeam) follow `robot_<i>/cmd_vel` (geometry_msgs/Twist, base frame) with
/// a first-order lag, optional velocity noise and command latency; per control period the node
/// publishes `robot_<i>/odom` (nav_msgs/Odometry, twist in the base frame) and tf
/// (`world` -> `robot_<i>/base_link`), and `/clock` when asked. Goal sets (arena units, mapped to
/// the world by ~scale_m and the origin) come from a YAML list or are drawn: set e is the first
/// episode of an arena of ~seed + 100 e, the starts and goals of `fcmnet eval --seed`'s episode e
/// (whose goals may also teleport; here they do not); each set's goals are published
/// latched on `robot_<i>/goal` with one stamp, the period where the set begins (deploy_adapter.h),
/// one period ahead. `~status` says when every robot is within the success radius and how many
/// periods it took. With ~follow_goals it also listens on `robot_<i>/goal`: a complete set with a
/// newer stamp from another issuer (goal_relay_node) becomes the set in progress from its first
/// tick on (no teleport), and once it ends the sim holds it instead of drawing its next set.
///
/// Lockstep (default): after publishing a period the node waits (wall clock, at most
/// ~lockstep_timeout_s) until every robot has sent a command, then advances the simulated clock:
/// with use_sim_time the team runs as fast as it computes, on a loaded machine as well.

#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/Twist.h>
#include <ros/ros.h>
#include <tf2_ros/transform_broadcaster.h>

#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "fcmnet/bridge/params.h"
#include "fcmnet/sim/arena.h"
#include "fcmnet/sim/base_team.h"
#include "fcmnet/sim/deploy_mapping.h"
#include "fcmnet/sim/goal_relay.h"

namespace fcmnet::bridge {

/// One goal set in arena units: goals, and optionally where the robots start (at rest).
struct GoalSet {
  std::vector<sim::Vec2> starts;  ///< empty: the robots go on from where they are
  std::vector<sim::Vec2> goals;
};

/// A YAML list of sets, each `{goals: [[x, y], ...], starts: [[x, y], ...]}` (starts optional),
/// n points each. @throw std::invalid_argument naming the file, the set and what is wrong.
std::vector<GoalSet> loadGoalSets(const std::string& path, int robots);

struct BaseSimOptions {
  /// The bases; their period_s is 1 / mapping.rate_hz, latency_steps latency_s in whole periods
  /// and seed `seed` (fromParams sets them).
  sim::BaseTeamOptions bases;
  sim::DeployMappingOptions mapping;  ///< scale, origin, rate (its period is the bases')
  double latency_s = 0.0;             ///< command latency [s], rounded to whole periods
  std::string world_frame = "world";
  std::string goals;  ///< YAML file; "": random sets from an arena of `seed`
  int64_t seed = 0;
  int64_t episodes = 0;  ///< 0: forever
  int max_steps = 1024;
  double success_radius = 0.1;     ///< arena units
  double spawn_half_extent = 1.0;  ///< random sets: uniform in [-h, h]², arena units
  double goal_rate_hz = 1.0;       ///< re-publish the goals this often (simulated time); 0: once
  double yaw_rad = 0.0;            ///< every base's yaw at the start of a set
  bool publish_clock = false;
  bool lockstep = true;
  double lockstep_timeout_s = 1.0;
  double wait_for_robots_s = 30.0;
  /// At start, also wait for this many subscribers of every robot_<i>/goal besides the robots and
  /// this node (a test's monitor, a recorder that must see the first period), within
  /// wait_for_robots_s.
  int wait_for_observers = 0;
  bool follow_goals = true;  ///< adopt newer complete sets others publish on robot_<i>/goal
  int freeze_robot = -1;     ///< fault injection: this robot's odom and tf stop ...
  double freeze_at_s = 0.0;  ///< ... from this simulated time on

  /// The node's parameters (base_sim.cpp; the defaults are the initialisers above and those of
  /// sim::BaseTeamOptions and sim::DeployMappingOptions).
  static const ParamTable<BaseSimOptions>& paramTable();
  /// Reads the table, derives the bases' period, latency and seed, checks, then finish().
  /// @throw std::invalid_argument naming the parameter, its value and what is allowed.
  static BaseSimOptions fromParams(ParamReader& params);
};

class BaseSimNode {
 public:
  BaseSimNode(ros::NodeHandle nh, ros::NodeHandle pnh, const BaseSimOptions& options);
  ~BaseSimNode();
  BaseSimNode(const BaseSimNode&) = delete;
  BaseSimNode& operator=(const BaseSimNode&) = delete;

 private:
  void onCmd(int i, const geometry_msgs::Twist::ConstPtr& msg);
  void onGoal(int j, const geometry_msgs::PoseStamped::ConstPtr& msg);
  void loop();
  void waitForRobots();
  GoalSet nextSet();
  void publishGoals(const ros::Time& stamp);
  void publishState(uint64_t k);

  BaseSimOptions opt_;
  sim::DeployMapping map_;
  sim::BaseTeam team_;
  int n_;
  std::vector<GoalSet> sets_;
  sim::ArenaOptions arena_options_;  ///< random sets
  uint64_t drawn_ = 0;

  std::vector<ros::Publisher> odom_pub_, goal_pub_;
  std::vector<ros::Subscriber> cmd_sub_, goal_sub_;
  ros::Publisher clock_pub_, status_pub_;
  tf2_ros::TransformBroadcaster tf_pub_;

  std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<geometry_msgs::Twist> cmd_;
  std::vector<bool> got_;
  sim::GoalSetTracker tracker_;  ///< the newest complete set on robot_<i>/goal (~follow_goals)
  std::atomic<bool> quit_{false};
  std::thread thread_;

  std::vector<sim::Vec2> goals_world_;
  ros::Time goals_stamp_;
};

}  // namespace fcmnet::bridge
