#include "fcmnet/bridge/base_sim.h"

#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/TransformStamped.h>
#include <nav_msgs/Odometry.h>
#include <rosgraph_msgs/Clock.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <stdexcept>

#include "fcmnet/BaseSimStatus.h"

namespace fcmnet::bridge {

namespace {

std::vector<sim::Vec2> points(const YAML::Node& node, int robots, const std::string& where) {
  if (!node.IsSequence() || static_cast<int>(node.size()) != robots)
    throw std::invalid_argument(where + ": must be a list of " + std::to_string(robots) +
                                " [x, y] points");
  std::vector<sim::Vec2> out;
  for (const auto& p : node) {
    if (!p.IsSequence() || p.size() != 2)
      throw std::invalid_argument(where + ": every point must be [x, y]");
    const double x = p[0].as<double>(), y = p[1].as<double>();
    if (!std::isfinite(x) || !std::isfinite(y))
      throw std::invalid_argument(where + ": points must be finite");
    out.emplace_back(x, y);
  }
  return out;
}

geometry_msgs::Quaternion yawQuaternion(double yaw) {
  geometry_msgs::Quaternion q;
  q.z = std::sin(0.5 * yaw);
  q.w = std::cos(0.5 * yaw);
  return q;
}

}  // namespace

std::vector<GoalSet> loadGoalSets(const std::string& path, int robots) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const std::exception& e) {
    throw std::invalid_argument("goal sets '" + path + "': " + e.what());
  }
  if (root.IsMap() && root["sets"]) root = root["sets"];
  if (!root.IsSequence() || root.size() == 0)
    throw std::invalid_argument("goal sets '" + path + "': must be a non-empty list of sets");
  std::vector<GoalSet> sets;
  try {
    for (size_t s = 0; s < root.size(); ++s) {
      const std::string where = "goal sets '" + path + "', set " + std::to_string(s);
      const YAML::Node& n = root[s];
      if (!n.IsMap() || !n["goals"])
        throw std::invalid_argument(where + ": must be a map with 'goals' (and 'starts')");
      GoalSet g;
      g.goals = points(n["goals"], robots, where + " goals");
      if (n["starts"]) g.starts = points(n["starts"], robots, where + " starts");
      sets.push_back(std::move(g));
    }
  } catch (const YAML::Exception& e) {
    throw std::invalid_argument("goal sets '" + path + "': " + e.what());
  }
  return sets;
}

const ParamTable<BaseSimOptions>& BaseSimOptions::paramTable() {
  static const ParamTable<BaseSimOptions> table = [] {
    ParamTable<BaseSimOptions> t;
    t.integer("robots", FCMNET_PARAM_FIELD(bases.robots), 2, 16, "number of bases");
    t.real("rate_hz", FCMNET_PARAM_FIELD(mapping.rate_hz), 0.1, 1000.0,
           "control rate (the robots' ~rate_hz) [Hz]");
    t.real("scale_m", FCMNET_PARAM_FIELD(mapping.scale_m), 1e-6, 1e4,
           "metres per arena unit (as the robots')");
    t.real("origin_x_m", FCMNET_PARAM_FIELD(mapping.origin_x_m), -1e7, 1e7,
           "the arena's origin in the world frame [m]");
    t.real("origin_y_m", FCMNET_PARAM_FIELD(mapping.origin_y_m), -1e7, 1e7,
           "the arena's origin in the world frame [m]");
    t.real("origin_yaw_rad", FCMNET_PARAM_FIELD(mapping.origin_yaw_rad), -M_PI, M_PI,
           "the arena's x axis in the world frame [rad]");
    t.real("tau_s", FCMNET_PARAM_FIELD(bases.tau_s), 0.0, 10.0,
           "velocity lag time constant (0: the command at once) [s]");
    t.real("velocity_noise", FCMNET_PARAM_FIELD(bases.velocity_noise), 0.0, 1.0,
           "relative velocity noise sigma");
    t.real("latency_s", FCMNET_PARAM_FIELD(latency_s), 0.0, 10.0,
           "command latency, rounded to whole periods (at most 100) [s]");
    t.integer("seed", FCMNET_PARAM_FIELD(seed), 0, INT32_MAX, "random goal sets and the noise");
    t.string("world_frame", FCMNET_PARAM_FIELD(world_frame), "fixed frame (not empty)");
    t.string("goals", FCMNET_PARAM_FIELD(goals),
             "goal sets in arena units, a YAML file (\"\": random sets from ~seed)");
    t.integer("episodes", FCMNET_PARAM_FIELD(episodes), 0, INT32_MAX,
              "goal sets to run, then hold the last goals (0: forever)");
    t.integer("max_steps", FCMNET_PARAM_FIELD(max_steps), 1, 1000000,
              "a set not solved in this many periods fails");
    t.real("success_radius", FCMNET_PARAM_FIELD(success_radius), 1e-3, 10.0,
           "success radius [arena units]");
    t.real("spawn_half_extent", FCMNET_PARAM_FIELD(spawn_half_extent), 1e-3, 100.0,
           "random sets: starts and goals uniform in [-h, h]^2 [arena units]");
    t.real("goal_rate_hz", FCMNET_PARAM_FIELD(goal_rate_hz), 0.0, 100.0,
           "re-publish the goals this often, simulated time (0: once) [Hz]");
    t.real("yaw_rad", FCMNET_PARAM_FIELD(yaw_rad), -M_PI, M_PI,
           "the bases' yaw at the start of a set [rad]");
    t.boolean("publish_clock", FCMNET_PARAM_FIELD(publish_clock), "publish /clock");
    t.boolean("lockstep", FCMNET_PARAM_FIELD(lockstep),
              "wait for every robot's command before advancing a period");
    t.real("lockstep_timeout_s", FCMNET_PARAM_FIELD(lockstep_timeout_s), 1e-3, 60.0,
           "lockstep: wait at most this long, wall clock [s]");
    t.real("wait_for_robots_s", FCMNET_PARAM_FIELD(wait_for_robots_s), 0.0, 600.0,
           "at start, wait this long for every robot's subscriptions [s]");
    t.integer("wait_for_observers", FCMNET_PARAM_FIELD(wait_for_observers), 0, 64,
              "at start, also wait for this many other subscribers of every robot_<i>/goal");
    t.boolean("follow_goals", FCMNET_PARAM_FIELD(follow_goals),
              "follow newer complete sets others publish on robot_<i>/goal");
    t.integer("freeze_robot", FCMNET_PARAM_FIELD(freeze_robot), -1, 15,
              "fault injection: this robot's odometry and tf stop ...");
    t.real("freeze_at_s", FCMNET_PARAM_FIELD(freeze_at_s), 0.0, 1e6,
           "... from this simulated time on [s]");
    return t;
  }();
  return table;
}

namespace {
/// The bases' options that follow from the parameters: period, latency in periods, noise seed.
void deriveBases(BaseSimOptions& o) {
  o.bases.period_s = 1.0 / o.mapping.rate_hz;
  o.bases.latency_steps = static_cast<int>(std::lround(o.latency_s * o.mapping.rate_hz));
  o.bases.seed = static_cast<uint64_t>(o.seed);
}

void checkLatency(ParamReader& p, const BaseSimOptions& o) {
  if (o.bases.latency_steps > 100)
    p.fail("latency_s", std::to_string(o.latency_s), "at most 100 control periods");
}

void checkWorldFrame(ParamReader& p, const BaseSimOptions& o) {
  if (o.world_frame.empty()) p.fail("world_frame", "''", "the fixed frame's name, not empty");
}
}  // namespace

BaseSimOptions BaseSimOptions::fromParams(ParamReader& p) {
  BaseSimOptions o;
  paramTable().read(p, o);
  deriveBases(o);
  checkLatency(p, o);
  checkWorldFrame(p, o);
  p.finish();
  return o;
}

BaseSimNode::BaseSimNode(ros::NodeHandle nh, ros::NodeHandle pnh, const BaseSimOptions& options)
    : opt_(options),
      map_(options.mapping),
      team_(options.bases),
      n_(options.bases.robots),
      cmd_(n_),
      got_(n_, false),
      tracker_(n_),
      goals_world_(n_, sim::Vec2::Zero()) {
  if (!opt_.goals.empty()) {
    sets_ = loadGoalSets(opt_.goals, n_);
  } else {
    arena_options_.num_agents = n_;
    arena_options_.spawn_half_extent_m = opt_.spawn_half_extent;
    arena_options_.validate();
  }
  for (int i = 0; i < n_; ++i) {
    const std::string robot = "robot_" + std::to_string(i);
    odom_pub_.push_back(nh.advertise<nav_msgs::Odometry>(robot + "/odom", 10));
    goal_pub_.push_back(nh.advertise<geometry_msgs::PoseStamped>(robot + "/goal", 1, true));
    const boost::function<void(const geometry_msgs::Twist::ConstPtr&)> cb =
        [this, i](const geometry_msgs::Twist::ConstPtr& m) { onCmd(i, m); };
    cmd_sub_.push_back(nh.subscribe<geometry_msgs::Twist>(
        robot + "/cmd_vel", 10, cb, ros::VoidConstPtr(), ros::TransportHints().tcpNoDelay()));
    if (opt_.follow_goals) {
      const boost::function<void(const geometry_msgs::PoseStamped::ConstPtr&)> on_goal =
          [this, i](const geometry_msgs::PoseStamped::ConstPtr& m) { onGoal(i, m); };
      goal_sub_.push_back(nh.subscribe<geometry_msgs::PoseStamped>(robot + "/goal", 10, on_goal));
    }
  }
  status_pub_ = pnh.advertise<fcmnet::BaseSimStatus>("status", 100);
  if (opt_.publish_clock) clock_pub_ = nh.advertise<rosgraph_msgs::Clock>("/clock", 10);
  thread_ = std::thread([this] {
    try {
      loop();
    } catch (const std::exception& e) {
      ROS_FATAL("base_sim: %s", e.what());
      ros::shutdown();
    }
  });
}

BaseSimNode::~BaseSimNode() {
  quit_ = true;
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void BaseSimNode::onCmd(int i, const geometry_msgs::Twist::ConstPtr& msg) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    cmd_[i] = *msg;
    got_[i] = true;
  }
  cv_.notify_all();
}

void BaseSimNode::onGoal(int j, const geometry_msgs::PoseStamped::ConstPtr& msg) {
  if (!msg->header.frame_id.empty() && msg->header.frame_id != opt_.world_frame) {
    ROS_WARN_THROTTLE(5.0, "base_sim: robot %d's goal in '%s' not followed (only '%s')", j,
                      msg->header.frame_id.c_str(), opt_.world_frame.c_str());
    return;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  tracker_.observe(j, msg->header.stamp.toSec(),
                   sim::Vec2(msg->pose.position.x, msg->pose.position.y));
}

GoalSet BaseSimNode::nextSet() {
  if (!sets_.empty()) return sets_[drawn_++ % sets_.size()];
  // Set e: the first episode of an arena of seed + 100 e, as `fcmnet eval --seed` draws its
  // episode e (VecArena's arena e).
  const sim::Arena arena(arena_options_, static_cast<uint64_t>(opt_.seed) + 100 * drawn_++);
  GoalSet s;
  for (int i = 0; i < n_; ++i) {
    s.starts.push_back(arena.position(i));
    s.goals.push_back(arena.goal(i));
  }
  return s;
}

void BaseSimNode::waitForRobots() {
  const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(opt_.wait_for_robots_s);
  auto ready = [&] {
    for (int i = 0; i < n_; ++i)
      if (cmd_sub_[i].getNumPublishers() == 0 ||
          static_cast<int>(goal_pub_[i].getNumSubscribers()) <
              n_ - 1 + (opt_.follow_goals ? 1 : 0) +
                  opt_.wait_for_observers)  // the robots (and this node, and observers)
        return false;
    return true;
  };
  while (!quit_ && ros::ok() && ros::WallTime::now() < until && !ready())
    ros::WallDuration(0.01).sleep();
  if (!ready())
    ROS_WARN(
        "base_sim: not every robot is up after %.1f s (cmd_vel publishers, goal subscribers "
        "and %d observers)",
        opt_.wait_for_robots_s, opt_.wait_for_observers);
  ros::WallDuration(0.5).sleep();  // latched goals and first connections settle
}

void BaseSimNode::publishGoals(const ros::Time& stamp) {
  for (int i = 0; i < n_; ++i) {
    geometry_msgs::PoseStamped g;
    g.header.stamp = stamp;
    g.header.frame_id = opt_.world_frame;
    g.pose.position.x = goals_world_[i].x();
    g.pose.position.y = goals_world_[i].y();
    g.pose.orientation.w = 1.0;
    goal_pub_[i].publish(g);
  }
}

void BaseSimNode::publishState(uint64_t k) {
  const ros::Time t(double(k) * map_.period());
  const bool frozen_now = t.toSec() >= opt_.freeze_at_s - 1e-9;
  for (int i = 0; i < n_; ++i) {
    if (i == opt_.freeze_robot && frozen_now) continue;
    const sim::Pose2& p = team_.pose(i);
    const std::string base = "robot_" + std::to_string(i) + "/base_link";
    nav_msgs::Odometry o;
    o.header.stamp = t;
    o.header.frame_id = opt_.world_frame;
    o.child_frame_id = base;
    o.pose.pose.position.x = p.p.x();
    o.pose.pose.position.y = p.p.y();
    o.pose.pose.orientation = yawQuaternion(p.yaw);
    const sim::Vec2 vb = sim::DeployMapping::worldToBase(team_.velocity(i), p.yaw);
    o.twist.twist.linear.x = vb.x();
    o.twist.twist.linear.y = vb.y();
    o.twist.twist.angular.z = team_.yawRate(i);
    odom_pub_[i].publish(o);
    geometry_msgs::TransformStamped tr;
    tr.header = o.header;
    tr.child_frame_id = base;
    tr.transform.translation.x = p.p.x();
    tr.transform.translation.y = p.p.y();
    tr.transform.rotation = o.pose.pose.orientation;
    tf_pub_.sendTransform(tr);
  }
  if (clock_pub_) {
    rosgraph_msgs::Clock c;
    c.clock = t;
    clock_pub_.publish(c);
  }
}

void BaseSimNode::loop() {
  const double period = map_.period();
  // With its own /clock the sim's time starts at period 1 (time 0 means "no clock yet" to the
  // robots). Without, it runs on the wall clock's periods, as real bases would.
  const bool wall_clock = !opt_.publish_clock;
  const auto sleepUntil = [](double t) {
    const ros::WallTime at(t), now = ros::WallTime::now();
    if (at > now) (at - now).sleep();
  };
  uint64_t k = 1;
  uint64_t k0 = 0;          // where the set in progress began
  uint64_t last_goals = 0;  // when the goals were last published
  uint32_t episode = 0, done_count = 0, successes = 0, last_steps = 0;
  bool last_success = false, finished = false;
  bool holding = false;   // no set in progress: the last one ended and none follows (yet)
  bool external = false;  // the set in progress came from another issuer (~follow_goals)
  GoalSet next = nextSet();
  for (int i = 0; i < n_; ++i) goals_world_[i] = map_.arenaToWorld(next.goals[i]);
  if (wall_clock) {
    waitForRobots();
    // Half a second ahead: the latched goals reach every robot before their set begins.
    k = sim::tickAtOrBefore(ros::WallTime::now().toSec(), period) +
        std::max<uint64_t>(1, static_cast<uint64_t>(std::lround(0.5 / period)));
  }
  uint64_t start_at = k;  // a new set begins at this period
  goals_stamp_ = ros::Time(double(start_at) * period);
  publishGoals(goals_stamp_);  // latched: the robots have them before the first period
  if (wall_clock)
    sleepUntil(double(k) * period);
  else
    waitForRobots();
  ros::WallTime wall_next = ros::WallTime::now();
  while (!quit_ && ros::ok()) {
    if (k == start_at) {
      // The set published one period ahead begins: robots at their starts, at rest.
      if (!next.starts.empty())
        for (int i = 0; i < n_; ++i) {
          sim::Pose2 pose;
          pose.p = map_.arenaToWorld(next.starts[i]);
          pose.yaw = opt_.yaw_rad;
          team_.place(i, pose);
        }
      k0 = k;
      last_goals = k;
      external = false;
    }
    if (opt_.follow_goals) {
      // A newer complete set from another issuer (goal_relay_node) whose first tick has come:
      // the robots are on it now, so it is the set in progress (the robots stay where they are).
      sim::StampedGoalSet ext;
      bool adopt = false;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (tracker_.haveSet() && tracker_.current().stamp_s > goals_stamp_.toSec() + 1e-9 &&
            sim::tickAtOrAfter(tracker_.current().stamp_s, period) <= k) {
          ext = tracker_.current();
          adopt = true;
        }
      }
      if (adopt) {
        ++episode;
        k0 = sim::tickAtOrAfter(ext.stamp_s, period);
        goals_world_ = ext.goals;
        goals_stamp_ = ros::Time(ext.stamp_s);
        last_goals = k;
        holding = false;
        external = true;
        ROS_INFO("base_sim: set %u from another issuer (stamp %.3f s), from period %lu on", episode,
                 ext.stamp_s, static_cast<unsigned long>(k0));
      }
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      std::fill(got_.begin(), got_.end(), false);
    }
    publishState(k);
    // Success: every robot within the radius (arena units), as the arena's d² < r².
    fcmnet::BaseSimStatus st;
    st.header.stamp = ros::Time(double(k) * period);
    st.header.frame_id = opt_.world_frame;
    st.episode = episode;
    st.steps = static_cast<uint32_t>(k - k0);
    st.all_at_goal = true;
    for (int i = 0; i < n_; ++i) {
      const double d =
          (map_.worldToArena(team_.pose(i).p) - map_.worldToArena(goals_world_[i])).norm();
      st.distances.push_back(static_cast<float>(d));
      st.all_at_goal = st.all_at_goal && d < opt_.success_radius;
    }
    if (!holding && (st.all_at_goal || st.steps >= uint32_t(opt_.max_steps))) {
      st.done = true;
      ++done_count;
      last_steps = st.steps;
      last_success = st.all_at_goal;
      if (last_success) ++successes;
      ROS_INFO("base_sim: set %u %s in %u periods (%u of %u solved)", episode,
               last_success ? "solved" : "not solved", last_steps, successes, done_count);
      finished = finished || (opt_.episodes > 0 && done_count >= uint64_t(opt_.episodes));
      // After ~episodes sets, or after another issuer's set, hold the goals.
      holding = finished || external;
      if (!holding) {
        ++episode;
        next = nextSet();
        start_at = k + 1;
        for (int i = 0; i < n_; ++i) goals_world_[i] = map_.arenaToWorld(next.goals[i]);
        goals_stamp_ = ros::Time(double(start_at) * period);
        publishGoals(goals_stamp_);  // one period ahead of its start
        last_goals = k;
      }
    } else if (opt_.goal_rate_hz > 0 &&
               double(k - last_goals) * period >= 1.0 / opt_.goal_rate_hz) {
      publishGoals(goals_stamp_);  // heartbeat, same stamp
      last_goals = k;
    }
    st.episodes_done = done_count;
    st.successes = successes;
    st.last_steps = last_steps;
    st.last_success = last_success;
    st.finished = finished;
    status_pub_.publish(st);
    // Wait for the period's commands (lockstep) and for the period to pass (real time); then
    // the newest command of each robot holds for the next period.
    if (opt_.lockstep) {
      std::unique_lock<std::mutex> lock(mutex_);
      const auto all = [&] {
        return quit_ || std::all_of(got_.begin(), got_.end(), [](bool b) { return b; });
      };
      if (!cv_.wait_for(lock, std::chrono::duration<double>(opt_.lockstep_timeout_s), all))
        ROS_WARN_THROTTLE(5.0, "base_sim: not every robot's command arrived within %.2f s",
                          opt_.lockstep_timeout_s);
    }
    if (wall_clock) {
      sleepUntil(double(k + 1) * period);
    } else if (!opt_.lockstep) {
      wall_next += ros::WallDuration(period);
      const ros::WallTime now = ros::WallTime::now();
      if (wall_next > now)
        (wall_next - now).sleep();
      else
        wall_next = now;
    }
    std::vector<geometry_msgs::Twist> cmd;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      cmd = cmd_;
    }
    for (int i = 0; i < n_; ++i)
      team_.command(i, sim::Vec2(cmd[i].linear.x, cmd[i].linear.y), cmd[i].angular.z);
    team_.step();
    ++k;
  }
}

}  // namespace fcmnet::bridge
