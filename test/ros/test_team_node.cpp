// rostest node for a simulated team (world_node + controller nodes). Private parameters:
//   ~robots          team size the launch started
//   ~min_episodes    episodes that must finish within ~timeout_s (0: don't wait for episodes)
//   ~min_successes   of those, how many must be solved
//   ~silent_robot    index of a robot without a controller (-1: none); its actions must be counted
//                    as missed, everyone else's not, and the world must keep stepping
//   ~min_steps       steps the world must take within ~timeout_s
//   ~timeout_s       bound on every wait (wall time)
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <tf2_msgs/TFMessage.h>
#include <visualization_msgs/MarkerArray.h>

#include <cmath>
#include <map>
#include <mutex>

#include "fcmnet/EpisodeResult.h"
#include "fcmnet/Observation.h"
#include "fcmnet/WorldStats.h"

#include "ros_test_util.h"

namespace {

struct Params {
  int robots = 5, min_episodes = 1, min_successes = 1, silent_robot = -1, min_steps = 0;
  double timeout_s = 60.0;
};

Params readParams() {
  ros::NodeHandle p("~");
  Params q;
  p.param("robots", q.robots, q.robots);
  p.param("min_episodes", q.min_episodes, q.min_episodes);
  p.param("min_successes", q.min_successes, q.min_successes);
  p.param("silent_robot", q.silent_robot, q.silent_robot);
  p.param("min_steps", q.min_steps, q.min_steps);
  p.param("timeout_s", q.timeout_s, q.timeout_s);
  return q;
}

using fcmnet::test::waitFor;

/// Everything the tests observe, subscribed once for the whole process (per-test subscriptions
/// would race with callbacks in flight on the spinner threads when a fixture is destroyed). tf is
/// read from /tf directly (child frame -> stamp -> translation): the world publishes thousands of
/// transforms per second in lockstep, and the test must check every stamp, not an interpolation.
class Monitor {
 public:
  explicit Monitor(const Params& p) : p_(p) {
    tf_sub_ = nh_.subscribe("/tf", 1000, &Monitor::onTf, this);
    result_sub_ = nh_.subscribe("episode_result", 100, &Monitor::onResult, this);
    stats_sub_ = nh_.subscribe("world_stats", 100, &Monitor::onStats, this);
    marker_sub_ = nh_.subscribe("markers", 10, &Monitor::onMarkers, this);
    for (int i = 0; i < p_.robots; ++i) {
      boost::function<void(const fcmnet::Observation::ConstPtr&)> cb =
          [this](const fcmnet::Observation::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex_);
            last_obs_[m->robot] = m;
          };
      obs_subs_.push_back(nh_.subscribe<fcmnet::Observation>(
          "robot_" + std::to_string(i) + "/observation", 10, cb));
    }
  }
  void onResult(const fcmnet::EpisodeResult::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex_);
    results_.push_back(*m);
  }
  void onStats(const fcmnet::WorldStats::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!first_stats_) first_stats_ = m;
    stats_ = m;
  }
  void onTf(const tf2_msgs::TFMessage::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& t : m->transforms) {
      auto& per_stamp = tf_[t.child_frame_id];
      per_stamp[t.header.stamp.toNSec()] = t;
      tf_parent_[t.child_frame_id] = t.header.frame_id;
      while (per_stamp.size() > 20000) per_stamp.erase(per_stamp.begin());
    }
  }
  /// The transform of `child` published with exactly `stamp`, if any (caller holds mutex_).
  const geometry_msgs::TransformStamped* tfAt(const std::string& child, const ros::Time& stamp) {
    auto it = tf_.find(child);
    if (it == tf_.end()) return nullptr;
    auto jt = it->second.find(stamp.toNSec());
    return jt == it->second.end() ? nullptr : &jt->second;
  }
  void onMarkers(const visualization_msgs::MarkerArray::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex_);
    markers_ = m;
  }

  Params p_;
  ros::NodeHandle nh_;
  std::map<std::string, std::map<uint64_t, geometry_msgs::TransformStamped>> tf_;
  std::map<std::string, std::string> tf_parent_;
  ros::Subscriber tf_sub_, result_sub_, stats_sub_, marker_sub_;
  std::vector<ros::Subscriber> obs_subs_;
  std::mutex mutex_;
  std::vector<fcmnet::EpisodeResult> results_;
  fcmnet::WorldStats::ConstPtr stats_, first_stats_;
  visualization_msgs::MarkerArray::ConstPtr markers_;
  std::map<int, fcmnet::Observation::ConstPtr> last_obs_;
};

Monitor* g_monitor = nullptr;

class Team : public ::testing::Test {
 protected:
  void SetUp() override { ASSERT_NE(g_monitor, nullptr); }
  Monitor& m_ = *g_monitor;
  const Params& p_ = g_monitor->p_;
  std::mutex& mutex_ = g_monitor->mutex_;
  std::vector<fcmnet::EpisodeResult>& results_ = g_monitor->results_;
  fcmnet::WorldStats::ConstPtr& stats_ = g_monitor->stats_;
  fcmnet::WorldStats::ConstPtr& first_stats_ = g_monitor->first_stats_;
  visualization_msgs::MarkerArray::ConstPtr& markers_ = g_monitor->markers_;
  std::map<int, fcmnet::Observation::ConstPtr>& last_obs_ = g_monitor->last_obs_;
};

TEST_F(Team, FinishesEpisodes) {
  if (p_.min_episodes == 0) GTEST_SKIP() << "this launch checks stepping, not episodes";
  const bool done = waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(mutex_);
        return static_cast<int>(results_.size()) >= p_.min_episodes;
      },
      p_.timeout_s);
  std::lock_guard<std::mutex> lock(mutex_);
  ASSERT_TRUE(done) << "only " << results_.size() << " of " << p_.min_episodes
                    << " episodes finished in " << p_.timeout_s << " s";
  int successes = 0;
  for (const auto& r : results_) {
    successes += r.success;
    EXPECT_EQ(r.returns.size(), static_cast<size_t>(p_.robots));
    EXPECT_GT(r.length, 0u);
    if (r.success) {
      EXPECT_LT(r.length, 1024u);
    }
    if (p_.silent_robot < 0) {
      EXPECT_EQ(r.missed_actions, 0u) << "episode " << r.episode;
    }
  }
  EXPECT_GE(successes, p_.min_successes);
}

TEST_F(Team, PublishesTfMatchingObservations) {
  // Every robot's base_link must match the position in its observation with the same stamp, and
  // its goal frame the goal another robot observes.
  for (int i = 0; i < p_.robots; ++i) {
    const std::string base = "robot_" + std::to_string(i) + "/base_link";
    const std::string goal = "robot_" + std::to_string(i) + "/goal";
    const int j = (i + 1) % p_.robots;
    fcmnet::Observation::ConstPtr obs, other;
    geometry_msgs::TransformStamped t, g;
    ASSERT_TRUE(waitFor(
        [&] {
          std::lock_guard<std::mutex> lock(mutex_);
          auto it = last_obs_.find(i), jt = last_obs_.find(j);
          if (it == last_obs_.end() || jt == last_obs_.end()) return false;
          obs = it->second;
          other = jt->second;
          const auto* a = m_.tfAt(base, obs->header.stamp);
          const auto* b = m_.tfAt(goal, other->header.stamp);
          if (!a || !b) return false;
          t = *a;
          g = *b;
          return true;
        },
        p_.timeout_s))
        << "no tf for " << base << " / " << goal << " at an observation's stamp";
    EXPECT_EQ(t.header.frame_id, "world");
    EXPECT_EQ(g.header.frame_id, "world");
    ASSERT_EQ(obs->data.size(), static_cast<size_t>(4 + 2 * (p_.robots - 1)));
    EXPECT_NEAR(t.transform.translation.x, obs->data[0], 1e-5);
    EXPECT_NEAR(t.transform.translation.y, obs->data[1], 1e-5);
    EXPECT_DOUBLE_EQ(t.transform.translation.z, 0.0);
    EXPECT_DOUBLE_EQ(t.transform.rotation.w, 1.0);
    const int slot = i < j ? i : i - 1;  // j's observation lists the others' goals, skipping j
    EXPECT_NEAR(g.transform.translation.x, other->data[4 + 2 * slot], 1e-5);
    EXPECT_NEAR(g.transform.translation.y, other->data[5 + 2 * slot], 1e-5);
  }
}

TEST_F(Team, PublishesMarkers) {
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(mutex_);
        return markers_ != nullptr;
      },
      p_.timeout_s))
      << "no MarkerArray on markers";
  std::lock_guard<std::mutex> lock(mutex_);
  int robots = 0, goals = 0;
  for (const auto& m : markers_->markers) {
    EXPECT_EQ(m.header.frame_id, "world");
    if (m.ns == "robots") ++robots;
    if (m.ns == "goals") ++goals;
  }
  EXPECT_EQ(robots, p_.robots);
  EXPECT_EQ(goals, p_.robots);
  // Robot i and its goal share a colour.
  for (const auto& r : markers_->markers)
    for (const auto& g : markers_->markers)
      if (r.ns == "robots" && g.ns == "goals" && r.id == g.id) {
        EXPECT_FLOAT_EQ(r.color.r, g.color.r);
        EXPECT_FLOAT_EQ(r.color.g, g.color.g);
        EXPECT_FLOAT_EQ(r.color.b, g.color.b);
      }
}

TEST_F(Team, KeepsSteppingAndCountsMissedActions) {
  const bool stepped = waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(mutex_);
        return stats_ && first_stats_ &&
               stats_->total_steps >=
                   first_stats_->total_steps + static_cast<uint64_t>(p_.min_steps);
      },
      p_.timeout_s);
  std::lock_guard<std::mutex> lock(mutex_);
  ASSERT_TRUE(stats_ != nullptr) << "no world_stats";
  ASSERT_TRUE(stepped) << "world took only " << stats_->total_steps - first_stats_->total_steps
                       << " steps, expected " << p_.min_steps;
  ASSERT_EQ(stats_->missed_actions.size(), static_cast<size_t>(p_.robots));
  for (int i = 0; i < p_.robots; ++i) {
    if (i == p_.silent_robot) {
      // Every step since the robots connected waited for it; allow the first few to be spent
      // connecting.
      EXPECT_GE(stats_->missed_actions[i] + 5, stats_->total_steps - first_stats_->total_steps)
          << "silent robot " << i;
      EXPECT_GT(stats_->missed_actions[i], 0u);
    } else {
      EXPECT_EQ(stats_->missed_actions[i], 0u)
          << "robot " << i << " answered but was counted missed";
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_team");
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
