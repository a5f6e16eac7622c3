// PPO losses: finite-difference gradient checks in double, hand-computed values, and the
// clipping behaviour exactly at and around the boundaries.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "fcmnet/core/random.h"
#include "fcmnet/train/ppo_loss.h"
#include "parallel_test_util.h"

using fcmnet::train::normalizeAdvantages;
using fcmnet::train::policyLoss;
using fcmnet::train::valueLoss;

namespace {

double relErr(double a, double b, double scale) {
  return std::fabs(a - b) / std::max({std::fabs(a), std::fabs(b), scale});
}

struct PolicyCase {
  int N = 12, A = 5;
  std::vector<double> logits, old_logp, adv;
  std::vector<int32_t> actions;
};

// Random logits; old log-probs from perturbed logits so that ratios spread over both sides of the
// clip range; resampled until no ratio is within 1e-3 of a clip boundary (the loss has kinks
// there, where finite differences are meaningless).
PolicyCase makeCase(uint64_t seed, double clip) {
  fcmnet::Rng rng(seed);
  PolicyCase c;
  for (;;) {
    c.logits.assign(c.N * c.A, 0);
    c.old_logp.assign(c.N, 0);
    c.adv.assign(c.N, 0);
    c.actions.assign(c.N, 0);
    bool ok = true;
    for (int j = 0; j < c.N; ++j) {
      double old_z[16];
      for (int k = 0; k < c.A; ++k) {
        c.logits[j * c.A + k] = rng.normal();
        old_z[k] = c.logits[j * c.A + k] + 0.4 * rng.normal();
      }
      c.actions[j] = static_cast<int32_t>(rng.uniformInt(c.A));
      double lp[16];
      fcmnet::train::logSoftmax(old_z, c.A, lp);
      c.old_logp[j] = lp[c.actions[j]];
      c.adv[j] = rng.normal();
      fcmnet::train::logSoftmax(&c.logits[j * c.A], c.A, lp);
      const double r = std::exp(lp[c.actions[j]] - c.old_logp[j]);
      if (std::fabs(r - (1 + clip)) < 1e-3 || std::fabs(r - (1 - clip)) < 1e-3) ok = false;
    }
    if (ok) return c;
  }
}

}  // namespace

TEST(PpoLoss, HandComputedUniformPolicy) {
  // Two actions, logits 0: p = 0.5, ratio 1, A = 1, action 0.
  const double z[2] = {0, 0}, old_lp = std::log(0.5), adv = 1;
  const int32_t a = 0;
  double g[2];
  const auto st = policyLoss<double>(1, 2, z, &a, &old_lp, &adv, 0.2, 0.01, g);
  EXPECT_NEAR(st.policy_loss, -1.0, 1e-12);
  EXPECT_NEAR(st.entropy, std::log(2.0), 1e-12);
  EXPECT_NEAR(st.loss, -1.0 - 0.01 * std::log(2.0), 1e-12);
  EXPECT_NEAR(st.approx_kl, 0.0, 1e-12);
  EXPECT_NEAR(st.clip_fraction, 0.0, 1e-12);
  // d(-ratio)/dz = -(1[k=a] - p); the entropy is maximal: its gradient is 0.
  EXPECT_NEAR(g[0], -0.5, 1e-12);
  EXPECT_NEAR(g[1], 0.5, 1e-12);
}

TEST(PpoLoss, PolicyGradientMatchesFiniteDifferences) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    const double clip = 0.2, ent = 0.05;
    PolicyCase c = makeCase(seed, clip);
    std::vector<double> g(c.N * c.A);
    const auto st = policyLoss<double>(c.N, c.A, c.logits.data(), c.actions.data(),
                                       c.old_logp.data(), c.adv.data(), clip, ent, g.data());
    ASSERT_GT(st.clip_fraction, 0.0) << "the case should exercise clipping";
    ASSERT_LT(st.clip_fraction, 1.0);
    double gmax = 0;
    for (double x : g) gmax = std::max(gmax, std::fabs(x));
    const double h = 1e-6;
    for (int k = 0; k < c.N * c.A; ++k) {
      std::vector<double> zp = c.logits, zm = c.logits;
      zp[k] += h;
      zm[k] -= h;
      const double lp = policyLoss<double>(c.N, c.A, zp.data(), c.actions.data(), c.old_logp.data(),
                                           c.adv.data(), clip, ent, nullptr)
                            .loss;
      const double lm = policyLoss<double>(c.N, c.A, zm.data(), c.actions.data(), c.old_logp.data(),
                                           c.adv.data(), clip, ent, nullptr)
                            .loss;
      const double fd = (lp - lm) / (2 * h);
      EXPECT_LT(relErr(g[k], fd, 1e-3 * gmax), 1e-6)
          << "seed " << seed << " k " << k << " " << g[k] << " vs " << fd;
    }
  }
}

TEST(PpoLoss, EntropyGradientMatchesFiniteDifferences) {
  // Advantages 0: only the entropy term remains.
  PolicyCase c = makeCase(7, 0.2);
  std::fill(c.adv.begin(), c.adv.end(), 0.0);
  std::vector<double> g(c.N * c.A);
  policyLoss<double>(c.N, c.A, c.logits.data(), c.actions.data(), c.old_logp.data(), c.adv.data(),
                     0.2, 1.0, g.data());
  const double h = 1e-6;
  for (int k = 0; k < c.N * c.A; ++k) {
    std::vector<double> zp = c.logits, zm = c.logits;
    zp[k] += h;
    zm[k] -= h;
    const double fd = (policyLoss<double>(c.N, c.A, zp.data(), c.actions.data(), c.old_logp.data(),
                                          c.adv.data(), 0.2, 1.0, nullptr)
                           .loss -
                       policyLoss<double>(c.N, c.A, zm.data(), c.actions.data(), c.old_logp.data(),
                                          c.adv.data(), 0.2, 1.0, nullptr)
                           .loss) /
                      (2 * h);
    EXPECT_LT(relErr(g[k], fd, 1e-4), 1e-6) << k;
  }
}

TEST(PpoLoss, ClippedSamplesHaveZeroGradientAndBoundaryIsUnclipped) {
  const int A = 3;
  const double z[A] = {0.3, -0.2, 0.1};
  double lp[A];
  fcmnet::train::logSoftmax(z, A, lp);
  const int32_t a = 1;
  const double p[A] = {std::exp(lp[0]), std::exp(lp[1]), std::exp(lp[2])};
  // Choose old log-probs so that ratio = exp(0.25) (above 1+eps for eps < 0.284).
  const double old_lp = lp[a] - 0.25;
  const double ratio = std::exp(0.25);
  double g[A];
  auto run = [&](double clip, double adv) {
    return policyLoss<double>(1, A, z, &a, &old_lp, &adv, clip, 0.0, g);
  };
  // Exactly at the boundary (clip = ratio - 1): not clipped, full gradient, A > 0.
  {
    const double clip = ratio - 1.0;
    ASSERT_EQ(1.0 + clip, ratio);
    const auto st = run(clip, 2.0);
    for (int k = 0; k < A; ++k) EXPECT_NEAR(g[k], -2.0 * ratio * ((k == a) - p[k]), 1e-12);
    EXPECT_NEAR(st.policy_loss, -2.0 * ratio, 1e-12);
    EXPECT_EQ(st.clip_fraction, 0.0);
  }
  // Just inside the clip region (ratio > 1+eps) with A > 0: clipped, zero gradient, loss uses
  // the clipped ratio.
  {
    const double clip = ratio - 1.0 - 1e-9;
    const auto st = run(clip, 2.0);
    for (int k = 0; k < A; ++k) EXPECT_EQ(g[k], 0.0);
    EXPECT_NEAR(st.policy_loss, -2.0 * (1 + clip), 1e-12);
    EXPECT_EQ(st.clip_fraction, 1.0);
  }
  // Same ratio with A < 0: min picks the unclipped term (pessimistic), gradient flows.
  {
    const auto st = run(0.1, -2.0);
    for (int k = 0; k < A; ++k) EXPECT_NEAR(g[k], 2.0 * ratio * ((k == a) - p[k]), 1e-12);
    EXPECT_NEAR(st.policy_loss, 2.0 * ratio, 1e-12);
  }
  // Lower side: ratio = exp(-0.25) < 1 - eps with A < 0 is clipped; with A > 0 it is not.
  {
    const double old_lo = lp[a] + 0.25;
    const double r = std::exp(-0.25);
    double adv = -1.0;
    policyLoss<double>(1, A, z, &a, &old_lo, &adv, 0.1, 0.0, g);
    for (int k = 0; k < A; ++k) EXPECT_EQ(g[k], 0.0);
    adv = 1.0;
    policyLoss<double>(1, A, z, &a, &old_lo, &adv, 0.1, 0.0, g);
    for (int k = 0; k < A; ++k) EXPECT_NEAR(g[k], -r * ((k == a) - p[k]), 1e-12);
    // At the lower boundary exactly: unclipped.
    adv = -1.0;
    const double clip = 1.0 - r;
    ASSERT_EQ(1.0 - clip, r);
    policyLoss<double>(1, A, z, &a, &old_lo, &adv, clip, 0.0, g);
    for (int k = 0; k < A; ++k) EXPECT_NEAR(g[k], r * ((k == a) - p[k]), 1e-12);
  }
}

TEST(PpoLoss, StatisticsByHand) {
  // Two samples, one action each, uniform over 2 actions; ratios exp(0.5) and 1.
  const double z[4] = {0, 0, 0, 0};
  const int32_t a[2] = {0, 1};
  const double old_lp[2] = {std::log(0.5) - 0.5, std::log(0.5)};
  const double adv[2] = {1.0, 1.0};
  const auto st = policyLoss<double>(2, 2, z, a, old_lp, adv, 0.2, 0.0, nullptr);
  const double r = std::exp(0.5);
  EXPECT_NEAR(st.approx_kl, 0.5 * ((r - 1) - 0.5), 1e-12);
  EXPECT_NEAR(st.clip_fraction, 0.5, 1e-12);
  EXPECT_NEAR(st.policy_loss, -0.5 * (1.2 + 1.0), 1e-12);
}

TEST(PpoLoss, RejectsBadActions) {
  const double z[2] = {0, 0}, o = 0, adv = 0;
  const int32_t a = 2;
  EXPECT_THROW(policyLoss<double>(1, 2, z, &a, &o, &adv, 0.2, 0.0, nullptr), std::invalid_argument);
}

TEST(ValueLoss, HandComputedAndClipped) {
  // old 0, clip 0.2.
  // Sample 0: V = 1, R = 2: unclipped error 1, clipped V_c = 0.2 -> error 1.8 is larger: use it,
  //   gradient 0.
  // Sample 1: V = 1, R = -1: unclipped error 2, clipped 1.2: unclipped, gradient (V - R)/N = 1.
  // Sample 2: V = 0.1 (inside the clip range), R = 0.5: both equal, gradient (0.1-0.5)/3.
  const double v[3] = {1, 1, 0.1}, old[3] = {0, 0, 0}, R[3] = {2, -1, 0.5};
  double g[3];
  const auto st = valueLoss<double>(3, v, old, R, 0.2, g);
  EXPECT_NEAR(st.loss, (0.5 * 3.24 + 0.5 * 4.0 + 0.5 * 0.16) / 3.0, 1e-12);
  EXPECT_EQ(g[0], 0.0);
  EXPECT_NEAR(g[1], 2.0 / 3.0, 1e-12);
  EXPECT_NEAR(g[2], -0.4 / 3.0, 1e-12);
  EXPECT_NEAR(st.clip_fraction, 1.0 / 3.0, 1e-12);
  // Clipping off: plain 0.5 * MSE.
  const auto off = valueLoss<double>(3, v, old, R, 0.0, g);
  EXPECT_NEAR(off.loss, (0.5 * 1 + 0.5 * 4 + 0.5 * 0.16) / 3.0, 1e-12);
  EXPECT_NEAR(g[0], -1.0 / 3.0, 1e-12);
}

TEST(ValueLoss, GradientMatchesFiniteDifferences) {
  fcmnet::Rng rng(11);
  const int N = 20;
  std::vector<double> v(N), old(N), R(N), g(N);
  for (int j = 0; j < N; ++j) {
    old[j] = rng.normal();
    double d;
    do d = 0.6 * rng.normal();
    while (std::fabs(std::fabs(d) - 0.2) < 1e-3);  // away from the clip kink
    v[j] = old[j] + d;
    R[j] = rng.normal();
  }
  const auto st = valueLoss<double>(N, v.data(), old.data(), R.data(), 0.2, g.data());
  ASSERT_GT(st.clip_fraction, 0.0);
  const double h = 1e-6;
  for (int j = 0; j < N; ++j) {
    std::vector<double> vp = v, vm = v;
    vp[j] += h;
    vm[j] -= h;
    const double fd = (valueLoss<double>(N, vp.data(), old.data(), R.data(), 0.2, nullptr).loss -
                       valueLoss<double>(N, vm.data(), old.data(), R.data(), 0.2, nullptr).loss) /
                      (2 * h);
    EXPECT_LT(relErr(g[j], fd, 1e-4), 1e-6) << j << ": " << g[j] << " vs " << fd;
  }
}

TEST(ValueLoss, FloatInstantiationAgreesWithDouble) {
  const float v[2] = {1.f, 0.3f}, old[2] = {0.f, 0.f}, R[2] = {-1.f, 0.f};
  float g[2];
  const auto st = valueLoss<float>(2, v, old, R, 0.2f, g);
  EXPECT_NEAR(st.loss, (0.5 * 4 + 0.5 * 0.09) / 2, 1e-6);  // sample 1: V_c = .2, error .04 < .09
  EXPECT_NEAR(g[1], 0.3 / 2, 1e-6);
}

TEST(Advantages, NormalizedPerMinibatchWithPopulationStd) {
  std::vector<float> a{1, 2, 3, 4};
  normalizeAdvantages(a.data(), a.size());
  const double sd = std::sqrt(1.25);  // population std of 1..4
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(a[i], (i + 1 - 2.5) / (sd + 1e-8), 1e-6);
  std::vector<float> one{5};
  normalizeAdvantages(one.data(), 1);
  EXPECT_EQ(one[0], 0.0f);
}

// Teacher imitation (cross-entropy against the oracle's action): hand-computed values, the
// gradient against finite differences in double, unlabelled samples ignored, and accumulation.
TEST(ImitationLoss, HandComputedAndAccumulates) {
  // Two samples, two actions, logits 0 (p = 0.5): sample 0 labelled 1, sample 1 unlabelled.
  const double z[4] = {0, 0, 3, -1};
  const int32_t t[2] = {1, -1};
  double g[4] = {10, 20, 30, 40};
  const auto st = fcmnet::train::imitationLoss<double>(2, 2, z, t, 2.0, g);
  EXPECT_EQ(st.labelled, 1);
  EXPECT_NEAR(st.loss, 2.0 * std::log(2.0), 1e-12);
  // argmax of a tie is action 0, not the target.
  EXPECT_NEAR(st.agreement, 0.0, 1e-12);
  EXPECT_NEAR(g[0], 10 + 2.0 * 0.5, 1e-12);
  EXPECT_NEAR(g[1], 20 + 2.0 * (0.5 - 1), 1e-12);
  EXPECT_EQ(g[2], 30);  // the unlabelled sample's gradient is untouched
  EXPECT_EQ(g[3], 40);
  const int32_t none[2] = {-1, -1};
  EXPECT_EQ(fcmnet::train::imitationLoss<double>(2, 2, z, none, 1.0, nullptr).loss, 0.0);
  const int32_t bad[2] = {2, 0};
  EXPECT_THROW(fcmnet::train::imitationLoss<double>(2, 2, z, bad, 1.0, nullptr),
               std::invalid_argument);
}

TEST(ImitationLoss, GradientMatchesFiniteDifferences) {
  fcmnet::Rng rng(11);
  const int N = 9, A = 5;
  std::vector<double> z(N * A);
  for (double& v : z) v = 2 * rng.normal();
  std::vector<int32_t> t(N);
  for (int j = 0; j < N; ++j) t[j] = j % 4 == 3 ? -1 : static_cast<int32_t>(rng.uniformInt(A));
  std::vector<double> g(N * A, 0.0);
  const auto st = fcmnet::train::imitationLoss<double>(N, A, z.data(), t.data(), 0.7, g.data());
  EXPECT_EQ(st.labelled, 7);
  double gmax = 0;
  for (double x : g) gmax = std::max(gmax, std::fabs(x));
  const double h = 1e-6;
  for (int k = 0; k < N * A; ++k) {
    std::vector<double> zp = z, zm = z;
    zp[k] += h;
    zm[k] -= h;
    const double fd =
        (fcmnet::train::imitationLoss<double>(N, A, zp.data(), t.data(), 0.7, nullptr).loss -
         fcmnet::train::imitationLoss<double>(N, A, zm.data(), t.data(), 0.7, nullptr).loss) /
        (2 * h);
    // Round-off of the central difference is ~1e-10 absolute (loss ~1, h = 1e-6): compare
    // relative to 1% of the largest component.
    EXPECT_LT(relErr(g[k], fd, 1e-2 * gmax), 1e-6) << "k " << k << " " << g[k] << " vs " << fd;
  }
}

// The goal probe (ppo.goal_aux_coef): its loss against a direct computation, and every gradient
// (weights, bias, features) against central differences in double.
TEST(GoalProbeLoss, GradientsMatchFiniteDifferences) {
  fcmnet::Rng rng(12);
  const int n = 3, N = 4 * n, F = 7, stride = 5;
  const double coef = 1.7;
  std::vector<double> W(2 * F), b(2), f(N * F), g(N * stride);
  for (double& v : W) v = rng.normal();
  for (double& v : b) v = rng.normal();
  for (double& v : f) v = rng.uniform(-1, 1);
  for (double& v : g) v = rng.uniform(-1, 1);
  auto loss = [&]() {
    std::vector<double> dW(2 * F), db(2);
    return fcmnet::train::goalProbeLoss<double>(N, n, F, W.data(), b.data(), f.data(), g.data(),
                                                stride, coef, dW.data(), db.data(), nullptr);
  };
  // direct: mean squared error over rows, and the worst robot's
  double mse = 0, per[n] = {0, 0, 0};
  for (int j = 0; j < N; ++j)
    for (int d = 0; d < 2; ++d) {
      double y = b[d];
      for (int k = 0; k < F; ++k) y += W[d * F + k] * f[j * F + k];
      const double e = y - g[j * stride + d];
      mse += e * e / N;
      per[j % n] += e * e / (N / n);
    }
  const auto st = loss();
  EXPECT_NEAR(st.mse, mse, 1e-12);
  EXPECT_NEAR(st.worst_mse, std::max({per[0], per[1], per[2]}), 1e-12);
  EXPECT_GT(st.worst_mse, st.mse);

  std::vector<double> dW(2 * F), db(2), df(N * F, 0.5);  // d_feat is added to: starts at 0.5
  fcmnet::train::goalProbeLoss<double>(N, n, F, W.data(), b.data(), f.data(), g.data(), stride,
                                       coef, dW.data(), db.data(), df.data());
  const double h = 1e-6;
  auto fd = [&](double* x) {
    const double x0 = *x;
    *x = x0 + h;
    const double lp = loss().mse;
    *x = x0 - h;
    const double lm = loss().mse;
    *x = x0;
    return (lp - lm) / (2 * h);
  };
  for (int k = 0; k < 2 * F; ++k) EXPECT_LT(relErr(dW[k], fd(&W[k]), 1e-4), 1e-6) << "W " << k;
  for (int d = 0; d < 2; ++d) EXPECT_LT(relErr(db[d], fd(&b[d]), 1e-4), 1e-6) << "b " << d;
  for (int k = 0; k < N * F; ++k)
    EXPECT_LT(relErr(df[k] - 0.5, coef * fd(&f[k]), 1e-4), 1e-6) << "feature " << k;
  std::vector<double> dW2(2 * F), db2(2);
  EXPECT_THROW(
      fcmnet::train::goalProbeLoss<double>(N - 1, n, F, W.data(), b.data(), f.data(), g.data(),
                                           stride, coef, dW2.data(), db2.data(), nullptr),
      std::invalid_argument);
}

// The goal probe with its rows and W's columns over threads (the trainer's path at run.threads
// > 1) gives the serial function's result bit for bit: the stats, dW, db and the added d_feat.
// Sizes that are no multiple of the chunks (8 row ranges, 16-column blocks).
TEST(GoalProbeLoss, ParallelMatchesSerialBitwise) {
  fcmnet::Rng rng(31);
  const int n = 5, N = 41 * n, F = 37, stride = 6;
  const float coef = 0.3f;
  std::vector<float> W(2 * F + 2), f(size_t(N) * F), g(size_t(N) * stride);
  for (float& v : W) v = float(rng.normal());
  for (float& v : f) v = float(rng.uniform(-1, 1));
  for (float& v : g) v = float(rng.uniform(-2, 2));
  const float* b = W.data() + 2 * F;
  std::vector<float> dW(2 * F), db(2), df(size_t(N) * F, 0.25f);
  const auto st = fcmnet::train::goalProbeLoss<float>(
      N, n, F, W.data(), b, f.data(), g.data(), stride, coef, dW.data(), db.data(), df.data());
  std::vector<float> scratch;
  for (const auto& pf : {fcmnet::test::threadedFor(2), fcmnet::test::threadedFor(3),
                         fcmnet::test::reversedFor(), fcmnet::ParallelFor()}) {
    std::vector<float> dW2(2 * F, 9.0f), db2(2, 9.0f), df2(size_t(N) * F, 0.25f);
    const auto st2 =
        fcmnet::train::goalProbeLoss<float>(N, n, F, W.data(), b, f.data(), g.data(), stride, coef,
                                            dW2.data(), db2.data(), df2.data(), pf, scratch);
    EXPECT_EQ(std::memcmp(&st.mse, &st2.mse, sizeof(float)), 0) << st.mse << " vs " << st2.mse;
    EXPECT_EQ(std::memcmp(&st.worst_mse, &st2.worst_mse, sizeof(float)), 0);
    EXPECT_EQ(std::memcmp(dW.data(), dW2.data(), dW.size() * sizeof(float)), 0);
    EXPECT_EQ(std::memcmp(db.data(), db2.data(), db.size() * sizeof(float)), 0);
    EXPECT_EQ(std::memcmp(df.data(), df2.data(), df.size() * sizeof(float)), 0);
  }
  // Without d_feat (coef 0: the probe only measures) likewise.
  std::vector<float> dW3(2 * F), db3(2);
  const auto st3 = fcmnet::train::goalProbeLoss<float>(
      N, n, F, W.data(), b, f.data(), g.data(), stride, 0.0f, dW3.data(), db3.data(), nullptr,
      fcmnet::test::threadedFor(2), scratch);
  EXPECT_EQ(std::memcmp(&st.mse, &st3.mse, sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(dW.data(), dW3.data(), dW.size() * sizeof(float)), 0);
}
