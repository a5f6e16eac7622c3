// rostest node for deploy mode: the goal sets solved and the latency reported (the node's
// parameters and what it observes: deploy_monitor.h; ~stop, stale poses and deadlines:
// test_deploy_safety.cpp; stale and relayed goals: test_deploy_goals.cpp). This file is linked
// first, so its tests run first: NoRobotSubscribesToItsOwnGoal before the safety test kills a
// robot.
#include <gtest/gtest.h>
#include <ros/ros.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <mutex>
#include <string>
#include <vector>

#include <xmlrpcpp/XmlRpcValue.h>

#include "deploy_monitor.h"

namespace {

using fcmnet::test::waitFor;
using fcmnet::test::deploy::Cmd;
using fcmnet::test::deploy::cmdsBetween;
using fcmnet::test::deploy::g_monitor;
using fcmnet::test::deploy::Monitor;
using fcmnet::test::deploy::stepsBetween;
using fcmnet::test::deploy::waitSimTime;

// Runs first: the safety test stops a robot.
TEST(Deploy, NoRobotSubscribesToItsOwnGoal) {
  Monitor& m = *g_monitor;
  XmlRpc::XmlRpcValue args, result, payload;
  args[0] = ros::this_node::getName();
  ASSERT_TRUE(waitFor(
      [&] {
        if (!ros::master::execute("getSystemState", args, result, payload, true)) return false;
        int complete = 0;
        for (int k = 0; k < payload[1].size(); ++k)  // [topic, [subscriber nodes]]
          for (int i = 0; i < m.p_.robots; ++i)
            if (static_cast<std::string>(payload[1][k][0]) ==
                    "/robot_" + std::to_string(i) + "/goal" &&
                payload[1][k][1].size() >= m.p_.robots - 1)
              ++complete;
        return complete == m.p_.robots;
      },
      m.p_.timeout_s));
  for (int k = 0; k < payload[1].size(); ++k)
    for (int i = 0; i < m.p_.robots; ++i) {
      if (static_cast<std::string>(payload[1][k][0]) != "/robot_" + std::to_string(i) + "/goal")
        continue;
      for (int s = 0; s < payload[1][k][1].size(); ++s)
        EXPECT_NE(static_cast<std::string>(payload[1][k][1][s]),
                  "/robot_" + std::to_string(i) + "/deploy")
            << "robot " << i << " subscribes to its own goal";
    }
}

TEST(Deploy, GoalSetsAreSolved) {
  Monitor& m = *g_monitor;
  if (m.p_.mode != "solve" && m.p_.mode != "report") GTEST_SKIP() << "mode " << m.p_.mode;
  const bool done = waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(m.mutex_);
        return m.finished_;
      },
      m.p_.timeout_s);
  std::lock_guard<std::mutex> lock(m.mutex_);
  ASSERT_TRUE(done) << "the sim finished " << m.done_.size() << " of " << m.p_.episodes
                    << " goal sets within " << m.p_.timeout_s << " s (wall)";
  // A period in which some robot did not act on time on its full inputs (deploy_monitor.h) can
  // cost the team that period and one more (a no-op, or a move on zeroed messages to undo): the
  // bound on a set's periods is the policy's, on the periods where it was given the chance.
  // Those periods are wall-clock effects of the machine's load (docs/testing.md, "Flaky
  // rostests"); most periods must be clean, or the run says nothing about the team.
  int solved = 0, within = 0, degraded_total = 0;
  double steps = 0;
  uint32_t worst = 0;
  std::vector<int> degraded;
  for (const auto& s : m.done_) {
    const int64_t k_end = std::llround(s.header.stamp.toSec() / m.p_.period_s);
    degraded.push_back(m.degradedPeriods(k_end - int64_t(s.last_steps), k_end));
    degraded_total += degraded.back();
    const int allowed = m.p_.max_steps_allowed + 2 * degraded.back();
    solved += s.last_success ? 1 : 0;
    within += (s.last_success && int(s.last_steps) <= allowed) ? 1 : 0;
    steps += s.last_steps;
    worst = std::max(worst, s.last_steps);
  }
  const int n = static_cast<int>(m.done_.size());
  std::printf("deploy (%s): periods per set [degraded]:", m.p_.mode.c_str());
  for (size_t k = 0; k < m.done_.size(); ++k)
    std::printf(" %u%s[%d]", m.done_[k].last_steps, m.done_[k].last_success ? "" : "(failed)",
                degraded[k]);
  std::printf("\n");
  std::printf(
      "deploy (%s): %d goal sets, success rate %.3f, within %d steps (+2 per degraded period) "
      "%.3f, mean steps %.2f, max %u, %d of %.0f periods degraded\n",
      m.p_.mode.c_str(), n, double(solved) / n, m.p_.max_steps_allowed, double(within) / n,
      steps / n, worst, degraded_total, steps);
  std::fflush(stdout);
  RecordProperty("success_rate", std::to_string(double(solved) / n));
  RecordProperty("mean_steps", std::to_string(steps / n));
  RecordProperty("max_steps", std::to_string(worst));
  RecordProperty("degraded_periods", degraded_total);
  EXPECT_EQ(n, m.p_.episodes);
  if (m.p_.mode == "solve") {
    for (size_t k = 0; k < m.done_.size(); ++k) {
      const auto& s = m.done_[k];
      const int allowed = m.p_.max_steps_allowed + 2 * degraded[k];
      EXPECT_TRUE(s.last_success || int(s.last_steps) <= allowed)
          << "set " << s.episode << " not solved in " << s.last_steps << " periods, " << degraded[k]
          << " of them degraded";
      EXPECT_LE(int(s.last_steps), allowed)
          << "set " << s.episode << ": " << degraded[k] << " periods degraded";
    }
    EXPECT_LE(2 * degraded_total, int(steps))
        << "more than half the periods degraded: the team's messages miss their deadlines";
  }
}

// After GoalSetsAreSolved: every robot reported its control steps' latency on ~latency (well
// formed; the values are printed, never compared with a bound: the machine is shared).
TEST(Deploy, LatencyIsReported) {
  Monitor& m = *g_monitor;
  if (m.p_.mode != "solve" && m.p_.mode != "report") GTEST_SKIP() << "mode " << m.p_.mode;
  std::lock_guard<std::mutex> lock(m.mutex_);
  for (int i = 0; i < m.p_.robots; ++i) {
    const auto& l = m.latency_[i];
    ASSERT_FALSE(l.empty()) << "robot " << i << " published no latency";
    std::vector<double> from_pose, from_tick;
    for (size_t k = 0; k < l.size(); ++k) {
      EXPECT_EQ(l[k].robot, i);
      EXPECT_TRUE(std::isfinite(l[k].from_pose_s) && l[k].from_pose_s >= 0) << l[k].from_pose_s;
      EXPECT_TRUE(std::isfinite(l[k].from_tick_s) && l[k].from_tick_s >= 0) << l[k].from_tick_s;
      EXPECT_TRUE(std::isfinite(l[k].tick_late_s));
      if (k > 0) {
        EXPECT_LT(l[k - 1].header.stamp, l[k].header.stamp) << "one per tick";
      }
      from_pose.push_back(l[k].from_pose_s);
      from_tick.push_back(l[k].from_tick_s);
    }
    std::sort(from_pose.begin(), from_pose.end());
    std::sort(from_tick.begin(), from_tick.end());
    std::printf(
        "deploy (%s): robot %d latency over %zu steps: pose -> cmd_vel median %.2f ms, "
        "tick -> cmd_vel median %.2f ms\n",
        m.p_.mode.c_str(), i, l.size(), 1e3 * from_pose[from_pose.size() / 2],
        1e3 * from_tick[from_tick.size() / 2]);
  }
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_deploy");
  ros::AsyncSpinner spinner(2);
  spinner.start();
  int rc = 0;
  {
    Monitor monitor(fcmnet::test::deploy::readParams());
    g_monitor = &monitor;
    rc = RUN_ALL_TESTS();
    spinner.stop();
    g_monitor = nullptr;
  }
  ros::shutdown();
  return rc;
}
