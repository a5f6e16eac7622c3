// test_deploy's safety tests: ~stop and a tagged ~resume, a stale pose, shutdown, and repeated
// deadline failures (deploy_monitor.h; main in test_deploy.cpp).
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <std_srvs/SetBool.h>

#include <algorithm>
#include <csignal>
#include <cstdio>
#include <mutex>
#include <string>
#include <vector>

#include "deploy_monitor.h"
#include "fcmnet/DeployResume.h"
#include "fcmnet/core/deploy_auth.h"
#include "fcmnet/core/step_key.h"

namespace {

using fcmnet::test::waitFor;
using fcmnet::test::deploy::Cmd;
using fcmnet::test::deploy::cmdsBetween;
using fcmnet::test::deploy::g_monitor;
using fcmnet::test::deploy::Monitor;
using fcmnet::test::deploy::stepsBetween;
using fcmnet::test::deploy::waitSimTime;

/// Lifts robot i's stop as deploy_resume_node does: the challenge, then the team key's tag over
/// it (the key file the robot was given).
bool liftStop(int i, double timeout_s) {
  const std::string r = "/robot_" + std::to_string(i) + "/deploy";
  std::string key_file;
  if (!ros::param::get(r + "/team_key_file", key_file)) return false;
  const fcmnet::TeamKey key = fcmnet::loadTeamKey(key_file);
  if (!ros::service::waitForService(r + "/resume", ros::Duration(timeout_s))) return false;
  fcmnet::DeployResume ask;
  if (!ros::service::call(r + "/resume", ask) || !ask.response.stopped ||
      ask.response.challenge.size() != fcmnet::kStopChallengeBytes)
    return false;
  fcmnet::StopChallenge c{};
  std::copy(ask.response.challenge.begin(), ask.response.challenge.end(), c.begin());
  const fcmnet::AuthTag tag = fcmnet::tagStopLift(key, "/", static_cast<uint16_t>(i), c);
  fcmnet::DeployResume lift;
  lift.request.mac.assign(tag.begin(), tag.end());
  return ros::service::call(r + "/resume", lift) && lift.response.success && !lift.response.stopped;
}

TEST(Deploy, Safety) {
  Monitor& m = *g_monitor;
  if (m.p_.mode != "safety") GTEST_SKIP() << "mode " << m.p_.mode;
  const double T = m.p_.period_s;
  const int stopper = (m.p_.freeze_robot + 1) % m.p_.robots;
  const int killed = (m.p_.freeze_robot + 2) % m.p_.robots;
  const std::string stop_srv = "/robot_" + std::to_string(stopper) + "/deploy/stop";
  ASSERT_TRUE(ros::service::waitForService(stop_srv, ros::Duration(m.p_.timeout_s)));
  // The team runs: commands from every robot, not all zero.
  // (Waited for, not asked of the first seconds: on a loaded machine the robots may load their
  // weights after the simulation has run for a while.)
  ASSERT_TRUE(waitSimTime(2.0, m.p_.timeout_s)) << "simulated time did not reach 2 s";
  ASSERT_TRUE(waitFor([&] { return !cmdsBetween(m, stopper, 0, 1e9).empty(); }, m.p_.timeout_s))
      << "no command from robot " << stopper;

  // ~stop: zero Twist from the next period on, until resumed.
  std_srvs::SetBool stop;
  stop.request.data = true;
  ASSERT_TRUE(ros::service::call(stop_srv, stop));
  EXPECT_TRUE(stop.response.success);
  const double t_stop = ros::Time::now().toSec();
  ASSERT_TRUE(waitSimTime(t_stop + 1.0, m.p_.timeout_s));
  const std::vector<Cmd> stopped = cmdsBetween(m, stopper, t_stop + 2 * T, t_stop + 1.0);
  EXPECT_GE(stopped.size(), 5u);
  for (const Cmd& c : stopped) EXPECT_TRUE(c.zero()) << "robot " << stopper << " at " << c.t;
  // With the team key an untagged ~stop false lifts nothing (docs/security.md): still zero.
  stop.request.data = false;
  ASSERT_TRUE(ros::service::call(stop_srv, stop));
  EXPECT_FALSE(stop.response.success) << stop.response.message;
  const double t_refused = ros::Time::now().toSec();
  ASSERT_TRUE(waitSimTime(t_refused + 1.0, m.p_.timeout_s));
  const std::vector<Cmd> still = cmdsBetween(m, stopper, t_refused, t_refused + 1.0);
  EXPECT_GE(still.size(), 5u);
  for (const Cmd& c : still) EXPECT_TRUE(c.zero()) << "robot " << stopper << " at " << c.t;
  // ~resume with the key's tag over the stop's challenge lifts it.
  ASSERT_TRUE(liftStop(stopper, m.p_.timeout_s));
  const double t_resume = ros::Time::now().toSec();
  EXPECT_TRUE(waitFor(
      [&] {
        for (const Cmd& c : cmdsBetween(m, stopper, t_resume + 2 * T, 1e9))
          if (!c.zero()) return true;
        return false;
      },
      m.p_.timeout_s))
      << "robot " << stopper << " did not move again after a tagged ~resume";

  // A stale pose: the sim stops robot f's odometry at freeze_at_s.
  const int f = m.p_.freeze_robot;
  const double onset_wait = m.p_.freeze_at_s + m.p_.stale_s + 1.0;
  ASSERT_TRUE(waitSimTime(onset_wait, m.p_.timeout_s));
  double last_odom;
  {
    std::lock_guard<std::mutex> lock(m.mutex_);
    last_odom = m.last_odom_[f];
  }
  EXPECT_NEAR(last_odom, m.p_.freeze_at_s - T, 1e-6);
  const double onset = last_odom + m.p_.stale_s;  // stale from here on
  const std::vector<Cmd> before = cmdsBetween(m, f, 0, last_odom);
  int moving = 0;
  for (const Cmd& c : before) moving += c.zero() ? 0 : 1;
  EXPECT_GT(moving, 0) << "robot " << f << " never moved before its pose went stale";
  // From one period after the onset (one more for the receipt's race with /clock): every
  // command zero. Whether a command arrives at all in a given period is the loaded machine's
  // scheduling (the sim goes on without a late command after ~lockstep_timeout_s of wall time),
  // so no command is required in the first periods; the rule itself, stale from ~stale_s on, is
  // DeployMapping::poseStale's, tested with given times in test_sim_deploy_mapping.
  const std::vector<Cmd> after = cmdsBetween(m, f, onset + 2 * T, onset_wait);
  EXPECT_GE(after.size(), 3u);
  for (const Cmd& c : after) EXPECT_TRUE(c.zero()) << "robot " << f << " at " << c.t;

  // Shutdown: the last command of a robot that is stopped (SIGINT) is a zero Twist.
  const int pid = fcmnet::test::nodePid("/robot_" + std::to_string(killed) + "/deploy");
  ASSERT_GT(pid, 0);
  size_t count_before;
  {
    std::lock_guard<std::mutex> lock(m.mutex_);
    count_before = m.cmds_[killed].size();
  }
  ASSERT_EQ(::kill(pid, SIGINT), 0);
  ros::WallDuration(3.0).sleep();
  std::lock_guard<std::mutex> lock(m.mutex_);
  ASSERT_GT(m.cmds_[killed].size(), count_before);
  EXPECT_TRUE(m.cmds_[killed].back().zero()) << "robot " << killed << "'s last command";
}

TEST(Deploy, RepeatedDeadlineFailuresStopTheRobots) {
  Monitor& m = *g_monitor;
  if (m.p_.mode != "deadline") GTEST_SKIP() << "mode " << m.p_.mode;
  const int d = m.p_.drop_robot;
  ASSERT_GE(d, 0);
  ASSERT_TRUE(waitSimTime(3.0, m.p_.timeout_s)) << "simulated time did not reach 3 s";
  // Robot d's successors in the channels' chains (fixed order) lose an input message to the
  // deadline every step; after max_missed_steps such steps (from the first tick at 0.1 s) they
  // send zeros. The rule is per robot: the others, whose inputs arrive (a successor still passes
  // its own cells on, at its deadline), go on acting.
  const int n = m.p_.robots;
  std::vector<int> order(n), chain(n);
  fcmnet::robotOrder(fcmnet::StepKey{}, n, false, order.data());
  std::vector<bool> downstream(n, false);
  for (int k = 0; k < n; ++k) {
    fcmnet::channelChain(k, order.data(), n, chain.data());
    for (int p = 0; p + 1 < n; ++p)
      if (chain[p] == d) downstream[chain[p + 1]] = true;
  }
  const double from = 0.1 * (m.p_.max_missed_steps + 2);
  for (int i = 0; i < n; ++i) {
    const std::vector<Cmd> cmds = cmdsBetween(m, i, from, 3.0);
    EXPECT_GE(cmds.size(), 10u) << "robot " << i;
    int moving = 0;
    for (const Cmd& c : cmds) moving += c.zero() ? 0 : 1;
    std::printf("deploy (deadline): robot %d (%s): %d of %zu commands not zero\n", i,
                downstream[i] ? "after the silent robot" : "inputs intact", moving, cmds.size());
    if (downstream[i])
      EXPECT_EQ(moving, 0) << "robot " << i << " kept moving on degraded steps";
    else
      EXPECT_GT(moving, 0) << "robot " << i << " receives its messages: it should act";
  }
}

}  // namespace
