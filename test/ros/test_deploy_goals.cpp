// test_deploy's goal tests: stale goals give zero Twists until received again, and a tool goal
// through goal_relay_node becomes a whole set the team solves (deploy_monitor.h; main in
// test_deploy.cpp).
#include <geometry_msgs/PoseStamped.h>
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <tf2_ros/static_transform_broadcaster.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <string>
#include <vector>

#include "deploy_monitor.h"

namespace {

using fcmnet::test::waitFor;
using fcmnet::test::deploy::Cmd;
using fcmnet::test::deploy::cmdsBetween;
using fcmnet::test::deploy::g_monitor;
using fcmnet::test::deploy::Monitor;
using fcmnet::test::deploy::stepsBetween;
using fcmnet::test::deploy::waitSimTime;

// ~goal_stale_s: the sim publishes its goals once (goal_rate_hz 0), before its clock starts (the
// robots receive them at time 0); the robots step until the goals are goal_stale_s old, then
// skip their steps and send zero Twists; re-sent with the same stamp, the goals are fresh again.
// A step is seen by its ~latency message (one per step whose action went out).
TEST(Deploy, StaleGoalsGiveAZeroTwistUntilReceivedAgain) {
  Monitor& m = *g_monitor;
  if (m.p_.mode != "goal_stale") GTEST_SKIP() << "mode " << m.p_.mode;
  const double T = m.p_.period_s, stale = m.p_.goal_stale_s;
  const int n = m.p_.robots;
  const double t_check = stale + 1.5;
  ASSERT_TRUE(waitSimTime(t_check, m.p_.timeout_s)) << "simulated time did not reach " << t_check;
  // The goals the robots got (latched) arrived before the clock started: at time 0 (so did the
  // monitor's: the sim waits for it, ~wait_for_observers).
  std::vector<geometry_msgs::PoseStamped> set(n);
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(m.mutex_);
        for (int j = 0; j < n; ++j)
          if (m.goals_[j].empty()) return false;
        return true;
      },
      m.p_.timeout_s))
      << "the monitor did not get every robot's goal";
  {
    std::lock_guard<std::mutex> lock(m.mutex_);
    for (int j = 0; j < n; ++j) {
      ASSERT_FALSE(m.goals_[j].empty()) << "robot " << j << "'s goal";
      EXPECT_EQ(m.goals_[j].size(), 1u) << "robot " << j << "'s goal was published again";
      set[j] = m.goals_[j].back();
    }
  }
  for (int i = 0; i < n; ++i) {
    EXPECT_GT(stepsBetween(m, i, 0, stale), 0)
        << "robot " << i << " took no step while its goals were fresh";
    // Stale from `stale` on (the tick after it); one more period for the receipt's race with
    // /clock.
    EXPECT_EQ(stepsBetween(m, i, stale + 2 * T, t_check), 0)
        << "robot " << i << " stepped on stale goals";
    const std::vector<Cmd> after = cmdsBetween(m, i, stale + 2 * T, t_check);
    EXPECT_GE(after.size(), 5u) << "robot " << i;
    for (const Cmd& c : after) EXPECT_TRUE(c.zero()) << "robot " << i << " at " << c.t;
  }
  // The same goals again (same stamps): every robot steps again, until they are stale once more.
  ros::NodeHandle nh;
  std::vector<ros::Publisher> pubs;
  for (int j = 0; j < n; ++j)
    pubs.push_back(
        nh.advertise<geometry_msgs::PoseStamped>("robot_" + std::to_string(j) + "/goal", 1, true));
  // Connected to every subscriber first (the n - 1 robots, base_sim_node, this node's monitor):
  // the sim runs ahead fast while every robot sends zeros.
  ASSERT_TRUE(waitFor(
      [&] {
        for (const auto& p : pubs)
          if (p.getNumSubscribers() < static_cast<uint32_t>(n + 1)) return false;
        return true;
      },
      m.p_.timeout_s));
  const double t_resend = ros::Time::now().toSec();
  for (int j = 0; j < n; ++j) pubs[j].publish(set[j]);
  // Received within a few periods of t_resend (the sim runs ahead while they travel): fresh for
  // `stale` from there.
  const double t_end = t_resend + stale + 3.0;
  ASSERT_TRUE(waitSimTime(t_end, m.p_.timeout_s));
  for (int i = 0; i < n; ++i) {
    EXPECT_GT(stepsBetween(m, i, t_resend, t_end), 0)
        << "robot " << i << " took no step after its goals were re-sent";
    // The steps go on for at most `stale` after the goals' receipt, which is at or before the
    // first of them: the last one is at most `stale` and a period after the first (whatever the
    // delivery's delay in simulated time).
    double first = 1e9, last = 0;
    {
      std::lock_guard<std::mutex> lock(m.mutex_);
      for (const auto& l : m.latency_[i]) {
        const double t = l.header.stamp.toSec();
        if (t >= t_resend) first = std::min(first, t);
        last = std::max(last, t);
      }
    }
    EXPECT_LE(last, first + stale + T + 1e-6) << "robot " << i << " stepped on stale goals";
    const std::vector<Cmd> after = cmdsBetween(m, i, t_end - 0.5, t_end);
    EXPECT_GE(after.size(), 3u) << "robot " << i;
    for (const Cmd& c : after) EXPECT_TRUE(c.zero()) << "robot " << i << " at " << c.t;
  }
}

// goal_relay_node: one tool goal (robot r, in a frame tf offsets from the world) becomes a new
// set on every robot's goal topic, one stamp, the others' goals unchanged; the sim follows it and
// the team solves it; the relay's markers draw robot r's line to its new goal.
TEST(Deploy, AToolGoalBecomesAWholeSetThatTheTeamSolves) {
  Monitor& m = *g_monitor;
  if (m.p_.mode != "relay") GTEST_SKIP() << "mode " << m.p_.mode;
  const int n = m.p_.robots, r = m.p_.tool_robot;
  tf2_ros::StaticTransformBroadcaster static_tf;
  geometry_msgs::TransformStamped map;
  map.header.frame_id = "world";
  map.child_frame_id = "test_map";
  map.transform.translation.x = m.p_.tool_frame_dx;
  map.transform.translation.y = m.p_.tool_frame_dy;
  map.transform.rotation.w = 1.0;
  static_tf.sendTransform(map);
  // The sim's one set is solved, then held (and its latched goals have reached the monitor,
  // which subscribes to them last: deploy_monitor.h).
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(m.mutex_);
        for (int j = 0; j < n; ++j)
          if (m.goals_[j].empty()) return false;
        return m.finished_;
      },
      m.p_.timeout_s))
      << "the sim's first set was not solved, or its goals not seen";
  std::vector<geometry_msgs::PoseStamped> before(n);
  uint32_t episode_before;
  {
    std::lock_guard<std::mutex> lock(m.mutex_);
    ASSERT_EQ(m.done_.size(), 1u);
    ASSERT_TRUE(m.done_[0].last_success);
    episode_before = m.done_[0].episode;
    for (int j = 0; j < n; ++j) {
      ASSERT_FALSE(m.goals_[j].empty());
      before[j] = m.goals_[j].back();
      EXPECT_EQ(before[j].header.stamp, before[0].header.stamp) << "robot " << j;
    }
  }
  ros::NodeHandle nh;
  ros::Publisher tool = nh.advertise<geometry_msgs::PoseStamped>(
      "robot_" + std::to_string(r) + "/goal_tool", 1, true);
  // As rviz's tool sends it: a pose in some frame, stamped now.
  geometry_msgs::PoseStamped goal;
  goal.header.frame_id = "test_map";
  goal.header.stamp = ros::Time::now();
  goal.pose.position.x = m.p_.tool_x;
  goal.pose.position.y = m.p_.tool_y;
  goal.pose.orientation.w = 1.0;
  ros::WallDuration(0.5).sleep();  // the static transform reaches the relay
  tool.publish(goal);
  const double gx = m.p_.tool_x + m.p_.tool_frame_dx, gy = m.p_.tool_y + m.p_.tool_frame_dy;
  // Every goal topic carries the new set: one stamp, newer than the old set's.
  std::vector<geometry_msgs::PoseStamped> after(n);
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(m.mutex_);
        for (int j = 0; j < n; ++j)
          if (m.goals_[j].back().header.stamp <= before[j].header.stamp) return false;
        for (int j = 0; j < n; ++j) after[j] = m.goals_[j].back();
        return true;
      },
      m.p_.timeout_s))
      << "not every goal topic got a new set";
  for (int j = 0; j < n; ++j) {
    EXPECT_EQ(after[j].header.stamp, after[0].header.stamp) << "robot " << j;
    EXPECT_EQ(after[j].header.frame_id, "world") << "robot " << j;
    if (j == r) {
      EXPECT_NEAR(after[j].pose.position.x, gx, 1e-9);
      EXPECT_NEAR(after[j].pose.position.y, gy, 1e-9);
    } else {
      EXPECT_EQ(after[j].pose.position.x, before[j].pose.position.x) << "robot " << j;
      EXPECT_EQ(after[j].pose.position.y, before[j].pose.position.y) << "robot " << j;
    }
  }
  // The sim takes it as its next set, and the team solves it: robot r at its new goal.
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(m.mutex_);
        return m.done_.size() >= 2;
      },
      m.p_.timeout_s))
      << "the relayed set did not end";
  fcmnet::BaseSimStatus s;
  {
    std::lock_guard<std::mutex> lock(m.mutex_);
    s = m.done_[1];
  }
  EXPECT_EQ(s.episode, episode_before + 1);
  EXPECT_TRUE(s.last_success) << "the relayed set was not solved in " << s.last_steps;
  // Robot r's position at the period the set ended (the sim runs on afterwards, and its status
  // and odometry are separate topics: the newest odometry can be of a later period, or not in).
  std::pair<double, double> at_end;
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(m.mutex_);
        const auto it = m.pos_at_[r].find(s.header.stamp);
        if (it == m.pos_at_[r].end()) return false;
        at_end = it->second;
        return true;
      },
      m.p_.timeout_s))
      << "no odometry of robot " << r << " at the period the set ended (" << s.header.stamp << ")";
  std::lock_guard<std::mutex> lock(m.mutex_);
  std::printf("deploy (relay): the relayed set (stamp %.3f s) solved in %u periods\n",
              after[0].header.stamp.toSec(), s.last_steps);
  const double dx = at_end.first - gx, dy = at_end.second - gy;
  EXPECT_LT(std::hypot(dx, dy), m.p_.success_radius * m.p_.scale_m)
      << "robot " << r << " is not at its tool goal";
  // The markers: robot r's line ends at its new goal.
  ASSERT_TRUE(m.markers_);
  bool line = false;
  for (const auto& k : m.markers_->markers)
    if (k.ns == "line" && k.id == r && k.points.size() == 2) {
      line = true;
      EXPECT_NEAR(k.points[1].x, gx, 1e-9);
      EXPECT_NEAR(k.points[1].y, gy, 1e-9);
    }
  EXPECT_TRUE(line) << "no line marker for robot " << r;
}

}  // namespace
