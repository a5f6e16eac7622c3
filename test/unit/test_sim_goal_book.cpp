// Deploy mode's goal book (sim::GoalBook, docs/security.md "Deploy mode: stop and goals"): a set
// of a held stamp never replaces it, future sets never push out the set in effect, a set stamped
// too far ahead is dropped, and every dropped set is counted. Time is a plain number (a fake
// clock): the book never reads one.
#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include "fcmnet/sim/goal_book.h"

using fcmnet::sim::GoalBook;
using fcmnet::sim::GoalBookOptions;
using fcmnet::sim::GoalVerdict;
using fcmnet::sim::HeldGoals;
using fcmnet::sim::Vec2;

namespace {

constexpr double kPeriod = 0.1;

GoalBookOptions options(size_t goals = 1) {
  GoalBookOptions o;
  o.period_s = kPeriod;
  o.max_ahead_s = 5.0;
  o.max_pending = 4;
  o.goals = goals;
  return o;
}

/// A one-goal set stamped at tick `tick` (exactly on it), goal (x, 0).
HeldGoals at(uint64_t tick, double x, const std::string& frame = "world") {
  HeldGoals h;
  h.stamp_ns = static_cast<int64_t>(tick) * 100000000;  // 0.1 s
  h.frame = frame;
  h.goals = {Vec2(x, 0.0)};
  return h;
}

double goalAt(GoalBook& b, uint64_t k) {
  const HeldGoals* g = b.atTick(k);
  return g ? g->goals[0].x() : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace

TEST(GoalBook, TheNewestSetWhoseTickHasComeIsInEffect) {
  GoalBook b(options());
  EXPECT_EQ(b.atTick(5), nullptr);
  EXPECT_EQ(b.offer(at(10, 1.0), 0.5), GoalVerdict::kNew);
  EXPECT_EQ(b.offer(at(20, 2.0), 0.5), GoalVerdict::kNew);
  EXPECT_EQ(b.atTick(9), nullptr);  // not yet
  EXPECT_EQ(goalAt(b, 10), 1.0);
  EXPECT_EQ(goalAt(b, 19), 1.0);
  EXPECT_EQ(goalAt(b, 20), 2.0);
  EXPECT_EQ(b.held(), 1u);  // the superseded set is forgotten
  ASSERT_NE(b.current(), nullptr);
  EXPECT_EQ(b.current()->goals[0].x(), 2.0);
}

TEST(GoalBook, ASetOfAHeldStampIsARepeatOrAConflictNeverAReplacement) {
  GoalBook b(options());
  ASSERT_EQ(b.offer(at(10, 1.0), 0.9), GoalVerdict::kNew);
  EXPECT_EQ(goalAt(b, 10), 1.0);
  EXPECT_DOUBLE_EQ(b.current()->received_s, 0.9);
  // The same set again (a heartbeat): its receipt time moves on.
  EXPECT_EQ(b.offer(at(10, 1.0), 1.7), GoalVerdict::kRepeat);
  EXPECT_DOUBLE_EQ(b.current()->received_s, 1.7);
  // The same stamp with another goal, or another frame: dropped and counted.
  EXPECT_EQ(b.offer(at(10, -3.0), 1.8), GoalVerdict::kConflict);
  EXPECT_EQ(b.offer(at(10, 1.0, "map"), 1.8), GoalVerdict::kConflict);
  EXPECT_EQ(goalAt(b, 11), 1.0);
  EXPECT_DOUBLE_EQ(b.current()->received_s, 1.7);  // a conflict refreshes nothing
  // A waiting set's stamp too.
  ASSERT_EQ(b.offer(at(30, 3.0), 1.8), GoalVerdict::kNew);
  EXPECT_EQ(b.offer(at(30, 4.0), 1.9), GoalVerdict::kConflict);
  EXPECT_EQ(goalAt(b, 30), 3.0);
  EXPECT_EQ(b.count(GoalVerdict::kConflict), 3u);
  EXPECT_EQ(b.count(GoalVerdict::kRepeat), 1u);
  EXPECT_EQ(b.dropped(), 3u);
}

TEST(GoalBook, FutureSetsNeverPushOutTheSetInEffect) {
  GoalBook b(options());
  ASSERT_EQ(b.offer(at(10, 1.0), 1.0), GoalVerdict::kNew);
  ASSERT_EQ(goalAt(b, 10), 1.0);
  // Many future-stamped sets (within the window): at most 4 wait; the set in effect stays.
  for (uint64_t t = 40; t < 60; ++t) b.offer(at(t, double(t)), 1.0);
  EXPECT_EQ(b.held(), 5u);
  EXPECT_EQ(goalAt(b, 11), 1.0);
  EXPECT_EQ(b.count(GoalVerdict::kOverflow), 16u);
  // The soonest-due ones were kept: a nearer set still gets in and displaces the latest.
  EXPECT_EQ(b.offer(at(20, 2.0), 1.1), GoalVerdict::kNew);
  EXPECT_EQ(goalAt(b, 25), 2.0);
  EXPECT_EQ(goalAt(b, 40), 40.0);
  EXPECT_EQ(goalAt(b, 50), 42.0);  // 43, the latest then, made room for 20
}

TEST(GoalBook, ASetStampedTooFarAheadIsDropped) {
  GoalBook b(options());
  // now 1.0 s, window 5 s: 6.0 s is in, 6.1 s is not.
  EXPECT_EQ(b.offer(at(60, 1.0), 1.0), GoalVerdict::kNew);
  EXPECT_EQ(b.offer(at(61, 2.0), 1.0), GoalVerdict::kTooFarAhead);
  EXPECT_EQ(b.offer(at(61, 2.0), 1.2), GoalVerdict::kNew);  // later it is within the window
  EXPECT_EQ(b.count(GoalVerdict::kTooFarAhead), 1u);
}

TEST(GoalBook, ASetOlderThanTheOneInEffectIsStale) {
  GoalBook b(options());
  ASSERT_EQ(b.offer(at(20, 2.0), 1.0), GoalVerdict::kNew);
  // Before any tick chose a set, an older one is simply held (it may be the one due first).
  EXPECT_EQ(b.offer(at(10, 1.0), 1.0), GoalVerdict::kNew);
  EXPECT_EQ(goalAt(b, 12), 1.0);
  EXPECT_EQ(goalAt(b, 20), 2.0);
  EXPECT_EQ(b.offer(at(10, 1.0), 2.1), GoalVerdict::kStale);
  EXPECT_EQ(b.offer(at(19, 5.0), 2.1), GoalVerdict::kStale);
  EXPECT_EQ(goalAt(b, 21), 2.0);
}

TEST(GoalBook, UnauthenticatedAndMalformedSetsAreDroppedAndCounted) {
  GoalBook b(options(3));
  HeldGoals good;
  good.stamp_ns = 1000000000;
  good.frame = "world";
  good.goals = {Vec2(0.1, 0.2), Vec2(0.3, 0.4), Vec2(0.5, 0.6)};
  EXPECT_EQ(b.offer(good, 0.5, false), GoalVerdict::kUnauthenticated);
  HeldGoals two = good;
  two.goals.pop_back();
  EXPECT_EQ(b.offer(two, 0.5), GoalVerdict::kMalformed);
  HeldGoals nan = good;
  nan.goals[1].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(b.offer(nan, 0.5), GoalVerdict::kMalformed);
  HeldGoals inf = good;
  inf.goals[2].y() = -std::numeric_limits<double>::infinity();
  EXPECT_EQ(b.offer(inf, 0.5), GoalVerdict::kMalformed);
  HeldGoals unstamped = good;
  unstamped.stamp_ns = 0;
  EXPECT_EQ(b.offer(unstamped, 0.5), GoalVerdict::kMalformed);
  EXPECT_EQ(b.held(), 0u);
  EXPECT_EQ(b.offer(good, 0.5), GoalVerdict::kNew);
  EXPECT_EQ(b.count(GoalVerdict::kUnauthenticated), 1u);
  EXPECT_EQ(b.count(GoalVerdict::kMalformed), 4u);
  EXPECT_EQ(b.dropped(), 5u);
}

// A goal finite as a double but beyond float's range became inf in the observation (data[5],
// robot 0's goal y, when goal_relay_node read freed memory for its initial set).
TEST(GoalBook, GoalsBeyondSinglePrecisionAreMalformed) {
  GoalBook b(options(3));
  HeldGoals huge;
  huge.stamp_ns = 1000000000;
  huge.frame = "world";
  huge.goals = {Vec2(0.1, 1e300), Vec2(0.3, 0.4), Vec2(0.5, 0.6)};
  EXPECT_EQ(b.offer(huge, 0.5), GoalVerdict::kMalformed);
  huge.goals[0] = Vec2(-4e38, 0.2);  // just past FLT_MAX (3.4e38)
  EXPECT_EQ(b.offer(huge, 0.5), GoalVerdict::kMalformed);
  EXPECT_EQ(b.held(), 0u);
  huge.goals[0] = Vec2(3e38, 0.2);  // within float's range: a goal, however far
  EXPECT_EQ(b.offer(huge, 0.5), GoalVerdict::kNew);
  EXPECT_EQ(b.count(GoalVerdict::kMalformed), 2u);
}

TEST(GoalBook, InvalidOptionsAreRefused) {
  GoalBookOptions o = options();
  o.period_s = 0;
  EXPECT_THROW(GoalBook{o}, std::invalid_argument);
  o = options();
  o.max_pending = 0;
  EXPECT_THROW(GoalBook{o}, std::invalid_argument);
  o = options();
  o.max_ahead_s = -1;
  EXPECT_THROW(GoalBook{o}, std::invalid_argument);
}
