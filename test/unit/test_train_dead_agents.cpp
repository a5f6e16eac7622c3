// Dead agents in MAPPO's statistics (issue 35): a dead agent's step enters neither the loss nor
// the minibatch's advantage mean and std (ppo_loss.h: normalizeAdvantages with `active`), so
// whatever a dead row holds, the living rows' update is the same.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "fcmnet/core/random.h"
#include "fcmnet/train/learner.h"
#include "fcmnet/train/ppo_loss.h"
#include "fcmnet/train/ppo_update.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/train_options.h"

using fcmnet::train::normalizeAdvantages;

TEST(DeadAgents, AdvantageStatisticsLeaveDeadRowsOut) {
  // Living values 0.5, -1.2, 2.0, 0.1 (population mean 0.35, std by hand below); rows 2 and 4
  // are dead and hold garbage.
  const std::vector<uint8_t> active = {1, 1, 0, 1, 0, 1};
  const double living[4] = {0.5, -1.2, 2.0, 0.1};
  const double mean = (0.5 - 1.2 + 2.0 + 0.1) / 4;
  double var = 0;
  for (double x : living) var += (x - mean) * (x - mean);
  const double sd = std::sqrt(var / 4);
  std::vector<std::vector<float>> results;
  for (float garbage : {0.0f, 1e6f, -3.5e4f, 7.0f}) {
    std::vector<float> a = {0.5f, -1.2f, garbage, 2.0f, -garbage, 0.1f};
    normalizeAdvantages(a.data(), a.size(), active.data());
    int k = 0;
    for (size_t j = 0; j < a.size(); ++j) {
      if (active[j]) {
        EXPECT_NEAR(a[j], (living[k++] - mean) / (sd + 1e-8), 1e-6) << j << " " << garbage;
      } else {
        EXPECT_EQ(a[j], 0.0f) << j;  // no loss, no statistic
      }
    }
    results.push_back(a);
  }
  for (const auto& r : results)  // the garbage does not move a living row by one bit
    EXPECT_EQ(0, std::memcmp(r.data(), results[0].data(), r.size() * sizeof(float)));
  // An all-ones mask is no mask, bit for bit; no living row leaves zeros.
  std::vector<float> x = {3.0f, -1.0f, 0.25f, 8.0f}, y = x;
  const std::vector<uint8_t> ones(4, 1), none(4, 0);
  normalizeAdvantages(x.data(), x.size());
  normalizeAdvantages(y.data(), y.size(), ones.data());
  EXPECT_EQ(0, std::memcmp(x.data(), y.data(), x.size() * sizeof(float)));
  normalizeAdvantages(y.data(), y.size(), none.data());
  for (float v : y) EXPECT_EQ(v, 0.0f);
}

// The whole update: experience collected on 3m (agents die in it), learned once as collected and
// once with garbage in the dead rows' rewards and values. With γ = 0 every row's advantage is its
// own r - V (with γ > 0, GAE rightly carries the team reward a dead agent's rows still see back
// into its last living step), so the garbage changes the dead rows' advantages and returns alone.
// Both networks must come out the same, bit for bit.
TEST(DeadAgents, GarbageInDeadRowsDoesNotMoveTheUpdate) {
  using namespace fcmnet::train;
  const TrainOptions o = loadTrainOptions(
      "", {"task=smac", "smac.map=3m", "model.num_agents=3", "model.hidden=8",
           "model.actor_embed=8", "model.critic_embed=8", "ppo.teacher=none", "ppo.teacher_coef=0",
           "ppo.gamma=0", "ppo.num_arenas=3", "ppo.rollout_steps=40", "ppo.epochs=2",
           "ppo.minibatches=2", "run.threads=1", "run.seed=5"});
  ASSERT_TRUE(o.ppo.normalize_advantages);
  RolloutCollector col(o, 3, 1);
  col.reset(0.1, 1, 2);
  const auto aspec = trainingActorSpec(o), cspec = trainingCriticSpec(o);
  const TrainedNetwork actor0(aspec, {}, 1), critic0(cspec, {}, 2);
  RolloutStorage clean(rolloutShapeFor(o, 3));
  CollectInfo info;
  ValueNormalizer vn;
  col.collect(actor0.params, critic0.params, vn, &clean, &info);
  RolloutStorage dirty = clean;
  int dead = 0;
  for (size_t r = 0; r < clean.active.size(); ++r)
    if (!clean.active[r]) {
      ++dead;
      dirty.rewards[r] = 1e4f * float(1 + r % 7);
      dirty.values[r] = -5e3f;
    }
  ASSERT_GT(dead, 0);
  auto learnOn = [&](RolloutStorage& exp, TrainedNetwork& a, TrainedNetwork& c) {
    PpoLearner learner(o, aspec, cspec, (3 * 40 + 1) / 2, 1);
    fcmnet::Rng rng(9);
    ValueNormalizer v;
    GoalProbe probe(aspec.headIn(), {});
    UpdateStats st;
    learner.learn(exp, updateSchedule(o, 0, 0.0), rng, v, a, c, probe, st);
  };
  TrainedNetwork a1 = actor0, c1 = critic0, a2 = actor0, c2 = critic0;
  learnOn(clean, a1, c1);
  learnOn(dirty, a2, c2);
  ASSERT_EQ(a1.params.size(), a2.params.size());
  EXPECT_EQ(0, std::memcmp(a1.params.data(), a2.params.data(), a1.params.size() * sizeof(float)));
  EXPECT_EQ(0, std::memcmp(c1.params.data(), c2.params.data(), c1.params.size() * sizeof(float)));
  // ... and the update did move the actor (the comparison is not of two untouched copies).
  EXPECT_NE(0,
            std::memcmp(a1.params.data(), actor0.params.data(), a1.params.size() * sizeof(float)));
}
