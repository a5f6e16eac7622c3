// Dead agents in MAPPO's statistics (issue 35): a dead agent's step enters neither the loss, nor
// the minibatch's advantage mean and std (ppo_loss.h: normalizeAdvantages with `active`), nor the
// value normaliser's moments (value_norm.h: update with `active`), so whatever a dead row holds,
// the living rows' update is the same.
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
#include "fcmnet/train/value_norm.h"

using fcmnet::train::normalizeAdvantages;
using fcmnet::train::ValueNormalizer;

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

TEST(DeadAgents, ValueNormaliserLeavesDeadRowsOut) {
  // The living returns of DeadAgents.AdvantageStatisticsLeaveDeadRowsOut; rows 2 and 4 dead.
  const std::vector<uint8_t> active = {1, 1, 0, 1, 0, 1};
  const double mean = (0.5 - 1.2 + 2.0 + 0.1) / 4;
  const double mean_sq = (0.25 + 1.44 + 4.0 + 0.01) / 4;
  std::vector<std::string> states;
  for (float garbage : {0.0f, 1e6f, -3.5e4f, 7.0f}) {
    const std::vector<float> r = {0.5f, -1.2f, garbage, 2.0f, -garbage, 0.1f};
    ValueNormalizer vn(0.5);
    vn.update(r.data(), r.size(), active.data());
    // One update with β = 0.5: μ = 0.5·mean / 0.5, σ² = E[x²] - μ² over the living rows alone.
    EXPECT_NEAR(vn.mean(), mean, 1e-7) << garbage;
    EXPECT_NEAR(vn.stddev(), std::sqrt(mean_sq - mean * mean), 1e-7) << garbage;
    vn.update(r.data(), r.size(), active.data());  // a second batch: the same again
    EXPECT_NEAR(vn.mean(), mean, 1e-7) << garbage;
    states.push_back(vn.saveState());
  }
  for (const auto& st : states) EXPECT_EQ(st, states[0]);  // not moved by one bit
  // An all-ones mask is no mask, bit for bit; a batch with no living row changes nothing.
  const std::vector<float> x = {3.0f, -1.0f, 0.25f, 8.0f};
  const std::vector<uint8_t> ones(4, 1), none(4, 0);
  ValueNormalizer plain, masked;
  plain.update(x.data(), x.size());
  masked.update(x.data(), x.size(), ones.data());
  EXPECT_EQ(plain.saveState(), masked.saveState());
  masked.update(x.data(), x.size(), none.data());
  EXPECT_EQ(plain.saveState(), masked.saveState());
}

namespace {

using namespace fcmnet::train;

struct Learned {
  TrainedNetwork actor0, critic0;  ///< before the update
  TrainedNetwork a1, c1;           ///< learned on the experience as collected
  TrainedNetwork a2, c2;           ///< ... and with garbage in the dead rows
  std::string vnorm0;              ///< a fresh value normaliser
  std::string vnorm1, vnorm2;      ///< the value normaliser after each update
};

// The whole update: experience collected on 3m (agents die in it), learned once as collected and
// once with garbage in the dead rows' rewards and values. With γ = 0 every row's advantage is its
// own r - V (with γ > 0, GAE rightly carries the team reward a dead agent's rows still see back
// into its last living step), so the garbage changes the dead rows' advantages and returns alone.
Learned learnCleanAndDirty(const std::vector<std::string>& extra) {
  std::vector<std::string> args = {
      "task=smac",         "smac.map=3m",          "model.num_agents=3",
      "model.hidden=8",    "model.actor_embed=8",  "model.critic_embed=8",
      "ppo.teacher=none",  "ppo.teacher_coef=0",   "ppo.gamma=0",
      "ppo.num_arenas=3",  "ppo.rollout_steps=40", "ppo.epochs=2",
      "ppo.minibatches=2", "run.threads=1",        "run.seed=5"};
  args.insert(args.end(), extra.begin(), extra.end());
  const TrainOptions o = loadTrainOptions("", args);
  EXPECT_TRUE(o.ppo.normalize_advantages);
  RolloutCollector col(o, 3, 1);
  col.reset(0.1, 1, 2);
  const auto aspec = trainingActorSpec(o), cspec = trainingCriticSpec(o);
  Learned l;
  l.actor0 = TrainedNetwork(aspec, {}, 1);
  l.critic0 = TrainedNetwork(cspec, {}, 2);
  RolloutStorage clean(rolloutShapeFor(o, 3));
  CollectInfo info;
  ValueNormalizer vn;
  col.collect(l.actor0.params, l.critic0.params, vn, &clean, &info);
  RolloutStorage dirty = clean;
  int dead = 0;
  for (size_t r = 0; r < clean.active.size(); ++r)
    if (!clean.active[r]) {
      ++dead;
      dirty.rewards[r] = 1e4f * float(1 + r % 7);
      dirty.values[r] = -5e3f;
    }
  EXPECT_GT(dead, 0);
  auto learnOn = [&](RolloutStorage& exp, TrainedNetwork& a, TrainedNetwork& c, std::string& v) {
    PpoLearner learner(o, aspec, cspec, (3 * 40 + 1) / 2, 1);
    fcmnet::Rng rng(9);
    ValueNormalizer vnorm(o.ppo.value_norm_beta);
    GoalProbe probe(aspec.headIn(), {});
    UpdateStats st;
    learner.learn(exp, updateSchedule(o, 0, 0.0), rng, vnorm, a, c, probe, st);
    v = vnorm.saveState();
  };
  l.vnorm0 = ValueNormalizer(o.ppo.value_norm_beta).saveState();
  l.a1 = l.actor0, l.c1 = l.critic0, l.a2 = l.actor0, l.c2 = l.critic0;
  learnOn(clean, l.a1, l.c1, l.vnorm1);
  learnOn(dirty, l.a2, l.c2, l.vnorm2);
  return l;
}

bool sameBits(const TrainedNetwork& x, const TrainedNetwork& y) {
  return x.params.size() == y.params.size() &&
         std::memcmp(x.params.data(), y.params.data(), x.params.size() * sizeof(float)) == 0;
}

}  // namespace

// Both networks must come out the same, bit for bit.
TEST(DeadAgents, GarbageInDeadRowsDoesNotMoveTheUpdate) {
  const Learned l = learnCleanAndDirty({});
  EXPECT_TRUE(sameBits(l.a1, l.a2));
  EXPECT_TRUE(sameBits(l.c1, l.c2));
  // ... and the update did move the actor (the comparison is not of two untouched copies).
  EXPECT_FALSE(sameBits(l.a1, l.actor0));
}

// The same with the value normaliser on (ppo.value_normalization): the dead rows' garbage returns
// (about 1e4) would shift its mean and so every living row's normalised target; left out, the
// normaliser, the critic and the actor are the same bit for bit.
TEST(DeadAgents, GarbageInDeadRowsDoesNotMoveTheValueNormaliser) {
  const Learned l = learnCleanAndDirty({"ppo.value_normalization=true"});
  EXPECT_EQ(l.vnorm1, l.vnorm2);
  EXPECT_TRUE(sameBits(l.c1, l.c2));
  EXPECT_TRUE(sameBits(l.a1, l.a2));
  // The normaliser took the batch in, and the critic moved.
  EXPECT_NE(l.vnorm1, l.vnorm0);
  EXPECT_FALSE(sameBits(l.c1, l.critic0));
}
