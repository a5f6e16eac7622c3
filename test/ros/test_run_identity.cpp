// A restarted world_node is followed by running robots under auth (docs/security.md, "Runs"):
// run_identity.test respawns the world after every few episodes; each new world announces a new
// run, and the policy robots (one process each, with the team key) adopt it and keep acting in
// it. Waits generously; no wall-clock bound is asserted.
#include <gtest/gtest.h>
#include <ros/ros.h>

#include <map>
#include <mutex>
#include <vector>

#include "fcmnet/PolicyStep.h"
#include "fcmnet/RunAnnouncement.h"
#include "fcmnet/WorldStats.h"
#include "ros_test_util.h"

namespace {

struct Watch {
  std::mutex mutex;
  std::vector<uint64_t> runs;  ///< announced nonces, in order, each once
  /// Per robot: its acting steps reported after it had adopted a second run.
  std::map<int, uint64_t> steps_in_later_run;
  std::map<int, fcmnet::PolicyStep> last;
  /// world_stats of the announced runs after the first: the last one seen, and its run's index.
  fcmnet::WorldStats later_stats;
  bool have_later_stats = false;
};

TEST(RunIdentity, RobotsFollowARestartedWorld) {
  ros::NodeHandle nh;
  int robots = 2;
  ros::param::param("~robots", robots, robots);
  Watch w;
  auto announced = [&](const fcmnet::RunAnnouncement::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(w.mutex);
    EXPECT_EQ(m->mac.size(), 32u);  // tagged under the team key
    EXPECT_EQ(m->team_namespace, "/");
    if (w.runs.empty() || w.runs.back() != m->run_nonce) w.runs.push_back(m->run_nonce);
  };
  ros::Subscriber runs = nh.subscribe<fcmnet::RunAnnouncement>("run_announcement", 10, announced);
  auto stats = [&](const fcmnet::WorldStats::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(w.mutex);
    if (w.runs.size() >= 2) {
      w.later_stats = *m;
      w.have_later_stats = true;
    }
  };
  ros::Subscriber st = nh.subscribe<fcmnet::WorldStats>("world_stats", 1000, stats);
  std::vector<ros::Subscriber> steps;
  for (int i = 0; i < robots; ++i) {
    boost::function<void(const fcmnet::PolicyStep::ConstPtr&)> cb =
        [&, i](const fcmnet::PolicyStep::ConstPtr& m) {
          std::lock_guard<std::mutex> lock(w.mutex);
          if (m->runs_adopted >= 2) ++w.steps_in_later_run[i];
          w.last[i] = *m;
        };
    steps.push_back(
        nh.subscribe<fcmnet::PolicyStep>("robot_" + std::to_string(i) + "/fcmnet/step", 1000, cb));
  }
  // Two worlds announced, and every robot acting for 30 steps after adopting the second run.
  const bool followed = fcmnet::test::waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(w.mutex);
        // world_stats comes at an episode's end: the later world's may follow the robots' 30th
        // step of its run, so it is waited for as well (seen once: asserted before it came).
        if (w.runs.size() < 2 || !w.have_later_stats) return false;
        for (int i = 0; i < robots; ++i)
          if (w.steps_in_later_run[i] < 30) return false;
        return true;
      },
      150.0);
  std::lock_guard<std::mutex> lock(w.mutex);
  ASSERT_TRUE(followed) << w.runs.size() << " runs announced; robot 0 acted "
                        << w.steps_in_later_run[0] << " steps after a second run";
  EXPECT_NE(w.runs[0], w.runs[1]);
  for (int i = 0; i < robots; ++i) {
    const fcmnet::PolicyStep& s = w.last[i];
    EXPECT_GE(s.runs_adopted, 2u) << "robot " << i;
    EXPECT_EQ(s.announcements_refused, 0u) << "robot " << i;
    EXPECT_EQ(s.dropped_unauthenticated, 0u) << "robot " << i;
    EXPECT_EQ(s.observations_unauthenticated, 0u) << "robot " << i;
    std::printf("robot %d: runs adopted %lu, dropped other run %lu, observations stale %lu\n", i,
                static_cast<unsigned long>(s.runs_adopted),
                static_cast<unsigned long>(s.dropped_other_run),
                static_cast<unsigned long>(s.observations_stale));
  }
  // The later world takes the robots' actions: none unauthenticated, none of another run.
  ASSERT_TRUE(w.have_later_stats);
  for (int i = 0; i < robots; ++i) {
    EXPECT_EQ(w.later_stats.unauthenticated_actions.at(i), 0u) << "robot " << i;
    std::printf("later world, robot %d: missed %u, other run %u, rejected %u of %lu steps\n", i,
                w.later_stats.missed_actions.at(i), w.later_stats.other_run_actions.at(i),
                w.later_stats.rejected_actions.at(i),
                static_cast<unsigned long>(w.later_stats.total_steps));
  }
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_run_identity");
  ros::AsyncSpinner spinner(2);
  spinner.start();
  return RUN_ALL_TESTS();
}
