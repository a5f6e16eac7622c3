// rostest node for deploy mode's goal authentication (deploy_goal_auth.test: deploy.launch with
// goal_auth:=true, base_sim_node's simulated bases, goal_relay_node issuing the tagged sets).
// What only the ROS graph shows: forged goal sets (untagged, tagged with another key, a genuine
// set altered, untagged goals on every robot_<j>/goal) do not change the episode the robots are
// on, are counted in each robot's ~status, and a genuine tool goal still starts a new one.
// With goal_auth:=false (rostest fcmnet deploy_goal_auth.test goal_auth:=false) the test fails,
// but only at its precondition (the relay has no key, so nothing is on goal_set): a variant that
// shows the untagged goals moving an unauthenticated team is still to be written. Private
// parameters: ~robots, ~timeout_s.
#include <diagnostic_msgs/DiagnosticStatus.h>
#include <geometry_msgs/PoseStamped.h>
#include <gtest/gtest.h>
#include <ros/ros.h>

#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "fcmnet/DeployLatency.h"
#include "fcmnet/GoalSet.h"
#include "fcmnet/core/deploy_auth.h"
#include "ros_test_util.h"

namespace {

using fcmnet::test::waitFor;

struct Monitor {
  explicit Monitor(int robots) : n(robots), latency(robots), status(robots) {
    for (int i = 0; i < n; ++i) {
      const std::string r = "robot_" + std::to_string(i);
      subs.push_back(nh.subscribe<fcmnet::DeployLatency>(
          r + "/deploy/latency", 1000, [this, i](const fcmnet::DeployLatency::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex);
            latency[i].push_back(*m);
          }));
      subs.push_back(nh.subscribe<diagnostic_msgs::DiagnosticStatus>(
          r + "/deploy/status", 100,
          [this, i](const diagnostic_msgs::DiagnosticStatus::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex);
            status[i].clear();
            for (const auto& kv : m->values) status[i][kv.key] = kv.value;
          }));
    }
    subs.push_back(
        nh.subscribe<fcmnet::GoalSet>("goal_set", 10, [this](const fcmnet::GoalSet::ConstPtr& m) {
          std::lock_guard<std::mutex> lock(mutex);
          genuine = m;
        }));
  }
  // The spinner's threads may be in a callback as the test ends: the subscriptions go first
  // (shutdown waits for a callback in progress), then the members they write.
  ~Monitor() {
    for (ros::Subscriber& s : subs) s.shutdown();
  }
  /// The episodes of robot i's steps with tick times in [from, to).
  std::vector<uint64_t> episodes(int i, double from, double to) {
    std::lock_guard<std::mutex> lock(mutex);
    std::vector<uint64_t> out;
    for (const auto& l : latency[i])
      if (l.header.stamp.toSec() >= from && l.header.stamp.toSec() < to) out.push_back(l.episode);
    return out;
  }
  uint64_t counter(int i, const std::string& key) {
    std::lock_guard<std::mutex> lock(mutex);
    const auto it = status[i].find(key);
    return it == status[i].end() ? 0 : std::stoull(it->second);
  }

  int n;
  ros::NodeHandle nh;
  std::vector<ros::Subscriber> subs;
  std::mutex mutex;
  std::vector<std::vector<fcmnet::DeployLatency>> latency;
  std::vector<std::map<std::string, std::string>> status;
  fcmnet::GoalSet::ConstPtr genuine;
};

int g_robots = 5;
double g_timeout_s = 120.0;

bool waitSimTime(double t) {
  return waitFor([&] { return ros::Time::now().toSec() >= t; }, g_timeout_s);
}

fcmnet::GoalSet shifted(const fcmnet::GoalSet& g, double stamp_s, double dx) {
  fcmnet::GoalSet f = g;
  f.header.stamp = ros::Time(stamp_s);
  for (auto& p : f.goals) p.x += dx;
  f.mac.clear();
  return f;
}

TEST(DeploySecurity, ForgedGoalsDoNotMoveTheRobots) {
  Monitor m(g_robots);
  ros::NodeHandle nh;
  // The team runs on the relay's first set.
  ASSERT_TRUE(waitSimTime(3.0)) << "simulated time did not reach 3 s";
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(m.mutex);
        return m.genuine != nullptr;
      },
      g_timeout_s))
      << "no set on goal_set";
  const double t0 = ros::Time::now().toSec();
  ASSERT_TRUE(waitSimTime(t0 + 1.0));
  // Robot 0 steps on that set (waited for: on a loaded machine it may start late).
  ASSERT_TRUE(waitFor([&] { return !m.episodes(0, t0, 1e9).empty(); }, g_timeout_s))
      << "robot 0 did not step";
  const std::vector<uint64_t> before = m.episodes(0, t0, 1e9);
  const uint64_t episode = before.back();
  fcmnet::GoalSet genuine;
  {
    std::lock_guard<std::mutex> lock(m.mutex);
    genuine = *m.genuine;
  }

  // The forgeries, each a newer set a few periods ahead (or the genuine stamp), latched.
  const double t_a = ros::Time::now().toSec();
  ros::Publisher set_pub = nh.advertise<fcmnet::GoalSet>("goal_set", 4, true);
  std::vector<ros::Publisher> goal_pub;
  for (int j = 0; j < g_robots; ++j)
    goal_pub.push_back(
        nh.advertise<geometry_msgs::PoseStamped>("robot_" + std::to_string(j) + "/goal", 1, true));
  // With goal_auth every robot (and this node) reads goal_set; without, the goal topics.
  waitFor([&] { return set_pub.getNumSubscribers() >= static_cast<uint32_t>(g_robots) + 1; }, 10.0);
  ros::WallDuration(1.0).sleep();  // the connections to the new publishers settle
  set_pub.publish(shifted(genuine, t_a + 0.55, 0.3));  // untagged
  fcmnet::GoalSet wrong_key = shifted(genuine, t_a + 0.65, -0.3);
  {
    std::array<uint8_t, fcmnet::kTeamKeyBytes> k{};
    k.fill(0x5a);
    std::vector<double> xy;
    for (const auto& p : wrong_key.goals) xy.insert(xy.end(), {p.x, p.y});
    const fcmnet::AuthTag tag = fcmnet::tagGoalSet(
        fcmnet::TeamKey(k),
        fcmnet::encodeGoalSet("/", wrong_key.header.stamp.sec, wrong_key.header.stamp.nsec,
                              wrong_key.header.frame_id, xy));
    wrong_key.mac.assign(tag.begin(), tag.end());
  }
  ros::WallDuration(0.2).sleep();  // one at a time through the robots' queues of 2
  set_pub.publish(wrong_key);
  ros::WallDuration(0.2).sleep();
  fcmnet::GoalSet altered = genuine;  // the genuine tag on a moved goal
  altered.goals[0].x += 0.2;
  set_pub.publish(altered);
  for (int j = 0; j < g_robots; ++j) {
    geometry_msgs::PoseStamped g;
    g.header.stamp = ros::Time(t_a + 0.75);
    g.header.frame_id = genuine.header.frame_id;
    g.pose.position.x = genuine.goals[j].x - 0.4;
    g.pose.position.y = genuine.goals[j].y;
    g.pose.orientation.w = 1.0;
    goal_pub[j].publish(g);
  }

  // Seconds later every robot is still on the genuine set's episode, and counted the forgeries.
  const double t_check = ros::Time::now().toSec() + 1.0;
  ASSERT_TRUE(waitSimTime(t_check + 2.0));
  for (int i = 0; i < g_robots; ++i) {
    const std::vector<uint64_t> after = m.episodes(i, t_check, t_check + 2.0);
    EXPECT_GE(after.size(), 5u) << "robot " << i << " stopped stepping";
    for (const uint64_t e : after) EXPECT_EQ(e, episode) << "robot " << i << " left its episode";
  }
  EXPECT_TRUE(waitFor(
      [&] {
        for (int i = 0; i < g_robots; ++i)
          if (m.counter(i, "goals_unauthenticated") < 3) return false;
        return true;
      },
      10.0))
      << "robot 0 counted " << m.counter(0, "goals_unauthenticated") << " unauthenticated sets";

  // A genuine tool goal (through the relay, which tags it) still starts a new episode.
  ros::Publisher tool = nh.advertise<geometry_msgs::PoseStamped>("robot_2/goal_tool", 1, true);
  ASSERT_TRUE(waitFor([&] { return tool.getNumSubscribers() >= 1; }, g_timeout_s));
  geometry_msgs::PoseStamped t;
  t.header.frame_id = genuine.header.frame_id;
  t.pose.position.x = 0.2;
  t.pose.position.y = -0.1;
  t.pose.orientation.w = 1.0;
  tool.publish(t);
  EXPECT_TRUE(waitFor(
      [&] {
        for (int i = 0; i < g_robots; ++i) {
          const auto e = m.episodes(i, 0, 1e12);
          if (e.empty() || e.back() <= episode) return false;
        }
        return true;
      },
      g_timeout_s))
      << "the relay's new set did not start a new episode";
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_deploy_security");
  ros::NodeHandle p("~");
  p.param("robots", g_robots, g_robots);
  p.param("timeout_s", g_timeout_s, g_timeout_s);
  ros::AsyncSpinner spinner(2);
  spinner.start();
  const int rc = RUN_ALL_TESTS();
  spinner.stop();
  ros::shutdown();
  return rc;
}
