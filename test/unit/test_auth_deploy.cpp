// Deploy mode's trust (fcmnet/core/deploy_auth.h): a stop that holds until a tag over its own
// challenge lifts it, and the tag of a whole goal set, which every field breaks.
#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "fcmnet/core/deploy_auth.h"

using fcmnet::AuthTag;
using fcmnet::StopChallenge;
using fcmnet::StopLatch;
using fcmnet::TeamKey;

namespace {

std::shared_ptr<const TeamKey> keyOf(uint8_t b) {
  std::array<uint8_t, fcmnet::kTeamKeyBytes> k{};
  k.fill(b);
  return std::make_shared<const TeamKey>(k);
}

/// A counter for the challenges: each stop draws the next (deterministic, distinct).
std::function<void(uint8_t*, size_t)> counting() {
  auto n = std::make_shared<uint8_t>(0);
  return [n](uint8_t* p, size_t len) {
    ++*n;
    for (size_t i = 0; i < len; ++i) p[i] = static_cast<uint8_t>(*n + i);
  };
}

AuthTag liftTag(const TeamKey& key, const StopLatch& s, const std::string& ns = "/",
                uint16_t robot = 2) {
  return fcmnet::tagStopLift(key, ns, robot, s.challenge());
}

}  // namespace

TEST(StopLatch, AnUntaggedRequestDoesNotLiftAStopWithAKey) {
  const auto key = keyOf(7);
  StopLatch s(key, true, "/", 2, counting());
  EXPECT_FALSE(s.untaggedLifts());
  s.stop();
  ASSERT_TRUE(s.stopped());
  EXPECT_EQ(s.lift(nullptr, 0), StopLatch::Lift::kUntaggedRefused);
  EXPECT_TRUE(s.stopped());
  const AuthTag t = liftTag(*key, s);
  EXPECT_EQ(s.lift(t.data(), t.size()), StopLatch::Lift::kLifted);
  EXPECT_FALSE(s.stopped());
  EXPECT_EQ(s.lift(t.data(), t.size()), StopLatch::Lift::kNotStopped);
  EXPECT_EQ(s.stops(), 1u);
  EXPECT_EQ(s.lifts(), 1u);
  EXPECT_EQ(s.refused(), 1u);
}

TEST(StopLatch, ALiftLiftsOnlyItsOwnStopOfItsOwnRobot) {
  const auto key = keyOf(7);
  StopLatch s(key, true, "/", 2, counting());
  s.stop();
  const AuthTag first = liftTag(*key, s);
  s.stop();  // stopped again: a new challenge
  EXPECT_EQ(s.lift(first.data(), first.size()), StopLatch::Lift::kUnauthenticated);
  // Another robot's, another team's, another key's tag, a truncated one: refused.
  const AuthTag other_robot = liftTag(*key, s, "/", 3);
  const AuthTag other_team = liftTag(*key, s, "/team_b/", 2);
  const AuthTag other_key = liftTag(*keyOf(8), s);
  EXPECT_EQ(s.lift(other_robot.data(), other_robot.size()), StopLatch::Lift::kUnauthenticated);
  EXPECT_EQ(s.lift(other_team.data(), other_team.size()), StopLatch::Lift::kUnauthenticated);
  EXPECT_EQ(s.lift(other_key.data(), other_key.size()), StopLatch::Lift::kUnauthenticated);
  const AuthTag good = liftTag(*key, s);
  EXPECT_EQ(s.lift(good.data(), good.size() - 1), StopLatch::Lift::kUnauthenticated);
  EXPECT_TRUE(s.stopped());
  EXPECT_EQ(s.refused(), 5u);
  EXPECT_EQ(s.lift(good.data(), good.size()), StopLatch::Lift::kLifted);
  // A recorded lift lifts no later stop.
  s.stop();
  EXPECT_EQ(s.lift(good.data(), good.size()), StopLatch::Lift::kUnauthenticated);
  EXPECT_TRUE(s.stopped());
}

TEST(StopLatch, WithoutAKeyOrWithRequireAuthFalseAnUntaggedRequestLifts) {
  StopLatch open(nullptr, false, "/", 0, counting());
  EXPECT_TRUE(open.untaggedLifts());
  open.stop();
  EXPECT_EQ(open.lift(nullptr, 0), StopLatch::Lift::kLifted);
  const auto key = keyOf(1);
  StopLatch moving(key, false, "/", 0, counting());
  moving.stop();
  const AuthTag wrong = fcmnet::tagStopLift(*keyOf(2), "/", 0, moving.challenge());
  EXPECT_EQ(moving.lift(wrong.data(), wrong.size()), StopLatch::Lift::kUnauthenticated);
  EXPECT_EQ(moving.lift(nullptr, 0), StopLatch::Lift::kLifted);
}

TEST(StopLatch, TheDefaultChallengesAreRandom) {
  StopLatch s(keyOf(1), true, "/", 0);
  s.stop();
  const StopChallenge a = s.challenge();
  s.stop();
  EXPECT_NE(a, s.challenge());
}

TEST(GoalSetTag, EveryFieldIsCovered) {
  const auto key = keyOf(5);
  const std::vector<double> xy = {0.1, -0.2, 0.3, 0.4};
  const std::vector<uint8_t> e = fcmnet::encodeGoalSet("/", 12, 500000000, "world", xy);
  const AuthTag t = fcmnet::tagGoalSet(*key, e);
  EXPECT_TRUE(fcmnet::verifyGoalSet(*key, e, t.data(), t.size()));
  EXPECT_FALSE(fcmnet::verifyGoalSet(*keyOf(6), e, t.data(), t.size()));
  std::vector<double> moved = xy;
  moved[3] = 0.41;
  const std::vector<std::vector<uint8_t>> others = {
      fcmnet::encodeGoalSet("/b/", 12, 500000000, "world", xy),
      fcmnet::encodeGoalSet("/", 13, 500000000, "world", xy),
      fcmnet::encodeGoalSet("/", 12, 500000001, "world", xy),
      fcmnet::encodeGoalSet("/", 12, 500000000, "map", xy),
      fcmnet::encodeGoalSet("/", 12, 500000000, "world", moved),
      fcmnet::encodeGoalSet("/", 12, 500000000, "world", {0.1, -0.2})};
  for (size_t i = 0; i < others.size(); ++i)
    EXPECT_FALSE(fcmnet::verifyGoalSet(*key, others[i], t.data(), t.size())) << "variant " << i;
  // Not a lift's tag, nor the other way round (a domain of its own each).
  StopChallenge c{};
  const AuthTag lift = fcmnet::tagStopLift(*key, "/", 0, c);
  EXPECT_FALSE(fcmnet::verifyGoalSet(*key, e, lift.data(), lift.size()));
}
