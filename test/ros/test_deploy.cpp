// rostest node for deploy mode (deploy_node per robot + base_sim_node, simulated time). Private
// parameters:
//   ~mode            solve: every goal set must be solved within ~max_steps_allowed periods;
//                    report: the same run, success rate and mean steps only printed;
//                    safety: ~stop, a stale pose (the sim freezes ~freeze_robot's odometry at
//                    ~freeze_at_s) and shutdown must give a zero Twist;
//                    deadline: ~drop_robot sends no messages, so its successors' steps lose
//                    messages to their deadline: zero Twists after ~max_missed_steps
//   ~robots, ~episodes, ~max_steps_allowed, ~stale_s, ~period_s, ~freeze_robot, ~freeze_at_s
//   ~timeout_s       bound on every wait (wall time)
#include <geometry_msgs/Twist.h>
#include <gtest/gtest.h>
#include <nav_msgs/Odometry.h>
#include <ros/ros.h>
#include <std_srvs/SetBool.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <map>
#include <mutex>
#include <vector>

#include <xmlrpcpp/XmlRpcValue.h>

#include "fcmnet/BaseSimStatus.h"
#include "fcmnet/DeployLatency.h"
#include "fcmnet/core/step_key.h"

#include "ros_test_util.h"

namespace {

using fcmnet::test::waitFor;

struct Params {
  std::string mode = "solve";
  int robots = 5, episodes = 20, max_steps_allowed = 45, freeze_robot = 0, drop_robot = -1;
  int max_missed_steps = 3;
  double stale_s = 0.5, period_s = 0.1, freeze_at_s = 8.0, timeout_s = 240.0;
};

Params readParams() {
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
      : p_(p), cmds_(p.robots), last_odom_(p.robots, -1.0), latency_(p.robots) {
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
          };
      odom_subs_.push_back(nh_.subscribe<nav_msgs::Odometry>(r + "/odom", 100, on_odom));
      const boost::function<void(const fcmnet::DeployLatency::ConstPtr&)> on_latency =
          [this, i](const fcmnet::DeployLatency::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex_);
            latency_[i].push_back(*m);
          };
      latency_subs_.push_back(
          nh_.subscribe<fcmnet::DeployLatency>(r + "/deploy/latency", 1000, on_latency));
    }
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
  std::vector<ros::Subscriber> cmd_subs_, odom_subs_, latency_subs_;
  std::mutex mutex_;
  std::vector<fcmnet::BaseSimStatus> done_;
  bool finished_ = false;
  fcmnet::BaseSimStatus::ConstPtr last_status_;
  std::vector<std::vector<Cmd>> cmds_;
  std::vector<double> last_odom_;
  std::vector<std::vector<fcmnet::DeployLatency>> latency_;
};

Monitor* g_monitor = nullptr;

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
  int solved = 0, within = 0;
  double steps = 0;
  uint32_t worst = 0;
  for (const auto& s : m.done_) {
    solved += s.last_success ? 1 : 0;
    within += (s.last_success && int(s.last_steps) <= m.p_.max_steps_allowed) ? 1 : 0;
    steps += s.last_steps;
    worst = std::max(worst, s.last_steps);
  }
  const int n = static_cast<int>(m.done_.size());
  std::printf("deploy (%s): periods per set:", m.p_.mode.c_str());
  for (const auto& s : m.done_)
    std::printf(" %u%s", s.last_steps, s.last_success ? "" : "(failed)");
  std::printf("\n");
  std::printf(
      "deploy (%s): %d goal sets, success rate %.3f, within %d steps %.3f, mean steps %.2f, "
      "max %u\n",
      m.p_.mode.c_str(), n, double(solved) / n, m.p_.max_steps_allowed, double(within) / n,
      steps / n, worst);
  std::fflush(stdout);
  RecordProperty("success_rate", std::to_string(double(solved) / n));
  RecordProperty("mean_steps", std::to_string(steps / n));
  RecordProperty("max_steps", std::to_string(worst));
  EXPECT_EQ(n, m.p_.episodes);
  if (m.p_.mode == "solve") {
    for (const auto& s : m.done_) {
      EXPECT_TRUE(s.last_success) << "set " << s.episode << " not solved in " << s.last_steps;
      EXPECT_LE(int(s.last_steps), m.p_.max_steps_allowed) << "set " << s.episode;
    }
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

/// Robot i's commands received at simulated times in [from, to).
std::vector<Cmd> cmdsBetween(Monitor& m, int i, double from, double to) {
  std::lock_guard<std::mutex> lock(m.mutex_);
  std::vector<Cmd> out;
  for (const Cmd& c : m.cmds_[i])
    if (c.t >= from && c.t < to) out.push_back(c);
  return out;
}

bool waitSimTime(double t, double timeout_s) {
  return waitFor([&] { return ros::Time::now().toSec() >= t; }, timeout_s);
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
  ASSERT_TRUE(waitSimTime(2.0, m.p_.timeout_s)) << "simulated time did not reach 2 s";
  ASSERT_FALSE(cmdsBetween(m, stopper, 0, 2.0).empty());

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
  stop.request.data = false;
  ASSERT_TRUE(ros::service::call(stop_srv, stop));
  const double t_resume = ros::Time::now().toSec();
  EXPECT_TRUE(waitFor(
      [&] {
        for (const Cmd& c : cmdsBetween(m, stopper, t_resume + 2 * T, 1e9))
          if (!c.zero()) return true;
        return false;
      },
      m.p_.timeout_s))
      << "robot " << stopper << " did not move again after ~stop false";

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
  // Within one period of the onset (one more for the receipt's race with /clock): zero.
  const std::vector<Cmd> after = cmdsBetween(m, f, onset + 2 * T, onset_wait);
  EXPECT_GE(after.size(), 3u);
  for (const Cmd& c : after) EXPECT_TRUE(c.zero()) << "robot " << f << " at " << c.t;
  bool zero_in_time = false;
  for (const Cmd& c : cmdsBetween(m, f, onset, onset + 2 * T + 1e-6))
    zero_in_time = zero_in_time || c.zero();
  EXPECT_TRUE(zero_in_time) << "no zero Twist within one period of the pose going stale at "
                            << onset;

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

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_deploy");
  ros::AsyncSpinner spinner(2);
  spinner.start();
  int rc = 0;
  {
    Monitor monitor(readParams());
    g_monitor = &monitor;
    rc = RUN_ALL_TESTS();
    spinner.stop();
    g_monitor = nullptr;
  }
  ros::shutdown();
  return rc;
}
