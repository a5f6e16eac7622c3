#include "fcmnet/bridge/goal_relay.h"

#include <geometry_msgs/TransformStamped.h>
#include <tf2/exceptions.h>
#include <visualization_msgs/MarkerArray.h>

#include <cmath>
#include <string>

#include "fcmnet/bridge/base_sim.h"
#include "fcmnet/core/deploy_auth.h"

namespace fcmnet::bridge {

const ParamTable<GoalRelayNodeOptions>& GoalRelayNodeOptions::paramTable() {
  static const ParamTable<GoalRelayNodeOptions> table = [] {
    ParamTable<GoalRelayNodeOptions> t;
    t.integer("robots", FCMNET_PARAM_FIELD(relay.robots), 2, 16, "team size");
    t.real("rate_hz", FCMNET_PARAM_FIELD(mapping.rate_hz), 0.1, 1000.0,
           "the robots' control rate (a set's stamp is placed on its ticks) [Hz]");
    t.real("lead_s", FCMNET_PARAM_FIELD(relay.lead_s), 0.0, 60.0,
           "a tool set begins at the first tick at least this far ahead [s]");
    t.real("scale_m", FCMNET_PARAM_FIELD(mapping.scale_m), 1e-6, 1e4,
           "metres per arena unit (~goals, marker sizes)");
    t.real("origin_x_m", FCMNET_PARAM_FIELD(mapping.origin_x_m), -1e7, 1e7,
           "the arena's origin in the world frame (~goals) [m]");
    t.real("origin_y_m", FCMNET_PARAM_FIELD(mapping.origin_y_m), -1e7, 1e7,
           "the arena's origin in the world frame (~goals) [m]");
    t.real("origin_yaw_rad", FCMNET_PARAM_FIELD(mapping.origin_yaw_rad), -M_PI, M_PI,
           "the arena's x axis in the world frame [rad]");
    t.string("world_frame", FCMNET_PARAM_FIELD(world_frame),
             "the frame goals are published in (not empty)");
    t.string("tool_topic", FCMNET_PARAM_FIELD(tool_topic),
             "the tool topic in each robot's namespace (not goal)");
    t.string("goals", FCMNET_PARAM_FIELD(goals),
             "publish this YAML file's first set at start (\"\": start from the goal topics)");
    t.real("goal_rate_hz", FCMNET_PARAM_FIELD(goal_rate_hz), 0.0, 100.0,
           "re-publish the relay's own set this often (0: once) [Hz]");
    t.real("marker_rate_hz", FCMNET_PARAM_FIELD(marker_rate_hz), 0.0, 100.0,
           "markers this often (0: none) [Hz]");
    t.real("success_radius", FCMNET_PARAM_FIELD(success_radius), 1e-3, 10.0,
           "the goal discs' radius [arena units]");
    t.string("team_key_file", FCMNET_PARAM_FIELD(team_key_file),
             "tag the sets it issues with this team key, on goal_set (\"\": untagged only)");
    t.boolean("make_team_key", FCMNET_PARAM_FIELD(make_team_key),
              "make the key file (mode 0600) when it does not exist");
    return t;
  }();
  return table;
}

namespace {
void checkWorldFrame(ParamReader& p, const GoalRelayNodeOptions& o) {
  if (o.world_frame.empty()) p.fail("world_frame", "''", "the fixed frame's name, not empty");
}

/// The relay reads robot_<i>/<tool_topic> and publishes robot_<i>/goal: the same topic would feed
/// it its own output.
void checkToolTopic(ParamReader& p, const GoalRelayNodeOptions& o) {
  if (o.tool_topic.empty() || o.tool_topic == "goal")
    p.fail("tool_topic", "'" + o.tool_topic + "'", "a topic name other than '' and 'goal'");
}
}  // namespace

GoalRelayNodeOptions GoalRelayNodeOptions::fromParams(ParamReader& p) {
  GoalRelayNodeOptions o;
  paramTable().read(p, o);
  o.relay.period_s = 1.0 / o.mapping.rate_hz;
  checkWorldFrame(p, o);
  checkToolTopic(p, o);
  if (o.make_team_key && o.team_key_file.empty())
    p.fail("make_team_key", "true", "makes ~team_key_file, which is not set");
  if (!o.team_key_file.empty()) {
    try {
      o.team_key = std::make_shared<const TeamKey>(
          o.make_team_key ? loadOrMakeTeamKey(o.team_key_file) : loadTeamKey(o.team_key_file));
    } catch (const TeamAuthError& e) {
      p.fail("team_key_file", "'" + o.team_key_file + "'", e.what());
    }
  }
  p.finish();
  return o;
}

void deployColor(int i, float* r, float* g, float* b) {
  // rviz/deploy.rviz's colours for robots 0..4, then more of the same kind.
  static const float kColors[16][3] = {
      {230, 80, 80},  {80, 200, 80},   {80, 120, 230},  {230, 200, 60},
      {200, 80, 220}, {60, 200, 200},  {240, 140, 40},  {150, 150, 150},
      {140, 90, 40},  {250, 150, 190}, {120, 230, 160}, {110, 60, 170},
      {190, 230, 60}, {40, 90, 120},   {230, 230, 230}, {170, 40, 80}};
  const float* c = kColors[((i % 16) + 16) % 16];
  *r = c[0] / 255.0f;
  *g = c[1] / 255.0f;
  *b = c[2] / 255.0f;
}

GoalRelayNode::GoalRelayNode(ros::NodeHandle nh, ros::NodeHandle pnh,
                             const GoalRelayNodeOptions& options)
    : opt_(options), map_(options.mapping), n_(options.relay.robots), relay_(options.relay) {
  if (!opt_.goals.empty()) {
    // Held here: a range-for over loadGoalSets(...).front().goals would read the sets after
    // the temporary vector is freed (goal 0 then is the allocator's bookkeeping, not the file's).
    const std::vector<GoalSet> sets = loadGoalSets(opt_.goals, n_);
    for (const sim::Vec2& g : sets.front().goals) initial_.push_back(map_.arenaToWorld(g));
  }
  tf_listener_ = std::make_unique<tf2_ros::TransformListener>(tf_);
  team_ns_ = nh.getNamespace();
  if (team_ns_.empty() || team_ns_.back() != '/') team_ns_ += '/';
  if (opt_.team_key) {
    goal_set_pub_ = nh.advertise<fcmnet::GoalSet>("goal_set", 1, true);
    goal_set_sub_ = nh.subscribe("goal_set", 10, &GoalRelayNode::onGoalSet, this);
  }
  for (int i = 0; i < n_; ++i) {
    const std::string robot = "robot_" + std::to_string(i);
    goal_pub_.push_back(nh.advertise<geometry_msgs::PoseStamped>(robot + "/goal", 1, true));
    const boost::function<void(const geometry_msgs::PoseStamped::ConstPtr&)> on_goal =
        [this, i](const geometry_msgs::PoseStamped::ConstPtr& m) { onGoal(i, m); };
    if (!opt_.team_key)  // with a key: only tagged sets are followed
      goal_sub_.push_back(nh.subscribe<geometry_msgs::PoseStamped>(robot + "/goal", 10, on_goal));
    const boost::function<void(const geometry_msgs::PoseStamped::ConstPtr&)> on_tool =
        [this, i](const geometry_msgs::PoseStamped::ConstPtr& m) { onTool(i, m); };
    tool_sub_.push_back(
        nh.subscribe<geometry_msgs::PoseStamped>(robot + "/" + opt_.tool_topic, 10, on_tool));
  }
  if (opt_.marker_rate_hz > 0)
    marker_pub_ = pnh.advertise<visualization_msgs::MarkerArray>("markers", 1, true);
  timer_ = nh.createTimer(ros::Duration(0.05), &GoalRelayNode::onTimer, this);
  ROS_INFO("goal_relay: %d robots, tool goals on robot_<i>/%s, sets on robot_<j>/goal (%s)%s", n_,
           opt_.tool_topic.c_str(), opt_.world_frame.c_str(),
           initial_.empty() ? "" : ", an initial set from ~goals");
  if (opt_.team_key)
    ROS_INFO("goal_relay: sets also tagged with the team key on %sgoal_set", team_ns_.c_str());
}

void GoalRelayNode::onGoalSet(const fcmnet::GoalSet::ConstPtr& msg) {
  if (msg->goals.size() != static_cast<size_t>(n_) || msg->mac.empty()) return;
  std::vector<double> xy;
  sim::StampedGoalSet set;
  set.stamp_s = msg->header.stamp.toSec();
  for (const geometry_msgs::Point& g : msg->goals) {
    xy.push_back(g.x);
    xy.push_back(g.y);
    set.goals.emplace_back(g.x, g.y);
  }
  if (!verifyGoalSet(*opt_.team_key,
                     encodeGoalSet(team_ns_, msg->header.stamp.sec, msg->header.stamp.nsec,
                                   msg->header.frame_id, xy),
                     msg->mac.data(), msg->mac.size()) ||
      msg->header.frame_id != opt_.world_frame)
    return;
  std::lock_guard<std::mutex> lock(mutex_);
  if (relay_.adopt(set)) own_ = false;  // another tagged issuer's newer set
}

bool GoalRelayNode::toWorld(const geometry_msgs::PoseStamped& msg, sim::Vec2* out) const {
  const sim::Vec2 p(msg.pose.position.x, msg.pose.position.y);
  if (msg.header.frame_id.empty() || msg.header.frame_id == opt_.world_frame) {
    *out = p;
    return out->allFinite();
  }
  try {
    const geometry_msgs::TransformStamped t =
        tf_.lookupTransform(opt_.world_frame, msg.header.frame_id, ros::Time(0));
    const auto& q = t.transform.rotation;
    const double yaw =
        std::atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z));
    const double c = std::cos(yaw), s = std::sin(yaw);
    *out = sim::Vec2(t.transform.translation.x + c * p.x() - s * p.y(),
                     t.transform.translation.y + s * p.x() + c * p.y());
    return out->allFinite();
  } catch (const tf2::TransformException& e) {
    ROS_WARN_THROTTLE(2.0, "goal_relay: no transform '%s' -> '%s': %s", msg.header.frame_id.c_str(),
                      opt_.world_frame.c_str(), e.what());
    return false;
  }
}

void GoalRelayNode::onGoal(int j, const geometry_msgs::PoseStamped::ConstPtr& msg) {
  sim::Vec2 g;
  if (!toWorld(*msg, &g)) return;
  std::lock_guard<std::mutex> lock(mutex_);
  if (relay_.observe(j, msg->header.stamp.toSec(), g)) own_ = false;  // someone else's set
}

void GoalRelayNode::onTool(int i, const geometry_msgs::PoseStamped::ConstPtr& msg) {
  sim::Vec2 g;
  if (!toWorld(*msg, &g)) {
    ROS_WARN("goal_relay: robot %d's tool goal in '%s' ignored (no transform to '%s')", i,
             msg->header.frame_id.c_str(), opt_.world_frame.c_str());
    return;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  const auto set = relay_.toolGoal(i, g, ros::Time::now().toSec());
  if (!set) {
    std::string missing;
    for (int j : relay_.missing()) missing += " " + std::to_string(j);
    ROS_WARN("goal_relay: robot %d's goal kept; no goal set yet: waiting for a goal of robot(s)%s",
             i, missing.c_str());
    return;
  }
  ROS_INFO("goal_relay: robot %d's goal -> (%.3f, %.3f); the set goes out stamped %.3f s", i, g.x(),
           g.y(), set->stamp_s);
  own_ = true;
  publishSet(*set);
}

void GoalRelayNode::publishSet(const sim::StampedGoalSet& set) {
  for (int j = 0; j < n_; ++j) {
    geometry_msgs::PoseStamped g;
    g.header.stamp = ros::Time(set.stamp_s);
    g.header.frame_id = opt_.world_frame;
    g.pose.position.x = set.goals[j].x();
    g.pose.position.y = set.goals[j].y();
    g.pose.orientation.w = 1.0;
    goal_pub_[j].publish(g);
  }
  if (opt_.team_key) {
    fcmnet::GoalSet m;
    m.header.stamp = ros::Time(set.stamp_s);
    m.header.frame_id = opt_.world_frame;
    std::vector<double> xy;
    for (const sim::Vec2& v : set.goals) {
      geometry_msgs::Point p;
      p.x = v.x();
      p.y = v.y();
      m.goals.push_back(p);
      xy.push_back(p.x);
      xy.push_back(p.y);
    }
    const AuthTag tag = tagGoalSet(
        *opt_.team_key,
        encodeGoalSet(team_ns_, m.header.stamp.sec, m.header.stamp.nsec, m.header.frame_id, xy));
    m.mac.assign(tag.begin(), tag.end());
    goal_set_pub_.publish(m);
  }
  last_publish_s_ = ros::Time::now().toSec();
}

void GoalRelayNode::onTimer(const ros::TimerEvent&) {
  const double now = ros::Time::now().toSec();
  if (now <= 0) return;  // simulated time: no clock yet
  std::lock_guard<std::mutex> lock(mutex_);
  if (!initial_.empty()) {
    sim::StampedGoalSet s{relay_.nextStamp(now), initial_};
    relay_.adopt(s);
    ROS_INFO("goal_relay: the initial set from ~goals goes out stamped %.3f s", s.stamp_s);
    own_ = true;
    publishSet(s);
    initial_.clear();
  } else if (own_ && opt_.goal_rate_hz > 0 && now - last_publish_s_ >= 1.0 / opt_.goal_rate_hz) {
    publishSet(relay_.current());  // heartbeat, same stamp
  }
  if (marker_pub_ && now - last_markers_s_ >= 1.0 / opt_.marker_rate_hz) {
    last_markers_s_ = now;
    publishMarkers();
  }
}

void GoalRelayNode::publishMarkers() {
  if (!relay_.haveSet()) return;
  const sim::StampedGoalSet& set = relay_.current();
  visualization_msgs::MarkerArray arr;
  const double scale = opt_.mapping.scale_m;
  for (int i = 0; i < n_; ++i) {
    std_msgs::ColorRGBA c;
    deployColor(i, &c.r, &c.g, &c.b);
    visualization_msgs::Marker m;
    m.header.frame_id = opt_.world_frame;
    m.header.stamp = ros::Time(0);
    m.id = i;
    m.pose.orientation.w = 1.0;
    m.action = visualization_msgs::Marker::ADD;
    // The goal: a disc of the success radius.
    visualization_msgs::Marker goal = m;
    goal.ns = "goal";
    goal.type = visualization_msgs::Marker::CYLINDER;
    goal.pose.position.x = set.goals[i].x();
    goal.pose.position.y = set.goals[i].y();
    goal.scale.x = goal.scale.y = 2.0 * opt_.success_radius * scale;
    goal.scale.z = 0.01 * scale;
    goal.color = c;
    goal.color.a = 0.4;
    arr.markers.push_back(goal);
    // Its label.
    visualization_msgs::Marker label = goal;
    label.ns = "label";
    label.type = visualization_msgs::Marker::TEXT_VIEW_FACING;
    label.text = "goal " + std::to_string(i);
    label.pose.position.y += 1.6 * opt_.success_radius * scale;
    label.pose.position.z = 0.05 * scale;
    label.scale.x = label.scale.y = 0;
    label.scale.z = 0.08 * scale;
    label.color.a = 1.0;
    arr.markers.push_back(label);
    // The robot -> goal line, where tf has the robot.
    visualization_msgs::Marker line = m;
    line.ns = "line";
    line.type = visualization_msgs::Marker::LINE_STRIP;
    line.scale.x = 0.015 * scale;
    line.color = c;
    line.color.a = 0.8;
    geometry_msgs::PoseStamped base;
    base.header.frame_id = "robot_" + std::to_string(i) + "/base_link";
    base.pose.orientation.w = 1.0;
    sim::Vec2 p;
    if (tf_.canTransform(opt_.world_frame, base.header.frame_id, ros::Time(0)) &&
        toWorld(base, &p)) {
      geometry_msgs::Point a, b;
      a.x = p.x();
      a.y = p.y();
      b.x = set.goals[i].x();
      b.y = set.goals[i].y();
      line.points = {a, b};
    } else {
      line.action = visualization_msgs::Marker::DELETE;
    }
    arr.markers.push_back(line);
  }
  marker_pub_.publish(arr);
}

}  // namespace fcmnet::bridge
