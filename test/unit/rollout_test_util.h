#pragma once
// The per-sample arrays that a rollout's storage (RolloutStorage) and a gathered minibatch
// (Minibatch) both hold, compared field by field: the tests of the threaded rollout and of the
// threaded gather check each against its serial twin with it.

#include <gtest/gtest.h>

namespace fcmnet::test {

template <typename Samples>
void expectSameSampleArrays(const Samples& a, const Samples& b) {
  EXPECT_EQ(a.obs, b.obs);
  EXPECT_EQ(a.states, b.states);
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.teacher_actions, b.teacher_actions);
  EXPECT_EQ(a.logp, b.logp);
  EXPECT_EQ(a.values, b.values);
  EXPECT_EQ(a.actor_h, b.actor_h);
  EXPECT_EQ(a.actor_c, b.actor_c);
  EXPECT_EQ(a.critic_h, b.critic_h);
  EXPECT_EQ(a.critic_c, b.critic_c);
}

}  // namespace fcmnet::test
