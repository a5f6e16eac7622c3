// Adam against hand-computed steps, state save/restore, gradient clipping and the schedule;
// the value normaliser and the NaN guard.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "fcmnet/train/numeric_guard.h"
#include "fcmnet/train/optim.h"
#include "fcmnet/train/value_norm.h"
#include "parallel_test_util.h"

using fcmnet::train::Adam;
using fcmnet::train::AdamOptions;

namespace {
const float kHalfScale = 0.5f;
}  // namespace

TEST(Adam, FirstStepIsLrTimesSign) {
  // Step 1 with bias correction: m̂ = g, v̂ = g², so Δ = -lr·g / (|g| + eps).
  Adam adam(3, AdamOptions{0.9, 0.999, 1e-5});
  std::vector<float> p{1.0f, -2.0f, 0.5f}, g{0.5f, -4.0f, 1e-5f};
  adam.step(p.data(), g.data(), 0.1);
  EXPECT_NEAR(p[0], 1.0 - 0.1 * 0.5 / (0.5 + 1e-5), 1e-6);
  EXPECT_NEAR(p[1], -2.0 + 0.1 * 4.0 / (4.0 + 1e-5), 1e-6);
  EXPECT_NEAR(p[2], 0.5 - 0.1 * 1e-5 / (1e-5 + 1e-5), 1e-6);  // eps matters for tiny gradients
  EXPECT_EQ(adam.stepCount(), 1);
}

TEST(Adam, TwoStepsByHand) {
  const double b1 = 0.9, b2 = 0.999, eps = 1e-5, lr = 0.01;
  Adam adam(1, AdamOptions{b1, b2, eps});
  float p = 2.0f;
  const float g1 = 1.0f, g2 = -3.0f;
  adam.step(&p, &g1, lr);
  adam.step(&p, &g2, lr);
  // By hand: m1 = .1, v1 = .001; m2 = .09 - .3 = -.21, v2 = .000999 + .009 = .009999.
  const double m2 = -0.21, v2 = 0.009999;
  const double x1 = 2.0 - lr * 1.0 / (1.0 + eps);
  const double x2 = x1 - (lr / (1 - b1 * b1)) * m2 / (std::sqrt(v2) / std::sqrt(1 - b2 * b2) + eps);
  EXPECT_NEAR(p, x2, 1e-6);
  EXPECT_NEAR(adam.firstMoment()[0], m2, 1e-7);
  EXPECT_NEAR(adam.secondMoment()[0], v2, 1e-8);
}

TEST(Adam, StateRoundTripContinuesIdentically) {
  const size_t n = 50;
  std::vector<float> pa(n), pb, g(n);
  for (size_t i = 0; i < n; ++i) pa[i] = 0.01f * float(i);
  Adam a(n);
  auto grad = [&](int s) {
    for (size_t i = 0; i < n; ++i) g[i] = std::sin(float(i * 7 + s));
  };
  grad(0);
  a.step(pa.data(), g.data(), 1e-3);
  grad(1);
  a.step(pa.data(), g.data(), 1e-3);
  const std::string state = a.saveState();
  pb = pa;
  Adam b(n);
  b.loadState(state);
  EXPECT_EQ(b.stepCount(), 2);
  for (int s = 2; s < 5; ++s) {
    grad(s);
    a.step(pa.data(), g.data(), 1e-3);
    b.step(pb.data(), g.data(), 1e-3);
  }
  EXPECT_EQ(pa, pb);  // bitwise
  Adam wrong(n + 1);
  EXPECT_THROW(wrong.loadState(state), std::runtime_error);
  EXPECT_THROW(b.loadState(state.substr(0, state.size() - 1)), std::runtime_error);
  EXPECT_THROW(b.loadState("garbage"), std::runtime_error);
}

TEST(GradClip, ClipsToMaxNormAndReturnsPreClipNorm) {
  std::vector<float> g{3.0f, 4.0f};
  EXPECT_DOUBLE_EQ(fcmnet::train::clipGradNorm(g.data(), 2, 10.0), 5.0);
  EXPECT_EQ(g[0], 3.0f);  // below the limit: untouched
  EXPECT_DOUBLE_EQ(fcmnet::train::clipGradNorm(g.data(), 2, 1.0), 5.0);
  EXPECT_NEAR(g[0], 3.0 / (5.0 + 1e-6), 1e-7);
  EXPECT_NEAR(g[1], 4.0 / (5.0 + 1e-6), 1e-7);
  // Global over several arrays: sqrt(1 + 4 + 4 + 16) = 5.
  std::vector<float> a{1, 2}, b{2, 4};
  const double norm = fcmnet::train::clipGradNorm({{a.data(), 2}, {b.data(), 2}}, 2.5);
  EXPECT_DOUBLE_EQ(norm, 5.0);
  EXPECT_NEAR(b[1], 4 * 2.5 / (5.0 + 1e-6), 1e-6);
  EXPECT_NEAR(a[0], 1 * 2.5 / (5.0 + 1e-6), 1e-6);
  // Non-finite: reported, gradients left alone.
  std::vector<float> bad{1.0f, std::numeric_limits<float>::quiet_NaN()};
  EXPECT_TRUE(std::isnan(fcmnet::train::clipGradNorm(bad.data(), 2, 1.0)));
  EXPECT_EQ(bad[0], 1.0f);
}

TEST(Schedule, LinearToZero) {
  using fcmnet::train::linearSchedule;
  EXPECT_DOUBLE_EQ(linearSchedule(4e-4, 0.0, 0, 100), 4e-4);
  EXPECT_DOUBLE_EQ(linearSchedule(4e-4, 0.0, 25, 100), 3e-4);
  EXPECT_DOUBLE_EQ(linearSchedule(4e-4, 0.0, 100, 100), 0.0);
  EXPECT_DOUBLE_EQ(linearSchedule(4e-4, 0.0, 150, 100), 0.0);
  EXPECT_DOUBLE_EQ(linearSchedule(0.01, 0.001, 50, 100), 0.0055);
}

TEST(ValueNormalizer, MomentsByHand) {
  fcmnet::train::ValueNormalizer vn(0.5);
  const float x[2] = {1.0f, 3.0f};
  vn.update(x, 2);
  // m1 = .5·2 = 1, m2 = .5·5 = 2.5, d = .5 -> mean 2, var 5 - 4 = 1.
  EXPECT_NEAR(vn.mean(), 2.0, 1e-12);
  EXPECT_NEAR(vn.stddev(), 1.0, 1e-12);
  const float y[2] = {5.0f, 5.0f};
  vn.update(y, 2);
  // m1 = .5 + 2.5 = 3, m2 = 1.25 + 12.5 = 13.75, d = .75 -> mean 4, var 18.333 - 16.
  EXPECT_NEAR(vn.mean(), 4.0, 1e-12);
  EXPECT_NEAR(vn.stddev(), std::sqrt(13.75 / 0.75 - 16.0), 1e-12);
  float z[1] = {6.0f};
  vn.normalize(z, 1);
  EXPECT_NEAR(z[0], 2.0 / std::sqrt(13.75 / 0.75 - 16.0), 1e-6);
  vn.denormalize(z, 1);
  EXPECT_NEAR(z[0], 6.0, 1e-5);
  fcmnet::train::ValueNormalizer back;
  back.loadState(vn.saveState());
  EXPECT_EQ(back.mean(), vn.mean());
  EXPECT_EQ(back.stddev(), vn.stddev());
  EXPECT_THROW(back.loadState("x"), std::runtime_error);
}

TEST(NumericGuard, DetectsNonFiniteAndStopsAfterKInARow) {
  std::vector<float> x{1, 2, std::numeric_limits<float>::infinity(), 4,
                       std::numeric_limits<float>::quiet_NaN()};
  EXPECT_EQ(fcmnet::train::countNonFinite(x.data(), x.size()), 2u);
  EXPECT_FALSE(fcmnet::train::allFinite(x.data(), x.size()));
  EXPECT_TRUE(fcmnet::train::allFinite(x.data(), 2));
  fcmnet::train::NonFiniteGuard guard(3);
  EXPECT_FALSE(guard.record(false));
  EXPECT_FALSE(guard.record(false));
  EXPECT_TRUE(guard.record(true));  // a good update resets the run
  EXPECT_FALSE(guard.shouldStop());
  guard.record(false);
  guard.record(false);
  EXPECT_FALSE(guard.shouldStop());
  guard.record(false);
  EXPECT_TRUE(guard.shouldStop());
  EXPECT_EQ(guard.total(), 5);
}

// Adam over ranges on threads (the trainer's path), with the clipping scale applied in the same
// pass, gives the serial step's parameters, moments and scaled gradients bit for bit. 1013
// parameters: no multiple of the 8 ranges of 16-float blocks.
TEST(Adam, ParallelStepMatchesSerialBitwise) {
  const size_t n = 1013;
  for (const float* scale : {static_cast<const float*>(nullptr), &kHalfScale}) {
    Adam a(n, AdamOptions{0.9, 0.999, 1e-5}), b(n, AdamOptions{0.9, 0.999, 1e-5});
    std::vector<float> pa(n), pb;
    for (size_t i = 0; i < n; ++i) pa[i] = std::sin(0.37f * float(i));
    pb = pa;
    for (int step = 0; step < 3; ++step) {
      std::vector<float> ga(n);
      for (size_t i = 0; i < n; ++i) ga[i] = std::cos(1.3f * float(i) + float(step)) * 3.0f;
      std::vector<float> gb = ga;
      if (scale)
        for (float& g : ga) g *= *scale;  // as clipGradNorm does before Adam
      a.step(pa.data(), ga.data(), 0.01);
      b.step(pb.data(), gb.data(), 0.01, fcmnet::test::threadedFor(2), scale);
      EXPECT_EQ(ga, gb) << "step " << step;
    }
    EXPECT_EQ(b.stepCount(), 3);
    EXPECT_EQ(pa, pb);
    EXPECT_EQ(a.firstMoment(), b.firstMoment());
    EXPECT_EQ(a.secondMoment(), b.secondMoment());
    EXPECT_NE(pa[5], std::sin(0.37f * 5.0f));  // it moved
  }
}
