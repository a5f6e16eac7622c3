// train::SmacWorldStepper (the world node's SMAC task): the engine stepped as the world steps it,
// the stand-ins for missing and unavailable actions, episode ends and the summary; and the
// action mask in a robot's step (RobotStep::finish) and in the world's gate.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "fcmnet/core/init.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/sim/world_stepper.h"
#include "fcmnet/smac/env.h"
#include "fcmnet/train/smac_world.h"

namespace fcmnet::train {
namespace {

using TP = sim::SteppedWorld::TimePoint;

SmacMapData map3m() {
  return loadSmacMap("config/smac", "3m");
}

TEST(SmacWorld, StepsTheEngineAsAPlainEnvWithTheSameActions) {
  const SmacMapData d = map3m();
  SmacWorldOptions o;
  o.seed = 9;
  SmacWorldStepper w(d, o);
  smac::Env ref(d.map, d.units, 9);
  EXPECT_EQ(w.numAgents(), 3);
  EXPECT_EQ(w.numActions(), 9);  // 6 + 3 enemies
  std::vector<float> a(size_t(ref.obsDim())), b(a.size());
  // Walk east (towards the enemies) and attack the first enemy in range: a fight, with deaths.
  for (int s = 0; s < 40 && !ref.ended(); ++s) {
    std::vector<int> moves(3);
    for (int i = 0; i < 3; ++i) {
      int m = ref.availAction(i, smac::kEast) ? int(smac::kEast) : w.defaultAction(i);
      for (int j = 2; j >= 0; --j)
        if (ref.availAction(i, smac::kAttackFirst + j)) m = smac::kAttackFirst + j;
      moves[size_t(i)] = m;
    }
    for (int i = 0; i < 3; ++i) {
      w.env().observation(i, a.data());
      ref.observation(i, b.data());
      ASSERT_EQ(0, std::memcmp(a.data(), b.data(), sizeof(float) * a.size())) << s << " " << i;
    }
    const sim::StepOutcome out = w.step(moves, 0, TP());
    ref.step(moves.data());
    EXPECT_EQ(w.appliedActions(), moves);
    EXPECT_EQ(out.step, uint32_t(s + 1));
    EXPECT_EQ(out.total_steps, uint64_t(s + 1));
    EXPECT_DOUBLE_EQ(out.sim_time_s, 0.5 * (s + 1));  // 8 ticks of 1/16 s per agent step
    EXPECT_EQ(out.ended.has_value(), ref.ended());
  }
  EXPECT_EQ(w.unavailableActions(), std::vector<uint32_t>({0, 0, 0}));
}

TEST(SmacWorld, MissingAndUnavailableActionsBecomeStopAndOnlyTheLatterAreCounted) {
  const SmacMapData d = map3m();
  SmacWorldStepper w(d, SmacWorldOptions());
  smac::Env ref(d.map, d.units, 0);
  // At the start the enemies are out of shoot range: attacking enemy 0 is unavailable.
  ASSERT_FALSE(ref.availAction(1, smac::kAttackFirst));
  w.step({-1, smac::kAttackFirst, smac::kWest}, 1, TP());
  const int stops[3] = {smac::kStop, smac::kStop, smac::kWest};
  ref.step(stops);
  EXPECT_EQ(w.appliedActions(), std::vector<int>({smac::kStop, smac::kStop, smac::kWest}));
  EXPECT_EQ(w.unavailableActions(), std::vector<uint32_t>({0, 1, 0}));
  std::vector<float> a(size_t(ref.stateDim())), b(a.size());
  w.env().state(a.data());
  ref.state(b.data());
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), sizeof(float) * a.size()));
  // Outside the action range: unavailable too (never handed to the engine, which would throw).
  w.step({99, smac::kStop, smac::kStop}, 0, TP());
  EXPECT_EQ(w.unavailableActions()[0], 1u);
  EXPECT_THROW(w.step({1, 1}, 0, TP()), std::invalid_argument);
  EXPECT_NE(w.summaryJson(sim::ActionGate(3, 9).counters()).find("\"unavailable_actions\": 2"),
            std::string::npos);
}

TEST(SmacWorld, AnEpisodeEndsAtTheMapsLimitAndTheNextOneStarts) {
  const SmacMapData d = map3m();
  SmacWorldOptions o;
  o.max_episodes = 1;
  SmacWorldStepper w(d, o);
  const int limit = d.map.episode_limit;  // 3m: 60 (SMAC)
  ASSERT_EQ(limit, 60);
  // Standing still in the corner the allies start in: the enemies walk over and fight; whatever
  // happens, the episode has ended by the limit.
  std::optional<sim::EpisodeEnd> end;
  int steps = 0;
  while (!end && steps < limit) {
    std::vector<int> acts(3);
    for (int i = 0; i < 3; ++i) acts[i] = w.defaultAction(i);
    end = w.step(acts, 0, TP()).ended;
    ++steps;
  }
  ASSERT_TRUE(end.has_value());
  EXPECT_EQ(end->episode, 0u);
  EXPECT_EQ(end->length, uint32_t(steps));
  EXPECT_EQ(end->returns.size(), 3u);
  EXPECT_EQ(end->returns[0], end->returns[2]);  // the team's reward, shared
  EXPECT_EQ(w.currentEpisode(), 1u);
  EXPECT_EQ(w.currentStep(), 0u);
  EXPECT_TRUE(w.finished());
  EXPECT_EQ(w.episodesDone(), 1u);
}

TEST(SmacWorld, AResetEndsAStartedEpisodeOnly) {
  SmacWorldStepper w(map3m(), SmacWorldOptions());
  EXPECT_FALSE(w.reset(TP()).has_value());  // no step taken: nothing to report
  EXPECT_EQ(w.currentEpisode(), 1u);
  w.step({1, 1, 1}, 0, TP());
  const auto e = w.reset(TP());
  ASSERT_TRUE(e.has_value());
  EXPECT_FALSE(e->success);
  EXPECT_EQ(e->length, 1u);
  EXPECT_EQ(w.currentEpisode(), 2u);
}

TEST(SmacWorld, AnUnknownMapNamesTheMapAndThePapersMaps) {
  try {
    loadSmacMap("config/smac", "4m");
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("'4m'"), std::string::npos) << w;
    EXPECT_NE(w.find("10m_vs_11m"), std::string::npos) << w;
  }
}

TEST(SmacWorldGate, TheGateAcceptsTheTasksActionsAndMarksMissingOnesAsAsked) {
  sim::ActionGate g(3, 9);
  g.open(4, 2);
  auto yes = [] { return true; };
  sim::ActionOffer a;
  a.robot = 0;
  a.action = 8;  // attack enemy 2: beyond the arena's five actions
  a.episode = 4;
  a.step = 2;
  EXPECT_EQ(g.offer(0, a, yes), sim::ActionVerdict::kAccepted);
  a.robot = 1;
  a.action = 9;
  EXPECT_EQ(g.offer(1, a, yes), sim::ActionVerdict::kMalformed);
  std::vector<int> out;
  EXPECT_EQ(g.close(out, -1), 2u);
  EXPECT_EQ(out, std::vector<int>({8, -1, -1}));
  sim::ActionGate arena(3);  // the path-finding arena's five actions
  arena.open(0, 0);
  a.robot = 0;
  a.action = 5;
  a.episode = 0;
  a.step = 0;
  EXPECT_EQ(arena.offer(0, a, yes), sim::ActionVerdict::kMalformed);
  EXPECT_EQ(arena.close(out), 3u);
  EXPECT_EQ(out, std::vector<int>({0, 0, 0}));
}

TEST(SmacWorldMask, ARobotsStepChoosesAmongTheAvailableActionsAsTheEvaluator) {
  ModelConfig c;
  c.num_agents = 3;
  c.hidden = 8;
  c.actor_embed = 8;
  c.critic_embed = 8;
  c.num_actions = 9;
  c.task_obs_dim = 30;
  c.task_state_dim = 48;
  const NetworkSpec spec = actorSpec(c);
  Parameters<float> p(spec.layout());
  initParameters(spec, p, 3);
  const ActorModel model(c, std::move(p));
  std::vector<float> obs(30);
  for (int j = 0; j < 30; ++j) obs[size_t(j)] = 0.1f * float(j % 7) - 0.3f;
  const StepKey key{1, 0, 0};
  auto run = [&](const uint8_t* avail, bool greedy, double u) {
    RobotStep s(model, 0);
    s.begin(obs.data(), key);
    for (int k = 0; k < 3; ++k) s.runChannel(k, nullptr);
    return s.finish(greedy, u, avail);
  };
  const RobotStep::Result free = run(nullptr, true, 0);
  ASSERT_EQ(free.logits.size(), 9u);
  // Only the worst action allowed: it is chosen, greedy and sampled.
  int worst = 0;
  for (int j = 1; j < 9; ++j)
    if (free.logits[size_t(j)] < free.logits[size_t(worst)]) worst = j;
  ASSERT_NE(worst, free.action);
  std::vector<uint8_t> only(9, 0);
  only[size_t(worst)] = 1;
  EXPECT_EQ(run(only.data(), true, 0).action, worst);
  EXPECT_EQ(run(only.data(), false, 0.99).action, worst);
  // Every other set: the best available logit (greedy), and the available action whose share of
  // the available probability mass first passes u (sampled), worked out here from the softmax.
  for (int m = 1; m < (1 << 9); m += 37) {
    std::vector<uint8_t> avail(9);
    for (int j = 0; j < 9; ++j) avail[size_t(j)] = (m >> j) & 1;
    int best = -1;
    double mass = 0;
    for (int j = 0; j < 9; ++j)
      if (avail[size_t(j)]) {
        if (best < 0 || free.logits[size_t(j)] > free.logits[size_t(best)]) best = j;
        mass += std::exp(double(free.logits[size_t(j)]));
      }
    EXPECT_EQ(run(avail.data(), true, 0).action, best) << m;
    for (double u : {0.05, 0.5, 0.95}) {
      int expected = -1;
      double acc = 0;
      for (int j = 0; j < 9 && expected < 0; ++j)
        if (avail[size_t(j)] && (acc += std::exp(double(free.logits[size_t(j)])) / mass) > u)
          expected = j;
      EXPECT_EQ(run(avail.data(), false, u).action, expected) << m << " " << u;
    }
  }
}

}  // namespace
}  // namespace fcmnet::train
