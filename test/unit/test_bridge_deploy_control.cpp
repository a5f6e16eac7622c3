// Deploy mode's control-step rules (fcmnet::bridge::DeployControl, deploy_control.h) on a fake
// clock, alone and driving a team of chain protocols (chain_test_util.h) with the goal books and
// the staleness rule the adapter uses: stale goals give zero Twists while the world runs on, and
// every robot acts at its first tick after its goals are received again, whatever the step ids
// did meanwhile (the rostest deploy_goal_stale's robots that took no step after the goals were
// re-sent).
#include <gtest/gtest.h>

#include <set>
#include <stdexcept>
#include <vector>

#include "chain_test_util.h"
#include "fcmnet/bridge/deploy_control.h"
#include "fcmnet/sim/deploy_mapping.h"
#include "fcmnet/sim/goal_book.h"

namespace fcmnet::bridge {
namespace {

TEST(BridgeDeployControl, ActsOnFreshInputsAndHoldsOnStaleGoals) {
  DeployControl c(3);
  EXPECT_EQ(c.tickStart(false), DeploySend::kNothing);
  EXPECT_TRUE(c.observe(DeployInputs::kFresh));
  EXPECT_EQ(c.stepDone(false, false), DeploySend::kAction);
  EXPECT_EQ(c.stepDone(false, false), DeploySend::kNothing);  // a second report: no step
  // Stale goals: the step runs (observe), its action is replaced by zeros.
  EXPECT_TRUE(c.observe(DeployInputs::kHeld));
  EXPECT_EQ(c.stepDone(false, false), DeploySend::kZero);
  // Nothing to observe: no step, nothing pending.
  EXPECT_FALSE(c.observe(DeployInputs::kNone));
  EXPECT_FALSE(c.pending());
  EXPECT_EQ(c.tickStart(false), DeploySend::kNothing);
  // Stopped: zeros whatever the inputs.
  EXPECT_TRUE(c.observe(DeployInputs::kFresh));
  EXPECT_EQ(c.stepDone(false, true), DeploySend::kZero);
  EXPECT_EQ(c.missed(), 0);
}

TEST(BridgeDeployControl, MissedStepsGiveANoopThenZeros) {
  DeployControl c(3);
  ASSERT_TRUE(c.observe(DeployInputs::kFresh));
  EXPECT_EQ(c.tickStart(false), DeploySend::kNoop);  // no action by the next tick
  ASSERT_TRUE(c.observe(DeployInputs::kFresh));
  EXPECT_EQ(c.stepDone(true, false), DeploySend::kAction);  // lost a message: 2 in a row
  EXPECT_FALSE(c.justReachedLimit());
  ASSERT_TRUE(c.observe(DeployInputs::kFresh));
  EXPECT_EQ(c.stepDone(true, false), DeploySend::kZero);  // 3 in a row
  EXPECT_TRUE(c.justReachedLimit());
  EXPECT_EQ(c.missed(), 3);
  ASSERT_TRUE(c.observe(DeployInputs::kFresh));
  EXPECT_EQ(c.tickStart(false), DeploySend::kZero);
  ASSERT_TRUE(c.observe(DeployInputs::kFresh));
  EXPECT_EQ(c.stepDone(false, false), DeploySend::kAction);  // a whole step: acts again
  EXPECT_EQ(c.missed(), 0);
  // A held or stopped step that never came: zeros, not a no-op.
  ASSERT_TRUE(c.observe(DeployInputs::kHeld));
  EXPECT_EQ(c.tickStart(false), DeploySend::kZero);
  ASSERT_TRUE(c.observe(DeployInputs::kFresh));
  EXPECT_EQ(c.tickStart(true), DeploySend::kZero);
  EXPECT_THROW(DeployControl(0), std::invalid_argument);
}

// A team of 3 deployed robots on simulated time (10 Hz), as deploy_node runs them: each holds the
// whole goal set in a GoalBook (received at time 0, stamp 0.1 s: episode 1) with goal_stale_s 0.5,
// and at each tick asks DeployControl whether to observe and what to send. The world runs on with
// zero Twists for 80 periods; then the same set is re-sent: robot 0 receives it before tick 80,
// robots 1 and 2 between ticks 80 and 81. Every robot must act at each tick its goals are fresh,
// on whole steps (no message lost), and at no other.
TEST(BridgeDeployControl, RobotsActAtOnceWhenStaleGoalsAreReceivedAgain) {
  using namespace fcmnet::chain_test;
  constexpr int n = 3;
  Team team(smallConfig(n));
  sim::DeployMappingOptions mo;
  mo.goal_stale_s = 0.5;
  const sim::DeployMapping map(mo);
  sim::GoalBookOptions bo;
  bo.goals = n;
  std::vector<sim::GoalBook> books(n, sim::GoalBook(bo));
  std::vector<DeployControl> control(n, DeployControl(3));
  sim::HeldGoals set;
  set.stamp_ns = 100000000;  // 0.1 s: the set's episode begins at tick 1
  set.frame = "world";
  set.goals = {sim::Vec2(0.5, 0.5), sim::Vec2(-0.5, 0.5), sim::Vec2(0.0, -0.5)};
  for (int i = 0; i < n; ++i) ASSERT_EQ(books[i].offer(set, 0.0), sim::GoalVerdict::kNew);
  std::vector<std::set<uint64_t>> acted(n);
  std::vector<size_t> seen(n, 0);
  for (uint64_t k = 1; k <= 90; ++k) {
    const double ts = static_cast<double>(k) * map.period();
    // The same set again (a repeat: its receipt time is refreshed).
    if (k == 80) {
      ASSERT_EQ(books[0].offer(set, ts - 0.01), sim::GoalVerdict::kRepeat);
    }
    for (int i = 1; i < n && k == 81; ++i) {
      ASSERT_EQ(books[i].offer(set, ts - 0.05), sim::GoalVerdict::kRepeat);
    }
    const TimePoint now = t(1000.0 * static_cast<double>(k));
    for (int i = 0; i < n; ++i) {
      control[i].tickStart(false);
      const sim::HeldGoals* g = books[i].atTick(k);
      ASSERT_NE(g, nullptr);
      const bool stale = map.goalStale(true, g->received_s, ts);
      if (!control[i].observe(stale ? DeployInputs::kHeld : DeployInputs::kFresh)) continue;
      const sim::TeamStep id =
          sim::teamStep(k, sim::tickAtOrAfter(g->stampSeconds(), map.period()));
      team.observe(i, id.episode, id.step, now);
    }
    team.pump();
    // Whatever still waits for a message gives up on it (its deadline passed).
    for (int i = 0; i < n; ++i) {
      Decisions d;
      team[i].expire(now + std::chrono::seconds(1), d);
      team.collect(i, d);
    }
    team.pump();
    for (int i = 0; i < n; ++i) {
      for (; seen[i] < team.finished[i].size(); ++seen[i]) {
        const FinishedStep& f = team.finished[i][seen[i]];
        if (!f.publish_action) continue;
        bool lost = false;
        for (uint8_t s : f.status) lost = lost || s == ChainProtocol::kLostDeadline;
        if (control[i].stepDone(lost, false) == DeploySend::kAction) acted[i].insert(k);
      }
    }
  }
  // Fresh: received at 0 until 0.5 s (ticks 1..5); robot 0 again from 7.99 s (ticks 80..84),
  // robots 1 and 2 from 8.05 s (ticks 81..85).
  const std::set<uint64_t> first{1, 2, 3, 4, 5};
  std::set<uint64_t> want0 = first, want12 = first;
  for (uint64_t k = 80; k <= 84; ++k) want0.insert(k);
  for (uint64_t k = 81; k <= 85; ++k) want12.insert(k);
  EXPECT_EQ(acted[0], want0);
  EXPECT_EQ(acted[1], want12);
  EXPECT_EQ(acted[2], want12);
  for (int i = 0; i < n; ++i) {
    EXPECT_EQ(team[i].counters().dropped_future, 0u) << "robot " << i;
    EXPECT_EQ(control[i].missed(), 0) << "robot " << i;
  }
}

}  // namespace
}  // namespace fcmnet::bridge
