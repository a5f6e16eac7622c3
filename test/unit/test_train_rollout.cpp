// Rollout storage layout, deterministic minibatch shuffling and gathering.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "fcmnet/train/rollout.h"
#include "parallel_test_util.h"
#include "rollout_test_util.h"

using fcmnet::train::RolloutShape;
using fcmnet::train::RolloutStorage;

namespace {
RolloutShape smallShape() {
  RolloutShape s;
  s.steps = 4;
  s.arenas = 3;
  s.agents = 2;
  s.obs_dim = 5;
  s.state_dim = 7;
  s.actor_hidden = 3;
  s.critic_hidden = 4;
  return s;
}
// A value that encodes where it was stored.
float code(int t, int e, int i, int d) {
  return float(t * 1000 + e * 100 + i * 10 + d);
}
}  // namespace

TEST(Rollout, BuffersHaveTheDocumentedLayout) {
  RolloutStorage r(smallShape());
  EXPECT_EQ(r.numSamples(), 12);
  EXPECT_EQ(r.obs.size(), 4u * 3 * 2 * 5);
  EXPECT_EQ(r.states.size(), 4u * 3 * 2 * 7);
  EXPECT_EQ(r.dones.size(), 12u);
  EXPECT_EQ(r.keys.size(), 12u);
  EXPECT_EQ(r.last_values.size(), 6u);
  EXPECT_EQ(r.critic_h.size(), 4u * 3 * 2 * 4);
  // [t][e][n][dim]
  EXPECT_EQ(r.obsAt(2) - r.obs.data(), 2 * 3 * 2 * 5);
  EXPECT_EQ(r.statesAt(1) - r.states.data(), 1 * 3 * 2 * 7);
  EXPECT_EQ(r.criticCAt(3) - r.critic_c.data(), 3 * 3 * 2 * 4);
  EXPECT_EQ(r.donesAt(3) - r.dones.data(), 9);
  EXPECT_EQ(r.keysAt(2) - r.keys.data(), 6);
  EXPECT_THROW(RolloutStorage(RolloutShape{}), std::invalid_argument);
}

TEST(Rollout, MinibatchesPartitionDeterministically) {
  fcmnet::Rng a(5), b(5), c(6);
  const auto ma = fcmnet::train::shuffledMinibatches(103, 4, a);
  const auto mb = fcmnet::train::shuffledMinibatches(103, 4, b);
  const auto mc = fcmnet::train::shuffledMinibatches(103, 4, c);
  EXPECT_EQ(ma, mb);
  EXPECT_NE(ma, mc);
  ASSERT_EQ(ma.size(), 4u);
  std::multiset<int> all;
  for (const auto& m : ma) {
    EXPECT_TRUE(m.size() == 25 || m.size() == 26) << m.size();
    all.insert(m.begin(), m.end());
  }
  ASSERT_EQ(all.size(), 103u);
  int expect = 0;
  for (int x : all) EXPECT_EQ(x, expect++);  // each index exactly once
  // Shuffled, not the identity.
  std::vector<int32_t> flat;
  for (const auto& m : ma) flat.insert(flat.end(), m.begin(), m.end());
  std::vector<int32_t> sorted = flat;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_NE(flat, sorted);
  // The next epoch continues the stream: a different order.
  EXPECT_NE(fcmnet::train::shuffledMinibatches(103, 4, a), ma);
  fcmnet::Rng d(1);
  EXPECT_THROW(fcmnet::train::shuffledMinibatches(3, 4, d), std::invalid_argument);
}

TEST(Rollout, GatherCopiesTheRightRows) {
  const RolloutShape s = smallShape();
  RolloutStorage r(s);
  for (int t = 0; t < s.steps; ++t)
    for (int e = 0; e < s.arenas; ++e) {
      r.keysAt(t)[e] = {77, uint64_t(10 + e), uint64_t(t)};
      for (int i = 0; i < s.agents; ++i) {
        const size_t k = (size_t(t) * s.arenas + e) * s.agents + i;
        for (int d = 0; d < s.obs_dim; ++d) r.obs[k * s.obs_dim + d] = code(t, e, i, d);
        for (int d = 0; d < s.state_dim; ++d) r.states[k * s.state_dim + d] = -code(t, e, i, d);
        for (int d = 0; d < s.critic_hidden; ++d)
          r.critic_c[k * s.critic_hidden + d] = code(t, e, i, d) + 0.5f;
        r.actions[k] = t + e + i;
        r.advantages[k] = code(t, e, i, 9);
        r.logp[k] = -float(k);
      }
    }
  const int32_t idx[3] = {7, 0, 11};  // (t, e) = (2, 1), (0, 0), (3, 2)
  fcmnet::train::Minibatch mb;
  fcmnet::train::gatherMinibatch(r, idx, 3, &mb);
  ASSERT_EQ(mb.size, 3);
  const int te[3][2] = {{2, 1}, {0, 0}, {3, 2}};
  for (int b = 0; b < 3; ++b) {
    const int t = te[b][0], e = te[b][1];
    EXPECT_EQ(mb.arena[b], e);
    EXPECT_EQ(mb.keys[b].episode, uint64_t(10 + e));
    EXPECT_EQ(mb.keys[b].step, uint64_t(t));
    for (int i = 0; i < s.agents; ++i) {
      for (int d = 0; d < s.obs_dim; ++d)
        EXPECT_EQ(mb.obs[(b * s.agents + i) * s.obs_dim + d], code(t, e, i, d));
      for (int d = 0; d < s.state_dim; ++d)
        EXPECT_EQ(mb.states[(b * s.agents + i) * s.state_dim + d], -code(t, e, i, d));
      EXPECT_EQ(mb.critic_c[(b * s.agents + i) * s.critic_hidden + 3], code(t, e, i, 3) + 0.5f);
      EXPECT_EQ(mb.actions[b * s.agents + i], t + e + i);
      EXPECT_EQ(mb.advantages[b * s.agents + i], code(t, e, i, 9));
    }
  }
  const int32_t bad[1] = {12};
  EXPECT_THROW(fcmnet::train::gatherMinibatch(r, bad, 1, &mb), std::out_of_range);
}

TEST(Rollout, ComputeAdvantagesUsesTheStoredArrays) {
  RolloutShape s = smallShape();
  s.steps = 2;
  s.arenas = 1;
  s.agents = 1;
  RolloutStorage r(s);
  r.rewards = {1.0f, 1.0f};
  r.values = {0.0f, 0.0f};
  r.last_values = {2.0f};
  r.computeAdvantages({0.5, 1.0, false});
  // No done: A1 = 1 + .5·2 = 2; A0 = 1 + .5·0 + .5·A1 = 2.
  EXPECT_NEAR(r.advantages[1], 2.0, 1e-6);
  EXPECT_NEAR(r.advantages[0], 2.0, 1e-6);
  r.dones = {1, 0};
  r.computeAdvantages({0.5, 1.0, false});
  EXPECT_NEAR(r.advantages[0], 1.0, 1e-6);
}

// The gather with its rows over threads (the trainer's path) fills every field as the serial one:
// 37 samples (no multiple of the 8 ranges) out of 16 x 5.
TEST(Rollout, ParallelGatherMatchesSerial) {
  RolloutShape s = smallShape();
  s.steps = 16;
  s.arenas = 5;
  RolloutStorage r(s);
  auto fill = [](auto& v, float base) {
    for (size_t i = 0; i < v.size(); ++i) v[i] = decltype(v[0] + 0)(base + float(i % 977));
  };
  fill(r.obs, 1);
  fill(r.states, 2);
  fill(r.actions, 3);
  fill(r.teacher_actions, 4);
  fill(r.logp, 5);
  fill(r.values, 6);
  fill(r.advantages, 7);
  fill(r.returns, 8);
  fill(r.actor_h, 9);
  fill(r.actor_c, 10);
  fill(r.critic_h, 11);
  fill(r.critic_c, 12);
  for (size_t k = 0; k < r.keys.size(); ++k) r.keys[k] = {5, uint64_t(k), uint64_t(3 * k)};
  fcmnet::Rng rng(4);
  const auto mbs = fcmnet::train::shuffledMinibatches(r.numSamples(), 2, rng);
  const std::vector<int32_t>& idx = mbs[1];
  ASSERT_EQ(idx.size(), 40u);
  const int count = 37;
  fcmnet::train::Minibatch a, b;
  fcmnet::train::gatherMinibatch(r, idx.data(), count, &a);
  fcmnet::train::gatherMinibatch(r, idx.data(), count, &b, fcmnet::test::threadedFor(3));
  EXPECT_EQ(b.size, count);
  EXPECT_EQ(a.sample, b.sample);
  EXPECT_EQ(a.arena, b.arena);
  fcmnet::test::expectSameSampleArrays(a, b);
  EXPECT_EQ(a.advantages, b.advantages);
  EXPECT_EQ(a.returns, b.returns);
  ASSERT_EQ(a.keys.size(), b.keys.size());
  for (size_t k = 0; k < a.keys.size(); ++k) {
    EXPECT_EQ(a.keys[k].episode, b.keys[k].episode) << k;
    EXPECT_EQ(a.keys[k].step, b.keys[k].step) << k;
  }
  EXPECT_EQ(b.obs[size_t(count - 1) * s.agents * s.obs_dim],
            r.obs[size_t(idx[count - 1]) * s.agents * s.obs_dim]);  // the last row too
}
