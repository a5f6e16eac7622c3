#pragma once
/// @file goal_relay.h
/// goal_relay_node: per-robot goal tools for deploy mode (docs/ros_api.md#goal_relay_node). A
/// goal set must go out with one stamp and a robot never reads its own goal, so a single goal
/// on robot_<i>/goal would split the team's episodes. The relay takes one tool goal per robot
/// (`robot_<i>/goal_tool`, geometry_msgs/PoseStamped from rviz's "2D Nav Goal", any frame tf can
/// transform into the world frame) and republishes the WHOLE set, latched, on every
/// `robot_<j>/goal` with one new stamp (sim::GoalRelay: the others' goals unchanged). It follows
/// the sets others publish on those topics (base_sim_node's, its own) and can issue an initial
/// set from a YAML file (`~goals`, base_sim_node's format). It also draws each robot's line to its
/// goal, a goal sphere and a label on `~markers` (visualization_msgs/MarkerArray).
///
/// With `~team_key_file` the relay also publishes each set it issues as one fcmnet/GoalSet on
/// `goal_set` (latched), tagged with the team key: robots with ~goal_auth take only those
/// (docs/security.md, "Deploy mode: stop and goals"). It then follows only tagged sets on
/// goal_set, never the untagged goal topics, so a tool goal never tags a set someone else forged.

#include <geometry_msgs/PoseStamped.h>

#include <ros/ros.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>
#include "fcmnet/GoalSet.h"

#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "fcmnet/bridge/params.h"
#include "fcmnet/core/team_auth.h"
#include "fcmnet/sim/deploy_mapping.h"
#include "fcmnet/sim/goal_relay.h"

namespace fcmnet::bridge {

struct GoalRelayNodeOptions {
  sim::GoalRelayOptions relay;        ///< robots, period (1 / mapping.rate_hz: fromParams), lead
  sim::DeployMappingOptions mapping;  ///< scale and origin: ~goals and the marker sizes
  std::string world_frame = "world";
  std::string tool_topic = "goal_tool";     ///< robot_<i>/<tool_topic>
  std::string goals;                        ///< YAML file: its first set is published at start
  double goal_rate_hz = 1.0;                ///< re-publish the relay's own set; 0: once
  double marker_rate_hz = 5.0;              ///< 0: no markers
  double success_radius = 0.1;              ///< arena units: the goal spheres' radius
  std::string team_key_file;                ///< "": untagged sets only (no goal_set)
  bool make_team_key = false;               ///< make the key file when missing (the launch default)
  std::shared_ptr<const TeamKey> team_key;  ///< read by fromParams

  /// The node's parameters (goal_relay.cpp; the defaults are the initialisers above and those of
  /// sim::GoalRelayOptions and sim::DeployMappingOptions).
  static const ParamTable<GoalRelayNodeOptions>& paramTable();
  /// Reads the table, derives the relay's period, checks, then finish().
  /// @throw std::invalid_argument naming the parameter, its value and what is allowed.
  static GoalRelayNodeOptions fromParams(ParamReader& params);
};

/// Robot i's display colour in deploy mode (rviz/deploy.rviz's for robots 0..4), r, g, b in [0, 1].
void deployColor(int i, float* r, float* g, float* b);

class GoalRelayNode {
 public:
  GoalRelayNode(ros::NodeHandle nh, ros::NodeHandle pnh, const GoalRelayNodeOptions& options);

 private:
  void onGoal(int j, const geometry_msgs::PoseStamped::ConstPtr& msg);
  void onTool(int i, const geometry_msgs::PoseStamped::ConstPtr& msg);
  /// A tagged set on goal_set (with a key): followed when it verifies.
  void onGoalSet(const fcmnet::GoalSet::ConstPtr& msg);
  void onTimer(const ros::TimerEvent&);
  void publishSet(const sim::StampedGoalSet& set);
  void publishMarkers();
  /// `msg`'s position in the world frame (tf, latest transform); false when tf has none.
  bool toWorld(const geometry_msgs::PoseStamped& msg, sim::Vec2* out) const;

  GoalRelayNodeOptions opt_;
  sim::DeployMapping map_;
  int n_;
  tf2_ros::Buffer tf_;
  std::unique_ptr<tf2_ros::TransformListener> tf_listener_;
  std::vector<ros::Publisher> goal_pub_;
  ros::Publisher goal_set_pub_;
  ros::Subscriber goal_set_sub_;
  std::string team_ns_;
  std::vector<ros::Subscriber> goal_sub_, tool_sub_;
  ros::Publisher marker_pub_;
  ros::Timer timer_;

  std::mutex mutex_;
  sim::GoalRelay relay_;
  std::vector<sim::Vec2> initial_;  ///< ~goals' first set (world frame), until published
  bool own_ = false;                ///< the current set is the relay's own (re-published)
  double last_publish_s_ = 0.0;
  double last_markers_s_ = -1e9;
};

}  // namespace fcmnet::bridge
