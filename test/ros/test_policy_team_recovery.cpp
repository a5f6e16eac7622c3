// test_policy_team's tests of a recorded bag (replayed offline to the same decisions) and of a
// robot killed mid-run (policy_team_replayer.h; main in test_policy_team.cpp).
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <signal.h>

#include <cstdio>
#include <mutex>
#include <string>
#include <vector>

#include "policy_team_replayer.h"

namespace {

using fcmnet::test::nodePid;
using fcmnet::test::waitFor;
using fcmnet::test::policy_team::g_replayer;
using fcmnet::test::policy_team::Replayer;

TEST(PolicyTeam, RecordedBagReplaysOffline) {
  Replayer& r = *g_replayer;
  if (r.p_.record_bag.empty()) GTEST_SKIP() << "~record_bag is off in this launch";
  // The team is stepping (the centralized replay compares steps, so observations and reports
  // arrive) and every robot's inbox is linked to all its peers: only then does the recording
  // start. A link that came up late (a loaded machine, a world stepping within milliseconds)
  // would leave steps without their messages beyond the first episode.
  ASSERT_TRUE(waitFor(
      [&] {
        for (const auto& sub : r.inbox_subs_)
          if (int(sub.getNumPublishers()) < r.n_ - 1) return false;
        std::lock_guard<std::mutex> lock(r.mutex_);
        return r.compared_ >= r.p_.min_steps;
      },
      r.p_.timeout_s));
  // Record until every robot has min_steps replayable steps in the bag. A loaded machine can drop
  // messages on their way to this recorder (a lockstep world steps a thousand times a second);
  // each loss leaves the rest of that robot's episode unreplayable and only makes the recording
  // longer. The claim checked is the replay's: every step the bag holds in full replays, to the
  // same decisions bit for bit, and no other step does.
  {
    std::lock_guard<std::mutex> lock(r.mutex_);
    r.recording_ = true;
  }
  std::vector<int> expected(r.n_, 0);
  const bool enough = waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex_);
        for (int i = 0; i < r.n_; ++i)
          if ((expected[i] = r.replayable(i)) < r.p_.min_steps) return false;
        return true;
      },
      r.p_.timeout_s);
  std::vector<int> recorded(r.n_, 0), messages_only(r.n_, 0);
  {
    std::lock_guard<std::mutex> lock(r.mutex_);
    r.recording_ = false;
    r.bag_.close();  // writes the index
    if (r.p_.model.team_key) {
      EXPECT_GT(r.peer_messages_, 0u);
      EXPECT_EQ(r.tagged_, r.peer_messages_) << "peer messages without a valid tag";
      std::printf("authenticated team: %llu of %llu recorded peer messages with a valid tag\n",
                  static_cast<unsigned long long>(r.tagged_),
                  static_cast<unsigned long long>(r.peer_messages_));
    }
    for (int i = 0; i < r.n_; ++i) {
      expected[i] = r.replayable(i);
      recorded[i] = r.inBag(i);
      messages_only[i] = static_cast<int>(r.recorded_[i].size()) - recorded[i];
    }
  }
  for (int i = 0; i < r.n_; ++i) {
    EXPECT_TRUE(enough) << "robot " << i << ": only " << expected[i] << " of " << r.p_.min_steps
                        << " steps recorded in full in " << r.p_.timeout_s << " s";
    const auto rep = fcmnet::bridge::replayBag(r.p_.record_bag, r.p_.model, i);
    std::printf(
        "robot %d: %d steps in the bag (and %d with peers' messages only), %d recorded in full; "
        "replayed %d (%d incomplete), %d mismatches, max |dlogit| %g\n",
        i, recorded[i], messages_only[i], expected[i], rep.steps, rep.incomplete,
        rep.action_mismatches, rep.max_abs_logit_error);
    EXPECT_EQ(rep.steps, expected[i]) << "robot " << i << ": steps replayed vs recorded in full";
    EXPECT_EQ(rep.steps + rep.incomplete, recorded[i]) << "robot " << i << ": steps in the bag";
    EXPECT_EQ(rep.action_mismatches, 0) << "robot " << i;
    EXPECT_EQ(rep.max_abs_logit_error, 0.0) << "robot " << i << ": replay is not bit-exact";
  }
}

TEST(PolicyTeam, RobotDiesAndRejoins) {
  Replayer& r = *g_replayer;
  if (r.p_.kill_robot < 0) GTEST_SKIP() << "~kill_robot is off in this launch";
  const int victim = r.p_.kill_robot;
  const std::string name = "/robot_" + std::to_string(victim) + "/policy";
  const int pid = nodePid(name);
  ASSERT_GT(pid, 0) << "cannot find the pid of " << name;
  uint64_t steps_at_kill = 0, missed_at_kill = 0;
  {
    std::lock_guard<std::mutex> lock(r.mutex_);
    ASSERT_TRUE(r.stats_ != nullptr);
    steps_at_kill = r.stats_->total_steps;
    missed_at_kill = r.stats_->missed_actions[victim];
  }
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  // The world keeps stepping while the robot is down: its actions are missed no-ops.
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex_);
        return r.stats_->missed_actions[victim] >= missed_at_kill + 3 &&
               r.stats_->total_steps >= steps_at_kill + 3;
      },
      r.p_.timeout_s))
      << "the world stalled or kept getting actions from the killed robot";
  // After the respawn the robot acts again: a new process (fresh counters) reports steps, and its
  // missed count stops growing while the world steps on.
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex_);
        const auto s = r.last_step_[victim];
        return nodePid(name) > 0 && nodePid(name) != pid && s && s->steps >= 20 &&
               s->header.stamp.toSec() > 0;
      },
      r.p_.timeout_s))
      << "the killed robot did not come back";
  // Let the world's subscription to the new process's action topic settle (ROS connects it
  // asynchronously), then its missed count must stop growing.
  uint64_t missed_back = 0, steps_back = 0;
  {
    std::lock_guard<std::mutex> lock(r.mutex_);
    steps_back = r.stats_->total_steps;
  }
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex_);
        return r.stats_->total_steps >= steps_back + 20;
      },
      r.p_.timeout_s));
  {
    std::lock_guard<std::mutex> lock(r.mutex_);
    missed_back = r.stats_->missed_actions[victim];
    steps_back = r.stats_->total_steps;
  }
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex_);
        return r.stats_->total_steps >= steps_back + 50;
      },
      r.p_.timeout_s));
  std::lock_guard<std::mutex> lock(r.mutex_);
  EXPECT_EQ(r.stats_->missed_actions[victim], missed_back) << "the respawned robot misses steps";
  for (size_t i = 0; i < r.stats_->missed_actions.size(); ++i)
    if (static_cast<int>(i) != victim) {
      EXPECT_EQ(r.stats_->missed_actions[i], 0u) << "robot " << i;
    }
}

}  // namespace
