// Deploy mode's goal sets (sim::GoalSetTracker, sim::GoalRelay): a set is complete only with every
// robot's goal under one stamp, older stamps never replace a newer set, and a tool goal gives the
// whole set, the others' goals unchanged, with one new stamp on a tick of its own.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <vector>

#include "fcmnet/sim/deploy_mapping.h"
#include "fcmnet/sim/goal_relay.h"

using fcmnet::sim::GoalRelay;
using fcmnet::sim::GoalRelayOptions;
using fcmnet::sim::GoalSetTracker;
using fcmnet::sim::StampedGoalSet;
using fcmnet::sim::Vec2;

namespace {

std::vector<Vec2> threeGoals() {
  return {Vec2(0.1, 0.2), Vec2(-0.5, 0.5), Vec2(0.9, -0.3)};
}

void observeAll(GoalSetTracker& t, double stamp, const std::vector<Vec2>& goals) {
  for (int j = 0; j < static_cast<int>(goals.size()); ++j) t.observe(j, stamp, goals[j]);
}

}  // namespace

TEST(GoalSetTracker, ASetIsCompleteOnlyWithEveryGoalUnderOneStamp) {
  GoalSetTracker t(3);
  const std::vector<Vec2> g = threeGoals();
  EXPECT_FALSE(t.observe(0, 1.0, g[0]));
  EXPECT_FALSE(t.observe(1, 1.0, g[1]));
  EXPECT_FALSE(t.observe(2, 1.1, g[2]));  // another stamp: not the same set
  EXPECT_FALSE(t.observe(1, 1.0, g[1]));  // a repeat does not count twice
  EXPECT_FALSE(t.haveSet());
  EXPECT_TRUE(t.observe(2, 1.0, g[2]));
  ASSERT_TRUE(t.haveSet());
  EXPECT_EQ(t.current().stamp_s, 1.0);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(t.current().goals[j], g[j]) << j;
  // Robot 2's goal of stamp 1.1 is still held: the rest of that set completes it.
  EXPECT_FALSE(t.observe(0, 1.1, Vec2(0, 0)));
  EXPECT_TRUE(t.observe(1, 1.1, Vec2(1, 1)));
  EXPECT_EQ(t.current().stamp_s, 1.1);
  EXPECT_EQ(t.current().goals[2], g[2]);
  EXPECT_EQ(t.current().goals[1], Vec2(1, 1));
}

TEST(GoalSetTracker, OlderOrRepeatedSetsNeverReplaceTheCurrentOne) {
  GoalSetTracker t(3);
  const std::vector<Vec2> g = threeGoals();
  observeAll(t, 2.0, g);
  ASSERT_TRUE(t.haveSet());
  // A set with an older stamp (another publisher's stale heartbeat) is ignored.
  for (int j = 0; j < 3; ++j) EXPECT_FALSE(t.observe(j, 1.5, Vec2(5, 5)));
  // A re-publication of the current set is a no-op.
  for (int j = 0; j < 3; ++j) EXPECT_FALSE(t.observe(j, 2.0, Vec2(7, 7)));
  EXPECT_EQ(t.current().stamp_s, 2.0);
  for (int j = 0; j < 3; ++j) EXPECT_EQ(t.current().goals[j], g[j]);
  EXPECT_FALSE(t.adopt(StampedGoalSet{1.0, g}));
  EXPECT_TRUE(t.adopt(StampedGoalSet{3.0, {Vec2(1, 0), Vec2(2, 0), Vec2(3, 0)}}));
  EXPECT_EQ(t.current().stamp_s, 3.0);
  // Non-finite input and a wrong robot are refused.
  EXPECT_FALSE(t.observe(0, 4.0, Vec2(NAN, 0)));
  EXPECT_FALSE(t.observe(0, INFINITY, Vec2(0, 0)));
  EXPECT_THROW(t.observe(3, 4.0, Vec2(0, 0)), std::invalid_argument);
  EXPECT_THROW(t.adopt(StampedGoalSet{4.0, {Vec2(0, 0)}}), std::invalid_argument);
  EXPECT_THROW(GoalSetTracker(0), std::invalid_argument);
}

TEST(GoalRelay, AToolGoalRepublishesTheWholeSetWithOneNewStamp) {
  GoalRelayOptions o;
  o.robots = 3;
  o.period_s = 0.1;
  o.lead_s = 0.1;
  GoalRelay r(o);
  const std::vector<Vec2> g = threeGoals();
  for (int j = 0; j < 3; ++j) r.observe(j, 0.5, g[j]);
  ASSERT_TRUE(r.haveSet());
  // now 1.234 + lead 0.1 = 1.334: the first tick at or after it is tick 14 (1.4 s); the stamp
  // is half a period before it.
  const auto s = r.toolGoal(1, Vec2(0.3, -0.4), 1.234);
  ASSERT_TRUE(s.has_value());
  EXPECT_NEAR(s->stamp_s, 1.35, 1e-12);
  EXPECT_EQ(fcmnet::sim::tickAtOrAfter(s->stamp_s, 0.1), 14u);
  ASSERT_EQ(s->goals.size(), 3u);
  EXPECT_EQ(s->goals[0], g[0]);
  EXPECT_EQ(s->goals[1], Vec2(0.3, -0.4));
  EXPECT_EQ(s->goals[2], g[2]);
  EXPECT_NEAR(r.current().stamp_s, 1.35, 1e-12);  // the relay's set is now current
  // A second tool goal at the same time: the next tick (a new episode), the first change kept.
  const auto s2 = r.toolGoal(2, Vec2(-0.7, 0.0), 1.234);
  ASSERT_TRUE(s2.has_value());
  EXPECT_NEAR(s2->stamp_s, 1.45, 1e-12);
  EXPECT_EQ(fcmnet::sim::tickAtOrAfter(s2->stamp_s, 0.1), 15u);
  EXPECT_EQ(s2->goals[0], g[0]);
  EXPECT_EQ(s2->goals[1], Vec2(0.3, -0.4));
  EXPECT_EQ(s2->goals[2], Vec2(-0.7, 0.0));
  // The echo of its own set on the goal topics changes nothing.
  for (int j = 0; j < 3; ++j) EXPECT_FALSE(r.observe(j, s2->stamp_s, s2->goals[j]));
}

TEST(GoalRelay, ToolSetsFollowTheNewestSetOfAnyIssuer) {
  GoalRelayOptions o;
  o.robots = 3;
  GoalRelay r(o);
  const std::vector<Vec2> g = threeGoals();
  for (int j = 0; j < 3; ++j) r.observe(j, 1.0, g[j]);
  ASSERT_TRUE(r.toolGoal(0, Vec2(0, 0), 1.0).has_value());  // tick 13, stamp 1.25
  // The base simulator's next set, stamped later: current, and the next tool goal builds on it.
  const std::vector<Vec2> h = {Vec2(0.4, 0.4), Vec2(0.5, 0.5), Vec2(0.6, 0.6)};
  for (int j = 0; j < 3; ++j) r.observe(j, 3.0, h[j]);
  EXPECT_EQ(r.current().stamp_s, 3.0);
  // now 2.0 is before the current set's stamp: the tool set begins on the tick after its tick
  // (tick 31, stamp 3.05).
  const auto s = r.toolGoal(2, Vec2(-1, -1), 2.0);
  ASSERT_TRUE(s.has_value());
  EXPECT_NEAR(s->stamp_s, 3.05, 1e-12);
  EXPECT_EQ(s->goals[0], h[0]);
  EXPECT_EQ(s->goals[1], h[1]);
  EXPECT_EQ(s->goals[2], Vec2(-1, -1));
}

TEST(GoalRelay, WithoutASetToolGoalsAreCollectedUntilEveryRobotHasOne) {
  GoalRelayOptions o;
  o.robots = 3;
  o.lead_s = 0.0;
  GoalRelay r(o);
  EXPECT_EQ(r.missing(), (std::vector<int>{0, 1, 2}));
  EXPECT_FALSE(r.toolGoal(2, Vec2(2, 2), 0.0).has_value());
  EXPECT_FALSE(r.toolGoal(0, Vec2(0, 0), 0.05).has_value());
  EXPECT_EQ(r.missing(), (std::vector<int>{1}));
  EXPECT_FALSE(r.toolGoal(0, Vec2(0.5, 0), 0.1).has_value());  // replaces robot 0's
  const auto s = r.toolGoal(1, Vec2(1, 1), 0.21);
  ASSERT_TRUE(s.has_value());
  EXPECT_TRUE(r.missing().empty());
  EXPECT_NEAR(s->stamp_s, 0.25, 1e-12);  // the first tick at or after 0.21 is 3 (0.3 s)
  EXPECT_EQ(s->goals[0], Vec2(0.5, 0));
  EXPECT_EQ(s->goals[1], Vec2(1, 1));
  EXPECT_EQ(s->goals[2], Vec2(2, 2));
}

TEST(GoalRelay, OptionsAndInputsAreValidated) {
  GoalRelayOptions o;
  o.period_s = 0.0;
  EXPECT_THROW(GoalRelay{o}, std::invalid_argument);
  o = GoalRelayOptions();
  o.lead_s = -1.0;
  EXPECT_THROW(GoalRelay{o}, std::invalid_argument);
  o = GoalRelayOptions();
  o.robots = 0;
  EXPECT_THROW(GoalRelay{o}, std::invalid_argument);
  GoalRelay r(GoalRelayOptions{});
  EXPECT_THROW(r.toolGoal(5, Vec2(0, 0), 0.0), std::invalid_argument);
  EXPECT_THROW(r.toolGoal(0, Vec2(NAN, 0), 0.0), std::invalid_argument);
}
