// DeployAdapter's options: the enum words, the parameter table of ~pose_source ...
// ~goal_max_ahead_s, the deploy node's options (its adapter's and its policy node's) and the
// settings the pin checks (deploy_adapter.h; docs/ros_api.md, deploy_node).
#include <cmath>
#include <stdexcept>
#include <string>

#include "fcmnet/bridge/deploy_adapter.h"

namespace fcmnet::bridge {

std::string toString(PoseSource s) {
  switch (s) {
    case PoseSource::kOdom:
      return "odom";
    case PoseSource::kTf:
      return "tf";
  }
  throw std::invalid_argument("not a PoseSource value: " + std::to_string(static_cast<int>(s)));
}

std::string toString(Drive d) {
  switch (d) {
    case Drive::kHolonomic:
      return "holonomic";
    case Drive::kDiff:
      return "diff";
  }
  throw std::invalid_argument("not a Drive value: " + std::to_string(static_cast<int>(d)));
}

PoseSource parsePoseSource(std::string_view field, const std::string& s) {
  return parseEnumWord(field, s, {PoseSource::kOdom, PoseSource::kTf});
}

Drive parseDrive(std::string_view field, const std::string& s) {
  return parseEnumWord(field, s, {Drive::kHolonomic, Drive::kDiff});
}

const ParamTable<DeployAdapterOptions>& DeployAdapterOptions::paramTable() {
  static const ParamTable<DeployAdapterOptions> table = [] {
    ParamTable<DeployAdapterOptions> t;
    t.enumChoice("pose_source", FCMNET_PARAM_FIELD(pose_source),
                 {PoseSource::kOdom, PoseSource::kTf}, "where the own pose and velocity come from");
    t.string("world_frame", FCMNET_PARAM_FIELD(world_frame),
             "the fixed frame poses and goals are taken in (not empty)");
    t.string("base_frame", FCMNET_PARAM_FIELD(base_frame),
             "the robot's base frame (\"\": robot_<i>/base_link)");
    t.real("scale_m", FCMNET_PARAM_FIELD(mapping.scale_m), 1e-6, 1e4, "metres per arena unit");
    t.real("origin_x_m", FCMNET_PARAM_FIELD(mapping.origin_x_m), -1e7, 1e7,
           "the arena's origin in the world frame [m]");
    t.real("origin_y_m", FCMNET_PARAM_FIELD(mapping.origin_y_m), -1e7, 1e7,
           "the arena's origin in the world frame [m]");
    t.real("origin_yaw_rad", FCMNET_PARAM_FIELD(mapping.origin_yaw_rad), -M_PI, M_PI,
           "the arena's x axis in the world frame [rad]");
    t.real("rate_hz", FCMNET_PARAM_FIELD(mapping.rate_hz), 0.1, 1000.0,
           "control rate; one period is one arena step [Hz]");
    t.real("max_speed_mps", FCMNET_PARAM_FIELD(mapping.max_speed_mps), 1e-3, 100.0,
           "command speed limit [m/s]");
    t.real("stale_s", FCMNET_PARAM_FIELD(mapping.stale_s), 1e-3, 60.0,
           "zero Twist when the own pose is older than this [s]");
    t.real("goal_stale_s", FCMNET_PARAM_FIELD(mapping.goal_stale_s), 0.0, 3600.0,
           "zero Twist when a goal was not re-received within this (0: never stale) [s]");
    t.integer("max_missed_steps", FCMNET_PARAM_FIELD(max_missed_steps), 1, 1000,
              "zero Twist after this many degraded steps in a row");
    t.enumChoice("drive", FCMNET_PARAM_FIELD(drive), {Drive::kHolonomic, Drive::kDiff},
                 "holonomic, or a differential-drive base steered by its look-ahead point");
    t.real("lookahead_m", FCMNET_PARAM_FIELD(lookahead_m), 1e-3, 100.0,
           "diff: the look-ahead point's distance ahead of the base [m]");
    t.boolean("goal_auth", FCMNET_PARAM_FIELD(goal_auth),
              "goals only as whole sets tagged with the team key (goal_set; needs the key)");
    t.real("goal_max_ahead_s", FCMNET_PARAM_FIELD(goal_max_ahead_s), 0.0, 3600.0,
           "a goal stamped further ahead of now than this is dropped [s]");
    return t;
  }();
  return table;
}

namespace {
void checkFixedFrame(ParamReader& p, const std::string& world_frame) {
  if (world_frame.empty()) p.fail("world_frame", "''", "the fixed frame's name, not empty");
}
}  // namespace

DeployAdapterOptions DeployAdapterOptions::fromParams(ParamReader& p) {
  DeployAdapterOptions o;
  paramTable().read(p, o);
  checkFixedFrame(p, o.world_frame);
  return o;
}

DeployNodeOptions DeployNodeOptions::fromParams(ParamReader& p) {
  DeployNodeOptions o;
  o.deploy = DeployAdapterOptions::fromParams(p);
  o.policy = PolicyNodeOptions::fromParams(p);  // finish(): no unknown parameters
  if (o.policy.isSmac())  // the adapter builds path-finding observations from poses and goals
    p.fail("task", o.policy.task,
           "allowed: pathfinding (deploy mode drives bases through the path-finding observation)");
  o.deploy.team_key = o.policy.team_key;
  o.deploy.require_auth = o.policy.require_auth;
  if (o.deploy.goal_auth && !o.deploy.team_key)
    p.fail("goal_auth", "true",
           "tagged goal sets need the team key: set ~team_key_file, or ~goal_auth false");
  return o;
}

std::vector<PinnedSetting> deploySecuritySettings(const DeployAdapterOptions& o) {
  return {{"goal_auth", o.goal_auth ? "true" : "false", SettingStrength::kTrueIsStronger}};
}

}  // namespace fcmnet::bridge
