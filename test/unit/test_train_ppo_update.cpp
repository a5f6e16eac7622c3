// The pieces of one PPO update (ppo_update.h): the schedules at given env steps against values
// worked out by hand, the per-network step (skip on a non-finite loss or gradient, clip, Adam) and
// the means over minibatches that reach the metrics row. Trainer tests (test_train_trainer.cpp)
// cover the update as a whole (the first ratio of 1, resume, determinism).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "fcmnet/core/parameters.h"
#include "fcmnet/train/ppo_update.h"
#include "fcmnet/train/trainer.h"
#include "parallel_test_util.h"

using namespace fcmnet::train;

namespace {

TrainOptions options() {
  TrainOptions o;
  o.run.total_steps = 1000;
  o.ppo.actor_lr = 1e-3;
  o.ppo.critic_lr = 2e-3;
  o.ppo.lr_final_fraction = 0.1;
  o.ppo.entropy_coef = 0.02;
  o.ppo.entropy_coef_final = 0.0;
  o.ppo.teacher_coef = 1.0;
  return o;
}

}  // namespace

TEST(UpdateSchedule, ConstantByDefaultLinearWhenAsked) {
  TrainOptions o = options();
  o.ppo.lr_schedule = Schedule::kConstant;
  o.ppo.entropy_schedule = Schedule::kConstant;
  UpdateSchedule s = updateSchedule(o, 500, 0.25);
  EXPECT_DOUBLE_EQ(s.actor_lr, 1e-3);
  EXPECT_DOUBLE_EQ(s.critic_lr, 2e-3);
  EXPECT_DOUBLE_EQ(s.entropy_coef, 0.02);
  EXPECT_DOUBLE_EQ(s.teacher_coef, 1.0);
  EXPECT_DOUBLE_EQ(s.bit_drop_prob, 0.25);
  o.ppo.lr_schedule = Schedule::kLinear;
  o.ppo.entropy_schedule = Schedule::kLinear;
  s = updateSchedule(o, 500, 0.0);
  // Halfway from lr to 0.1 lr: 0.55 lr; entropy halfway from 0.02 to 0.
  EXPECT_NEAR(s.actor_lr, 0.55e-3, 1e-15);
  EXPECT_NEAR(s.critic_lr, 1.1e-3, 1e-15);
  EXPECT_NEAR(s.entropy_coef, 0.01, 1e-15);
  s = updateSchedule(o, 5000, 0.0);  // past the end: the final values
  EXPECT_NEAR(s.actor_lr, 1e-4, 1e-15);
  EXPECT_NEAR(s.entropy_coef, 0.0, 1e-15);
}

TEST(UpdateSchedule, TeacherDecaysToZeroAndStays) {
  TrainOptions o = options();
  o.ppo.teacher_decay_steps = 400;
  EXPECT_DOUBLE_EQ(updateSchedule(o, 0, 0).teacher_coef, 1.0);
  EXPECT_NEAR(updateSchedule(o, 100, 0).teacher_coef, 0.75, 1e-15);
  EXPECT_DOUBLE_EQ(updateSchedule(o, 400, 0).teacher_coef, 0.0);
  EXPECT_DOUBLE_EQ(updateSchedule(o, 900, 0).teacher_coef, 0.0);
}

TEST(UpdateSchedule, BitNoiseStartsLateThenRamps) {
  TrainOptions o = options();
  o.ppo.bit_noise_coef = 0.2;
  o.ppo.bit_noise_start_steps = 300;
  o.ppo.bit_noise_ramp_steps = 200;
  EXPECT_DOUBLE_EQ(updateSchedule(o, 299, 0).bit_noise_coef, 0.0);
  EXPECT_NEAR(updateSchedule(o, 400, 0).bit_noise_coef, 0.1, 1e-15);
  EXPECT_NEAR(updateSchedule(o, 800, 0).bit_noise_coef, 0.2, 1e-15);
  o.ppo.bit_noise_ramp_steps = 0;  // no ramp: the full coefficient from the start step
  EXPECT_NEAR(updateSchedule(o, 300, 0).bit_noise_coef, 0.2, 1e-15);
}

TEST(StepNetwork, SkipsNonFiniteClipsThenSteps) {
  fcmnet::ParameterLayout layout;
  layout.add("w", {2});
  fcmnet::Parameters<float> p(layout);
  p.data()[0] = 1.0f;
  p.data()[1] = -1.0f;
  Adam adam(2);
  std::vector<float> g{3.0f, 4.0f};  // norm 5
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(std::isnan(stepNetwork(nan, g, p, adam, 0.1, 1.0)));
  EXPECT_EQ(adam.stepCount(), 0);  // nothing moved
  EXPECT_EQ(p.data()[0], 1.0f);
  std::vector<float> bad{1.0f, std::numeric_limits<float>::infinity()};
  EXPECT_TRUE(std::isnan(stepNetwork(0.5, bad, p, adam, 0.1, 1.0)));
  EXPECT_EQ(adam.stepCount(), 0);
  EXPECT_DOUBLE_EQ(stepNetwork(0.5, g, p, adam, 0.1, 1.0), 5.0);  // the pre-clip norm
  EXPECT_NEAR(g[0], 0.6f, 1e-6);                                  // clipped to norm 1
  EXPECT_NEAR(g[1], 0.8f, 1e-6);
  EXPECT_EQ(adam.stepCount(), 1);
  // Adam's first step moves each parameter by about lr against its gradient's sign.
  EXPECT_NEAR(p.data()[0], 0.9f, 1e-4);
  EXPECT_NEAR(p.data()[1], -1.1f, 1e-4);
}

TEST(UpdateSums, MeansOverTakenStepsNaNWhereNothingMeasured) {
  UpdateSums sums;
  UpdateStats st;
  sums.writeTo(st, true, true);
  EXPECT_TRUE(std::isnan(st.policy_loss));  // no step taken
  EXPECT_TRUE(std::isnan(st.value_loss));
  PolicyLossStats<float> ps;
  ps.policy_loss = 1.0f;
  ps.entropy = 2.0f;
  ImitationLossStats<float> is;
  is.agreement = 0.5f;
  GoalProbeStats<float> gs;
  gs.mse = 4.0f;
  gs.worst_mse = 9.0f;
  sums.addActor(ps, is, gs, 8.0f, 2.0f, 4, 3.0);
  ps.policy_loss = 3.0f;
  is.agreement = 1.0f;
  sums.addActor(ps, is, gs, 0.0f, 0.0f, 4, 5.0);
  ValueLossStats<float> vs;
  vs.loss = 6.0f;
  sums.addCritic(vs, 1.0);
  sums.writeTo(st, true, true);
  EXPECT_DOUBLE_EQ(st.policy_loss, 2.0);
  EXPECT_DOUBLE_EQ(st.entropy, 2.0);
  EXPECT_DOUBLE_EQ(st.teacher_agreement, 0.75);
  EXPECT_DOUBLE_EQ(st.codec_mse, 1.0);  // (8/4 + 0/4) / 2
  EXPECT_DOUBLE_EQ(st.bit_noise, 0.25);
  EXPECT_DOUBLE_EQ(st.goal_rmse_m, 2.0);
  EXPECT_DOUBLE_EQ(st.goal_rmse_worst_m, 3.0);
  EXPECT_DOUBLE_EQ(st.actor_grad_norm, 4.0);
  EXPECT_DOUBLE_EQ(st.value_loss, 6.0);
  EXPECT_DOUBLE_EQ(st.critic_grad_norm, 1.0);
  sums.writeTo(st, false, false);  // no teacher, real-valued messages
  EXPECT_TRUE(std::isnan(st.teacher_agreement));
  EXPECT_TRUE(std::isnan(st.codec_mse));
  EXPECT_TRUE(std::isnan(st.bit_noise));
}

// stepNetwork over threads (its finite check folded into the norm, the clipping into Adam's
// pass) against the serial sequence it replaces: allFinite, clipGradNorm, Adam::step. The same
// norm, gradients, parameters and moments bit for bit, with and without clipping, and the same
// skip for a non-finite gradient. 1013 parameters: no multiple of the ranges.
TEST(StepNetwork, ParallelMatchesTheSerialSequence) {
  const size_t n = 1013;
  fcmnet::ParameterLayout layout;
  layout.add("w", {int(n)});
  for (double max_norm : {0.0, 5.0, 1e6}) {
    fcmnet::Parameters<float> pa(layout), pb(layout);
    for (size_t i = 0; i < n; ++i) pa.data()[i] = pb.data()[i] = std::sin(0.1f * float(i));
    Adam a(n), b(n);
    for (int step = 0; step < 3; ++step) {
      std::vector<float> ga(n);
      for (size_t i = 0; i < n; ++i) ga[i] = std::cos(0.7f * float(i) + float(step));
      std::vector<float> gb = ga;
      ASSERT_TRUE(allFinite(ga.data(), n));
      const double na = clipGradNorm(ga.data(), n, max_norm);
      a.step(pa.data(), ga.data(), 0.05);
      const double nb = stepNetwork(0.5, gb, pb, b, 0.05, max_norm, fcmnet::test::threadedFor(2));
      EXPECT_EQ(na, nb);
      EXPECT_EQ(ga, gb) << "max_norm " << max_norm << ", step " << step;
    }
    EXPECT_GT(a.stepCount(), 0);
    for (size_t i = 0; i < n; ++i) ASSERT_EQ(pa.data()[i], pb.data()[i]) << i;
    EXPECT_EQ(a.firstMoment(), b.firstMoment());
    EXPECT_EQ(a.secondMoment(), b.secondMoment());
  }
  fcmnet::Parameters<float> p(layout);
  Adam adam(n);
  std::vector<float> bad(n, 1.0f);
  bad[n - 1] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_TRUE(std::isnan(stepNetwork(0.5, bad, p, adam, 0.1, 1.0, fcmnet::test::threadedFor(2))));
  bad[n - 1] = -std::numeric_limits<float>::infinity();
  EXPECT_TRUE(std::isnan(stepNetwork(0.5, bad, p, adam, 0.1, 0.0, fcmnet::test::threadedFor(2))));
  EXPECT_EQ(adam.stepCount(), 0);
}
