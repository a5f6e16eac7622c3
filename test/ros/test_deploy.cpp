// rostest node for deploy mode (deploy_node per robot + base_sim_node, simulated time). Private
// parameters:
//   ~mode            solve: every goal set must be solved within ~max_steps_allowed periods;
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
#include <gtest/gtest.h>
#include <nav_msgs/Odometry.h>
#include <ros/ros.h>
#include <std_srvs/SetBool.h>
#include <tf2_ros/static_transform_broadcaster.h>
#include <visualization_msgs/MarkerArray.h>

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
#include "fcmnet/DeployResume.h"
#include "fcmnet/core/deploy_auth.h"
#include "fcmnet/core/step_key.h"

#include "ros_test_util.h"

namespace {

using fcmnet::test::waitFor;

struct Params {
  std::string mode = "solve";
  int robots = 5, episodes = 20, max_steps_allowed = 45, freeze_robot = 0, drop_robot = -1;
  int max_missed_steps = 3;
  double stale_s = 0.5, period_s = 0.1, freeze_at_s = 8.0, timeout_s = 240.0;
  double goal_stale_s = 0.5, scale_m = 1.0, success_radius = 0.1;
  int tool_robot = 2;
  double tool_x = 0.3, tool_y = -0.2, tool_frame_dx = 0.1, tool_frame_dy = 0.05;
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
        latency_(p.robots) {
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
      const boost::function<void(const geometry_msgs::PoseStamped::ConstPtr&)> on_goal =
          [this, i](const geometry_msgs::PoseStamped::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex_);
            goals_[i].push_back(*m);
          };
      goal_subs_.push_back(nh_.subscribe<geometry_msgs::PoseStamped>(r + "/goal", 100, on_goal));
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
  std::vector<ros::Subscriber> cmd_subs_, odom_subs_, latency_subs_, goal_subs_;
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

/// Robot i's steps (its ~latency messages: one per step whose action went out) with tick times in
/// [from, to).
int stepsBetween(Monitor& m, int i, double from, double to) {
  std::lock_guard<std::mutex> lock(m.mutex_);
  int k = 0;
  for (const auto& l : m.latency_[i]) {
    const double t = l.header.stamp.toSec();
    k += (t >= from && t < to) ? 1 : 0;
  }
  return k;
}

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
  // The goals the robots got (latched) arrived before the clock started: at time 0.
  std::vector<geometry_msgs::PoseStamped> set(n);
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
  // The sim's one set is solved, then held.
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(m.mutex_);
        return m.finished_;
      },
      m.p_.timeout_s))
      << "the sim's first set was not solved";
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
