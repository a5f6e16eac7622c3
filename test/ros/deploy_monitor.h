#pragma once
/// @file deploy_monitor.h
/// What test_deploy observes of a deploy-mode team (test_deploy.cpp, test_deploy_safety.cpp,
/// test_deploy_goals.cpp: one binary, test/ros/CMakeLists.txt), and its private parameters.
//
// The rostest node for deploy mode (deploy_node per robot + base_sim_node, simulated time). Private
// parameters:
//   ~mode            solve: every goal set must be solved within ~max_steps_allowed periods
//                    (plus 2 per degraded period: Monitor::degradedPeriods);
//                    report: the same run, success rate and mean steps only printed;
//                    safety: ~stop (an untagged ~stop false lifts nothing, a tagged ~resume
//                    does), a stale pose (the sim freezes ~freeze_robot's odometry at
//                    ~freeze_at_s) and shutdown must give a zero Twist;
//                    deadline: ~drop_robot sends no messages, so its successors' steps lose
//                    messages to their deadline: zero Twists after ~max_missed_steps
//                    goal_stale: the sim publishes its goals once, the robots have ~goal_stale_s:
//                    zero Twists once the goals are that old, steps again when they are re-sent
//                    relay: after the sim's one set is solved, one tool goal to goal_relay_node
//                    (robot ~tool_robot, in a frame offset from the world's by ~tool_frame_dx,
//                    ~tool_frame_dy) puts one new set, one stamp, on every goal topic; solved
//   ~robots, ~episodes, ~max_steps_allowed, ~stale_s, ~period_s, ~freeze_robot, ~freeze_at_s
//   ~timeout_s       bound on every wait (wall time)
#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/Twist.h>
#include <nav_msgs/Odometry.h>
#include <ros/ros.h>
#include <visualization_msgs/MarkerArray.h>

#include <cmath>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "fcmnet/BaseSimStatus.h"
#include "fcmnet/DeployLatency.h"
#include "fcmnet/PolicyStep.h"

#include "ros_test_util.h"

namespace fcmnet::test::deploy {

struct Params {
  std::string mode = "solve";
  int robots = 5, episodes = 20, max_steps_allowed = 45, freeze_robot = 0, drop_robot = -1;
  int max_missed_steps = 3;
  double stale_s = 0.5, period_s = 0.1, freeze_at_s = 8.0, timeout_s = 240.0;
  double goal_stale_s = 0.5, scale_m = 1.0, success_radius = 0.1;
  int tool_robot = 2;
  double tool_x = 0.3, tool_y = -0.2, tool_frame_dx = 0.1, tool_frame_dy = 0.05;
};

inline Params readParams() {
  ros::NodeHandle p("~");
  Params q;
  p.param("mode", q.mode, q.mode);
  p.param("robots", q.robots, q.robots);
  p.param("episodes", q.episodes, q.episodes);
  p.param("max_steps_allowed", q.max_steps_allowed, q.max_steps_allowed);
  p.param("freeze_robot", q.freeze_robot, q.freeze_robot);
  p.param("drop_robot", q.drop_robot, q.drop_robot);
  p.param("max_missed_steps", q.max_missed_steps, q.max_missed_steps);
  p.param("stale_s", q.stale_s, q.stale_s);
  p.param("period_s", q.period_s, q.period_s);
  p.param("freeze_at_s", q.freeze_at_s, q.freeze_at_s);
  p.param("timeout_s", q.timeout_s, q.timeout_s);
  p.param("goal_stale_s", q.goal_stale_s, q.goal_stale_s);
  p.param("scale_m", q.scale_m, q.scale_m);
  p.param("success_radius", q.success_radius, q.success_radius);
  p.param("tool_robot", q.tool_robot, q.tool_robot);
  p.param("tool_x", q.tool_x, q.tool_x);
  p.param("tool_y", q.tool_y, q.tool_y);
  p.param("tool_frame_dx", q.tool_frame_dx, q.tool_frame_dx);
  p.param("tool_frame_dy", q.tool_frame_dy, q.tool_frame_dy);
  return q;
}

struct Cmd {
  double t;  ///< simulated time of receipt
  double vx, vy;
  bool zero() const { return vx == 0.0 && vy == 0.0; }
};

/// Everything the tests observe, subscribed once for the process.
class Monitor {
 public:
  explicit Monitor(const Params& p)
      : p_(p),
        cmds_(p.robots),
        last_odom_(p.robots, -1.0),
        last_pos_(p.robots, {0.0, 0.0}),
        pos_at_(p.robots),
        goals_(p.robots),
        latency_(p.robots),
        lost_(p.robots) {
    status_sub_ = nh_.subscribe("base_sim/status", 10000, &Monitor::onStatus, this);
    for (int i = 0; i < p_.robots; ++i) {
      const std::string r = "robot_" + std::to_string(i);
      const boost::function<void(const geometry_msgs::Twist::ConstPtr&)> on_cmd =
          [this, i](const geometry_msgs::Twist::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex_);
            cmds_[i].push_back({ros::Time::now().toSec(), m->linear.x, m->linear.y});
          };
      cmd_subs_.push_back(nh_.subscribe<geometry_msgs::Twist>(r + "/cmd_vel", 1000, on_cmd));
      const boost::function<void(const nav_msgs::Odometry::ConstPtr&)> on_odom =
          [this, i](const nav_msgs::Odometry::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex_);
            last_odom_[i] = m->header.stamp.toSec();
            last_pos_[i] = {m->pose.pose.position.x, m->pose.pose.position.y};
            pos_at_[i][m->header.stamp] = last_pos_[i];
            if (pos_at_[i].size() > 4096) pos_at_[i].erase(pos_at_[i].begin());
          };
      odom_subs_.push_back(nh_.subscribe<nav_msgs::Odometry>(r + "/odom", 100, on_odom));
      const boost::function<void(const fcmnet::DeployLatency::ConstPtr&)> on_latency =
          [this, i](const fcmnet::DeployLatency::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex_);
            latency_[i].push_back(*m);
          };
      latency_subs_.push_back(
          nh_.subscribe<fcmnet::DeployLatency>(r + "/deploy/latency", 1000, on_latency));
      const boost::function<void(const fcmnet::PolicyStep::ConstPtr&)> on_step =
          [this, i](const fcmnet::PolicyStep::ConstPtr& m) {
            bool lost = false;
            for (uint8_t st : m->status) lost = lost || st == fcmnet::PolicyStep::LOST_DEADLINE;
            std::lock_guard<std::mutex> lock(mutex_);
            lost_[i][{m->episode, m->step}] = lost;
          };
      // Only where the goal sets are judged: the other modes' timing stays as it was.
      if (p_.mode == "solve" || p_.mode == "report")
        step_subs_.push_back(nh_.subscribe<fcmnet::PolicyStep>(r + "/fcmnet/step", 1000, on_step));
    }
    // The goals last: base_sim_node with ~wait_for_observers 1 (deploy_goal_stale.test) starts
    // its clock once this node subscribes to every goal topic, and by then this node hears every
    // robot's commands and steps (the first periods are seen; a node started late on a loaded
    // machine would miss them).
    waitFor(
        [&] {
          for (int i = 0; i < p_.robots; ++i)
            if (cmd_subs_[i].getNumPublishers() == 0 || latency_subs_[i].getNumPublishers() == 0)
              return false;
          return true;
        },
        p_.timeout_s);
    for (int i = 0; i < p_.robots; ++i) {
      const boost::function<void(const geometry_msgs::PoseStamped::ConstPtr&)> on_goal =
          [this, i](const geometry_msgs::PoseStamped::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex_);
            goals_[i].push_back(*m);
          };
      goal_subs_.push_back(nh_.subscribe<geometry_msgs::PoseStamped>(
          "robot_" + std::to_string(i) + "/goal", 100, on_goal));
    }
    marker_sub_ = nh_.subscribe<visualization_msgs::MarkerArray>(
        "goal_relay/markers", 10, [this](const visualization_msgs::MarkerArray::ConstPtr& m) {
          std::lock_guard<std::mutex> lock(mutex_);
          markers_ = m;
        });
  }
  void onStatus(const fcmnet::BaseSimStatus::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (m->done) done_.push_back(*m);
    finished_ = finished_ || m->finished;
    last_status_ = m;
  }

  const Params p_;
  ros::NodeHandle nh_;
  ros::Subscriber status_sub_;
  std::vector<ros::Subscriber> cmd_subs_, odom_subs_, latency_subs_, goal_subs_, step_subs_;
  ros::Subscriber marker_sub_;
  std::mutex mutex_;
  std::vector<fcmnet::BaseSimStatus> done_;
  bool finished_ = false;
  fcmnet::BaseSimStatus::ConstPtr last_status_;
  std::vector<std::vector<Cmd>> cmds_;
  std::vector<double> last_odom_;
  std::vector<std::pair<double, double>> last_pos_;  ///< [i]: the newest odom position
  /// [i]: odom positions by stamp (the newest 4096): a position at a given period, whatever the
  /// order in which the status and odometry callbacks ran.
  std::vector<std::map<ros::Time, std::pair<double, double>>> pos_at_;
  std::vector<std::vector<geometry_msgs::PoseStamped>> goals_;  ///< [i]: robot_<i>/goal as seen
  visualization_msgs::MarkerArray::ConstPtr markers_;
  std::vector<std::vector<fcmnet::DeployLatency>> latency_;
  /// [i]: robot_<i>/fcmnet/step as seen: (episode, step) -> whether an input message of that step
  /// was lost to its deadline (the cell ran on zeros).
  std::vector<std::map<std::pair<uint64_t, uint32_t>, bool>> lost_;

  /// The periods of ticks [k0, k1) (ticks of ~period_s) in which some robot did not act on time
  /// on its full inputs (caller holds mutex_): no step of that tick went out (no ~latency
  /// message: its action came after the next period and a no-op went out, or the node fell
  /// behind the clock after the sim's ~lockstep_timeout_s), or the step lost a message to its
  /// deadline. Both are wall-clock effects: a loaded machine makes more of them.
  int degradedPeriods(int64_t k0, int64_t k1) const {
    std::vector<std::map<int64_t, std::pair<uint64_t, uint32_t>>> at(p_.robots);
    for (int i = 0; i < p_.robots; ++i)
      for (const auto& l : latency_[i])
        at[i][std::llround(l.header.stamp.toSec() / p_.period_s)] = {l.episode, l.step};
    int degraded = 0;
    for (int64_t k = k0; k < k1; ++k) {
      bool bad = false;
      for (int i = 0; i < p_.robots && !bad; ++i) {
        const auto it = at[i].find(k);
        if (it == at[i].end()) {
          bad = true;
        } else {
          const auto l = lost_[i].find(it->second);
          bad = l != lost_[i].end() && l->second;
        }
      }
      degraded += bad ? 1 : 0;
    }
    return degraded;
  }
};

/// The process's one monitor (made in main, test_deploy.cpp).
inline Monitor* g_monitor = nullptr;

/// Robot i's commands received at simulated times in [from, to).
inline std::vector<Cmd> cmdsBetween(Monitor& m, int i, double from, double to) {
  std::lock_guard<std::mutex> lock(m.mutex_);
  std::vector<Cmd> out;
  for (const Cmd& c : m.cmds_[i])
    if (c.t >= from && c.t < to) out.push_back(c);
  return out;
}

inline bool waitSimTime(double t, double timeout_s) {
  return waitFor([&] { return ros::Time::now().toSec() >= t; }, timeout_s);
}

/// Robot i's steps (its ~latency messages: one per step whose action went out) with tick times in
/// [from, to).
inline int stepsBetween(Monitor& m, int i, double from, double to) {
  std::lock_guard<std::mutex> lock(m.mutex_);
  int k = 0;
  for (const auto& l : m.latency_[i]) {
    const double t = l.header.stamp.toSec();
    k += (t >= from && t < to) ? 1 : 0;
  }
  return k;
}

}  // namespace fcmnet::test::deploy
