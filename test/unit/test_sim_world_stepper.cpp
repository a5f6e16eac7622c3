// The world's decisions without ROS (sim::ActionGate, sim::WorldStepper) on a fake clock: which
// action is accepted for which (episode, step), when a step's wait is over, how lockstep, capped
// lockstep and a fixed rate pace the steps, and the episodes' ends, resets and summary.
#include <gtest/gtest.h>

#include <chrono>
#include <stdexcept>
#include <string>
#include <vector>

#include "fcmnet/sim/arena.h"
#include "fcmnet/sim/world_stepper.h"

using fcmnet::sim::ActionGate;
using fcmnet::sim::ActionOffer;
using fcmnet::sim::ActionVerdict;
using fcmnet::sim::Arena;
using fcmnet::sim::ArenaOptions;
using fcmnet::sim::EpisodeEnd;
using fcmnet::sim::StepOutcome;
using fcmnet::sim::WorldStepper;
using fcmnet::sim::WorldStepperOptions;
using std::chrono::milliseconds;

namespace {

using TimePoint = WorldStepper::TimePoint;
const TimePoint kT0 = TimePoint{} + std::chrono::hours(1);

ActionOffer offer(uint32_t robot, uint32_t action, uint64_t episode, uint32_t step) {
  ActionOffer a;
  a.robot = robot;
  a.action = action;
  a.episode = episode;
  a.step = step;
  return a;
}

auto authentic = [] { return true; };
auto forged = [] { return false; };

TEST(SimActionGate, TheFirstActionOfEachRobotForTheOpenStepCounts) {
  ActionGate g(3);
  g.open(7, 4);
  EXPECT_FALSE(g.complete());
  EXPECT_EQ(g.offer(0, offer(0, 2, 7, 4), authentic), ActionVerdict::kAccepted);
  EXPECT_EQ(g.offer(2, offer(2, 4, 7, 4), authentic), ActionVerdict::kAccepted);
  EXPECT_FALSE(g.complete());
  // A duplicate of robot 0's: the first one counts.
  EXPECT_EQ(g.offer(0, offer(0, 1, 7, 4), authentic), ActionVerdict::kRepeat);
  EXPECT_EQ(g.offer(1, offer(1, 3, 7, 4), authentic), ActionVerdict::kAccepted);
  EXPECT_TRUE(g.complete());
  std::vector<int> actions;
  EXPECT_EQ(g.close(actions), 0u);
  EXPECT_EQ(actions, (std::vector<int>{2, 3, 4}));
  EXPECT_EQ(g.counters().rejected, (std::vector<uint32_t>{1, 0, 0}));
  EXPECT_EQ(g.counters().missed, (std::vector<uint32_t>{0, 0, 0}));
  EXPECT_EQ(g.counters().unauthenticated, (std::vector<uint32_t>{0, 0, 0}));
}

TEST(SimActionGate, ActionsForAnotherStepAreRejected) {
  ActionGate g(2);
  g.open(7, 4);
  EXPECT_EQ(g.offer(0, offer(0, 1, 7, 3), authentic), ActionVerdict::kOtherStep);  // late
  EXPECT_EQ(g.offer(0, offer(0, 1, 7, 5), authentic), ActionVerdict::kOtherStep);  // early
  EXPECT_EQ(g.offer(0, offer(0, 1, 6, 4), authentic), ActionVerdict::kOtherStep);  // old episode
  EXPECT_EQ(g.offer(1, offer(1, 1, 8, 1), authentic), ActionVerdict::kOtherStep);  // next one
  EXPECT_FALSE(g.complete());
  EXPECT_EQ(g.counters().rejected, (std::vector<uint32_t>{3, 1}));
  std::vector<int> actions;
  EXPECT_EQ(g.close(actions), 2u);
  // Once the wait is over, an action for the closed step is late too.
  EXPECT_EQ(g.offer(0, offer(0, 1, 7, 4), authentic), ActionVerdict::kOtherStep);
  EXPECT_FALSE(g.complete());
  EXPECT_EQ(g.counters().rejected, (std::vector<uint32_t>{4, 1}));
  // The next step forgets the last one's actions.
  g.open(7, 5);
  EXPECT_EQ(g.offer(0, offer(0, 2, 7, 5), authentic), ActionVerdict::kAccepted);
  EXPECT_EQ(g.offer(1, offer(1, 3, 7, 5), authentic), ActionVerdict::kAccepted);
  EXPECT_TRUE(g.complete());
}

TEST(SimActionGate, MalformedIsCheckedFirstThenTheTagThenTheStep) {
  ActionGate g(2);
  g.open(1, 0);
  int checks = 0;
  auto counted = [&] {
    ++checks;
    return false;
  };
  // Another robot's index, an action outside 0..4: malformed, and the tag is not looked at.
  EXPECT_EQ(g.offer(0, offer(1, 1, 1, 0), counted), ActionVerdict::kMalformed);
  EXPECT_EQ(g.offer(1, offer(1, 5, 1, 0), counted), ActionVerdict::kMalformed);
  EXPECT_EQ(checks, 0);
  EXPECT_EQ(g.counters().rejected, (std::vector<uint32_t>{1, 1}));
  // Without a valid tag: unauthenticated, whatever its step; counted apart.
  EXPECT_EQ(g.offer(0, offer(0, 1, 1, 0), counted), ActionVerdict::kUnauthenticated);
  EXPECT_EQ(g.offer(0, offer(0, 1, 9, 9), forged), ActionVerdict::kUnauthenticated);
  EXPECT_EQ(checks, 1);
  EXPECT_EQ(g.counters().unauthenticated, (std::vector<uint32_t>{2, 0}));
  EXPECT_EQ(g.counters().rejected, (std::vector<uint32_t>{1, 1}));
  // A forged action never takes the robot's slot: its own still counts.
  EXPECT_EQ(g.offer(0, offer(0, 4, 1, 0), authentic), ActionVerdict::kAccepted);
  // A topic index outside the team is malformed and counted nowhere.
  EXPECT_EQ(g.offer(2, offer(2, 1, 1, 0), authentic), ActionVerdict::kMalformed);
  EXPECT_EQ(g.offer(-1, offer(0, 1, 1, 0), authentic), ActionVerdict::kMalformed);
  EXPECT_EQ(g.counters().rejected, (std::vector<uint32_t>{1, 1}));
  std::vector<int> actions;
  EXPECT_EQ(g.close(actions), 1u);
  EXPECT_EQ(actions, (std::vector<int>{4, 0}));
}

TEST(SimActionGate, TheWaitEndsWhenAllAreInOrAtTheDeadline) {
  ActionGate g(2);
  g.open(0, 0);
  EXPECT_FALSE(g.due(kT0 + std::chrono::hours(1000)));  // no deadline set yet
  g.setDeadline(kT0 + milliseconds(50));
  EXPECT_FALSE(g.due(kT0));
  EXPECT_EQ(g.offer(1, offer(1, 2, 0, 0), authentic), ActionVerdict::kAccepted);
  EXPECT_FALSE(g.due(kT0 + milliseconds(49)));
  EXPECT_TRUE(g.due(kT0 + milliseconds(50)));  // timed out: robot 0's action is missing
  std::vector<int> actions;
  EXPECT_EQ(g.close(actions), 1u);
  EXPECT_EQ(actions, (std::vector<int>{0, 2}));  // the missing one is a no-op
  EXPECT_EQ(g.counters().missed, (std::vector<uint32_t>{1, 0}));
  // All in before the deadline: due at once.
  g.open(0, 1);
  g.setDeadline(kT0 + milliseconds(150));
  EXPECT_EQ(g.offer(0, offer(0, 1, 0, 1), authentic), ActionVerdict::kAccepted);
  EXPECT_EQ(g.offer(1, offer(1, 1, 0, 1), authentic), ActionVerdict::kAccepted);
  EXPECT_TRUE(g.due(kT0 + milliseconds(100)));
  EXPECT_EQ(g.close(actions), 0u);
  EXPECT_EQ(g.counters().missed, (std::vector<uint32_t>{1, 0}));
  EXPECT_THROW(g.close(actions), std::logic_error);  // nothing open
  EXPECT_THROW(ActionGate(0), std::invalid_argument);
}

WorldStepperOptions stepperOptions(int robots, int max_steps) {
  WorldStepperOptions o;
  o.arena.num_agents = robots;
  o.arena.max_steps = max_steps;
  o.arena.goal_teleport_prob = 0.0;
  o.seed = 3;
  o.deadline_s = 0.25;
  return o;
}

TEST(SimWorldStepper, LockstepWaitsTheDeadlineAndStepsAtOnce) {
  WorldStepper w(stepperOptions(2, 10));
  w.start(kT0);
  EXPECT_EQ(w.actionDeadline(kT0 + milliseconds(3)), kT0 + milliseconds(253));
  EXPECT_EQ(w.nextStepAt(kT0, kT0 + milliseconds(7)), kT0 + milliseconds(7));
}

TEST(SimWorldStepper, CappedLockstepStartsAStepAtMostThatOften) {
  WorldStepperOptions o = stepperOptions(2, 10);
  o.max_rate_hz = 50.0;  // 20 ms
  WorldStepper w(o);
  w.start(kT0);
  EXPECT_EQ(w.nextStepAt(kT0, kT0 + milliseconds(5)), kT0 + milliseconds(20));
  EXPECT_EQ(w.nextStepAt(kT0 + milliseconds(20), kT0 + milliseconds(45)), kT0 + milliseconds(45));
  EXPECT_EQ(w.actionDeadline(kT0), kT0 + milliseconds(250));  // the cap does not shorten the wait
}

TEST(SimWorldStepper, AFixedRateKeepsItsTicksAndWaitsAtMostAPeriod) {
  WorldStepperOptions o = stepperOptions(2, 10);
  o.rate_hz = 10.0;  // 100 ms, shorter than deadline_s
  WorldStepper w(o);
  w.start(kT0);
  EXPECT_EQ(w.actionDeadline(kT0 + milliseconds(1)), kT0 + milliseconds(101));
  // On the ticks from the start, however long each step took.
  EXPECT_EQ(w.nextStepAt(kT0, kT0 + milliseconds(30)), kT0 + milliseconds(100));
  EXPECT_EQ(w.nextStepAt(kT0 + milliseconds(100), kT0 + milliseconds(199)),
            kT0 + milliseconds(200));
  // Behind (the step ended after its next tick): at once, and the ticks count from then.
  EXPECT_EQ(w.nextStepAt(kT0 + milliseconds(200), kT0 + milliseconds(350)),
            kT0 + milliseconds(350));
  EXPECT_EQ(w.nextStepAt(kT0 + milliseconds(350), kT0 + milliseconds(360)),
            kT0 + milliseconds(450));
  o.rate_hz = 1.0;  // a period longer than the deadline: the deadline
  WorldStepper slow(o);
  EXPECT_EQ(slow.actionDeadline(kT0), kT0 + milliseconds(250));
  o.rate_hz = -1.0;
  EXPECT_THROW(WorldStepper{o}, std::invalid_argument);
}

TEST(SimWorldStepper, AnEpisodeEndsAtItsTimeLimitWithItsResult) {
  const WorldStepperOptions o = stepperOptions(2, 3);
  WorldStepper w(o);
  Arena reference(o.arena, o.seed);  // the same arena, stepped by hand
  w.start(kT0);
  const uint64_t first = w.currentEpisode();
  EXPECT_EQ(first, reference.episode());
  const std::vector<int> actions{2, 3};
  for (int t = 1; t <= 3; ++t) {
    EXPECT_EQ(w.currentStep(), static_cast<uint32_t>(t - 1));
    const StepOutcome s = w.step(actions, t == 2 ? 1 : 0, kT0 + milliseconds(100 * t));
    reference.step(actions.data());
    EXPECT_EQ(s.episode, first);
    EXPECT_EQ(s.step, static_cast<uint32_t>(t));
    EXPECT_EQ(s.total_steps, static_cast<uint64_t>(t));
    EXPECT_DOUBLE_EQ(s.sim_time_s, 0.1 * t);
    EXPECT_EQ(s.ended.has_value(), t == 3);
    if (t < 3) {
      EXPECT_EQ(w.arena().position(0), reference.position(0));
    }
  }
  EXPECT_EQ(w.episodesDone(), 1u);
  EXPECT_EQ(w.successes(), 0u);
  EXPECT_NE(w.currentEpisode(), first);  // the arena was reset: the next episode
  EXPECT_EQ(w.currentStep(), 0u);
  EXPECT_EQ(w.simTime(), 0.1 * 3);
}

TEST(SimWorldStepper, TheEpisodeResultHoldsItsLengthReturnsMissedAndTimes) {
  const WorldStepperOptions o = stepperOptions(2, 2);
  WorldStepper w(o);
  Arena reference(o.arena, o.seed);
  w.start(kT0);
  const std::vector<int> actions{1, 4};
  w.step(actions, 2, kT0 + milliseconds(100));
  reference.step(actions.data());
  std::vector<double> returns(reference.rewards().begin(), reference.rewards().end());
  const StepOutcome s = w.step(actions, 1, kT0 + milliseconds(250));
  reference.step(actions.data());
  for (int i = 0; i < 2; ++i) returns[i] += reference.rewards()[i];
  ASSERT_TRUE(s.ended.has_value());
  const EpisodeEnd& e = *s.ended;
  EXPECT_EQ(e.episode, reference.episode());
  EXPECT_EQ(e.length, 2u);
  EXPECT_FALSE(e.success);
  EXPECT_EQ(e.returns, returns);
  EXPECT_EQ(e.missed_actions, 3u);
  EXPECT_DOUBLE_EQ(e.wall_time_s, 0.25);
  EXPECT_DOUBLE_EQ(e.sim_time_s, 0.2);
  // The next episode counts its own missed actions, returns and wall time.
  w.step(actions, 0, kT0 + milliseconds(300));
  const StepOutcome s2 = w.step(actions, 0, kT0 + milliseconds(600));
  ASSERT_TRUE(s2.ended.has_value());
  EXPECT_EQ(s2.ended->missed_actions, 0u);
  EXPECT_DOUBLE_EQ(s2.ended->wall_time_s, 0.35);
  EXPECT_NE(s2.ended->returns, returns);
}

TEST(SimWorldStepper, SuccessEndsTheEpisodeAndIsCounted) {
  WorldStepperOptions o = stepperOptions(2, 50);
  o.arena.success_radius_m = 10.0;  // every robot starts within it
  WorldStepper w(o);
  w.start(kT0);
  const StepOutcome s = w.step({0, 0}, 0, kT0);
  ASSERT_TRUE(s.ended.has_value());
  EXPECT_TRUE(s.ended->success);
  EXPECT_EQ(s.ended->length, 1u);
  EXPECT_EQ(w.successes(), 1u);
  EXPECT_EQ(w.episodesDone(), 1u);
  EXPECT_THROW(w.step({0}, 0, kT0), std::invalid_argument);  // one action for two robots
}

TEST(SimWorldStepper, AResetEndsAStartedEpisodeUnsolved) {
  WorldStepper w(stepperOptions(2, 10));
  w.start(kT0);
  const uint64_t e0 = w.currentEpisode();
  // Before the episode's first step: no result, a new episode.
  EXPECT_FALSE(w.reset(kT0).has_value());
  EXPECT_NE(w.currentEpisode(), e0);
  EXPECT_EQ(w.episodesDone(), 0u);
  const uint64_t e1 = w.currentEpisode();
  w.step({1, 1}, 1, kT0 + milliseconds(100));
  const auto end = w.reset(kT0 + milliseconds(400));
  ASSERT_TRUE(end.has_value());
  EXPECT_EQ(end->episode, e1);
  EXPECT_EQ(end->length, 1u);
  EXPECT_FALSE(end->success);
  EXPECT_EQ(end->missed_actions, 1u);
  EXPECT_DOUBLE_EQ(end->wall_time_s, 0.4);
  EXPECT_EQ(w.episodesDone(), 1u);
  EXPECT_EQ(w.currentStep(), 0u);
  EXPECT_NE(w.currentEpisode(), e1);
}

TEST(SimWorldStepper, FinishedAfterMaxEpisodes) {
  WorldStepperOptions o = stepperOptions(2, 1);
  o.max_episodes = 2;
  WorldStepper w(o);
  w.start(kT0);
  w.step({0, 0}, 0, kT0);
  EXPECT_FALSE(w.finished());
  w.step({0, 0}, 0, kT0);
  EXPECT_TRUE(w.finished());
  o.max_episodes = 0;  // forever
  WorldStepper forever(o);
  for (int k = 0; k < 5; ++k) forever.step({0, 0}, 0, kT0);
  EXPECT_FALSE(forever.finished());
}

TEST(SimWorldStepper, TheSummaryHasTheEpisodeStatisticsAndSummedCounters) {
  WorldStepper w(stepperOptions(3, 3));
  ActionGate::Counters c;
  c.missed = {1, 2, 3};
  c.rejected = {0, 4, 0};
  c.unauthenticated = {5, 0, 1};
  EXPECT_EQ(w.summaryJson(c),
            "{\"robots\": 3, \"episodes\": 0, \"mean_episode_length\": 0, "
            "\"episode_length_ci95\": null, \"success_rate\": 0, \"total_steps\": 0, "
            "\"missed_actions\": 6, \"rejected_actions\": 4, \"unauthenticated_actions\": 6}");
  w.start(kT0);
  w.step({0, 0, 0}, 0, kT0);
  w.reset(kT0);                                           // an episode of 1 step
  for (int t = 0; t < 3; ++t) w.step({0, 0, 0}, 0, kT0);  // and one of 3 (its time limit)
  // Lengths 1 and 3: mean 2, sample variance 2, ci95 = 1.96 * sqrt(2 / 2).
  EXPECT_EQ(w.summaryJson(c),
            "{\"robots\": 3, \"episodes\": 2, \"mean_episode_length\": 2, "
            "\"episode_length_ci95\": 1.96, \"success_rate\": 0, \"total_steps\": 4, "
            "\"missed_actions\": 6, \"rejected_actions\": 4, \"unauthenticated_actions\": 6}");
}

TEST(SimWorldStepper, TheSnapshotIsTheArenasState) {
  WorldStepperOptions o = stepperOptions(3, 10);
  o.arena.success_radius_m = 0.2;
  WorldStepper w(o);
  w.start(kT0);
  w.step({2, 0, 4}, 0, kT0);
  const auto s = w.snapshot();
  ASSERT_EQ(s.positions.size(), 3u);
  ASSERT_EQ(s.goals.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(s.positions[i], w.arena().position(i));
    EXPECT_EQ(s.goals[i], w.arena().goal(i));
  }
  EXPECT_EQ(s.success_radius_m, 0.2);
  EXPECT_EQ(s.step, 1);
  EXPECT_EQ(s.episode, w.currentEpisode());
  EXPECT_EQ(s.episodes_done, 0u);
}

}  // namespace
