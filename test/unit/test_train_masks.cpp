// Action masks and dead agents in MAPPO (train/masked_policy.h, ppo_loss.h): masked sampling,
// log-probabilities, entropy and greedy actions over the available actions only, gradients checked
// against finite differences in double, and dead agents' steps out of the loss.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <vector>

#include "fcmnet/core/policy.h"
#include "fcmnet/core/random.h"
#include "fcmnet/train/masked_policy.h"
#include "fcmnet/train/ppo_loss.h"

using fcmnet::maskedArgmaxAction;
using fcmnet::maskedSampleAction;
using fcmnet::train::maskedLogProb;
using fcmnet::train::policyLoss;
using fcmnet::train::valueLoss;

namespace {

struct MaskedCase {
  int N = 6, A = 7;
  std::vector<double> logits, old_logp, adv;
  std::vector<int32_t> actions;
  std::vector<uint8_t> avail, active;
};

/// Random logits, masks with 1..A available actions, an available action per sample, old
/// log-probabilities near the new ones (some ratios clipped), one inactive sample.
MaskedCase makeMaskedCase(uint64_t seed) {
  MaskedCase c;
  fcmnet::Rng rng(seed);
  c.logits.resize(size_t(c.N) * c.A);
  c.avail.assign(size_t(c.N) * c.A, 0);
  for (auto& z : c.logits) z = 2 * rng.uniform() - 1;
  for (int j = 0; j < c.N; ++j) {
    uint8_t* av = c.avail.data() + size_t(j) * c.A;
    for (int k = 0; k < c.A; ++k) av[k] = rng.uniform() < 0.5 ? 1 : 0;
    av[j % c.A] = 1;  // at least one
    int a = int(rng.uniformInt(uint64_t(c.A)));
    while (!av[a]) a = (a + 1) % c.A;
    c.actions.push_back(a);
    const double lp = maskedLogProb(c.logits.data() + size_t(j) * c.A, av, c.A, a);
    c.old_logp.push_back(lp + 0.4 * (rng.uniform() - 0.5));
    c.adv.push_back(2 * rng.uniform() - 1);
    c.active.push_back(j == 2 ? 0 : 1);
  }
  return c;
}

double lossOf(const MaskedCase& c, const std::vector<double>& z, double clip, double ent,
              std::vector<double>* g) {
  return policyLoss<double>(c.N, c.A, z.data(), c.actions.data(), c.old_logp.data(), c.adv.data(),
                            clip, ent, g ? g->data() : nullptr, nullptr, c.avail.data(),
                            c.active.data())
      .loss;
}

}  // namespace

TEST(MaskedPolicy, SamplesOnlyAvailableActionsInProportion) {
  // Logits 0, 1, 2, 3 with actions 1 and 3 available: π(1) = e / (e + e³), π(3) = e³ / (e + e³).
  const double z[4] = {0, 1, 2, 3};
  const uint8_t av[4] = {0, 1, 0, 1};
  int count[4] = {0, 0, 0, 0};
  const int draws = 20000;
  for (int k = 0; k < draws; ++k) ++count[maskedSampleAction(z, av, 4, (k + 0.5) / draws)];
  EXPECT_EQ(count[0], 0);
  EXPECT_EQ(count[2], 0);
  const double p1 = std::exp(1.0) / (std::exp(1.0) + std::exp(3.0));
  EXPECT_NEAR(double(count[1]) / draws, p1, 1e-3);
  EXPECT_NEAR(maskedLogProb(z, av, 4, 1), std::log(p1), 1e-12);
  EXPECT_TRUE(std::isinf(maskedLogProb(z, av, 4, 2)));
  // Greedy: the best available action, not the best logit (2 is unavailable, 3 wins; with 3
  // masked too, 1).
  const uint8_t av13[4] = {1, 1, 0, 0};
  EXPECT_EQ(maskedArgmaxAction(z, av, 4), 3);
  EXPECT_EQ(maskedArgmaxAction(z, av13, 4), 1);
  // A dead agent: only its no-op.
  const uint8_t dead[4] = {1, 0, 0, 0};
  EXPECT_EQ(maskedSampleAction(z, dead, 4, 0.999), 0);
  EXPECT_EQ(maskedArgmaxAction(z, dead, 4), 0);
  EXPECT_EQ(maskedLogProb(z, dead, 4, 0), 0.0);
}

TEST(MaskedPolicy, LossIsTheLossOverTheAvailableActionsAlone) {
  // Two available actions of four, logits 0 on them: π = 0.5 each, H = log 2, ratio 1, A = 1.
  const double z[4] = {0, 5, 0, -3};
  const uint8_t av[4] = {1, 0, 1, 0};
  const int32_t a = 2;
  const double old_lp = std::log(0.5), adv = 1;
  double g[4];
  const auto st = policyLoss<double>(1, 4, z, &a, &old_lp, &adv, 0.2, 0.01, g, nullptr, av);
  EXPECT_NEAR(st.policy_loss, -1.0, 1e-12);
  EXPECT_NEAR(st.entropy, std::log(2.0), 1e-12);
  EXPECT_NEAR(g[0], 0.5, 1e-12);
  EXPECT_NEAR(g[2], -0.5, 1e-12);
  EXPECT_EQ(g[1], 0.0);
  EXPECT_EQ(g[3], 0.0);
  // An unavailable action in the batch is an error.
  const int32_t bad = 1;
  EXPECT_THROW(policyLoss<double>(1, 4, z, &bad, &old_lp, &adv, 0.2, 0.01, g, nullptr, av),
               std::invalid_argument);
}

TEST(MaskedPolicy, GradientMatchesFiniteDifferences) {
  for (uint64_t seed : {11u, 12u, 13u}) {
    const MaskedCase c = makeMaskedCase(seed);
    const double clip = 0.1, ent = 0.05;
    std::vector<double> g(size_t(c.N) * c.A);
    lossOf(c, c.logits, clip, ent, &g);
    const double h = 1e-6;
    for (int k = 0; k < c.N * c.A; ++k) {
      std::vector<double> zp = c.logits, zm = c.logits;
      zp[k] += h;
      zm[k] -= h;
      const double fd =
          (lossOf(c, zp, clip, ent, nullptr) - lossOf(c, zm, clip, ent, nullptr)) / (2 * h);
      EXPECT_NEAR(g[k], fd, 1e-7) << "seed " << seed << " k " << k;
      // Unavailable logits and the inactive sample's take no part at all.
      if (!c.avail[k] || !c.active[k / c.A]) {
        EXPECT_EQ(g[k], 0.0) << k;
      }
    }
  }
}

TEST(MaskedPolicy, EntropyGradientMatchesFiniteDifferences) {
  MaskedCase c = makeMaskedCase(21);
  std::fill(c.adv.begin(), c.adv.end(), 0.0);  // only the entropy term
  std::vector<double> g(size_t(c.N) * c.A);
  lossOf(c, c.logits, 0.2, 1.0, &g);
  const double h = 1e-6;
  for (int k = 0; k < c.N * c.A; ++k) {
    std::vector<double> zp = c.logits, zm = c.logits;
    zp[k] += h;
    zm[k] -= h;
    const double fd =
        (lossOf(c, zp, 0.2, 1.0, nullptr) - lossOf(c, zm, 0.2, 1.0, nullptr)) / (2 * h);
    EXPECT_NEAR(g[k], fd, 1e-7) << k;
  }
}

TEST(MaskedPolicy, DeadAgentsStepsCarryNoLoss) {
  // The inactive sample's loss is left out, and the mean is over the active samples: the loss of
  // the batch equals the loss of the batch without that sample.
  const MaskedCase c = makeMaskedCase(31);
  MaskedCase d = c;
  const int dead = 2;
  d.N = c.N - 1;
  auto drop = [&](auto& v, int w) {
    v.erase(v.begin() + size_t(dead) * w, v.begin() + size_t(dead + 1) * w);
  };
  drop(d.logits, c.A);
  drop(d.avail, c.A);
  drop(d.actions, 1);
  drop(d.old_logp, 1);
  drop(d.adv, 1);
  drop(d.active, 1);
  EXPECT_DOUBLE_EQ(lossOf(c, c.logits, 0.2, 0.01, nullptr),
                   lossOf(d, d.logits, 0.2, 0.01, nullptr));
  // Its advantage does not matter.
  MaskedCase e = c;
  e.adv[dead] = 1e6;
  EXPECT_DOUBLE_EQ(lossOf(c, c.logits, 0.2, 0.01, nullptr),
                   lossOf(e, e.logits, 0.2, 0.01, nullptr));

  // The value loss likewise, with its gradient against finite differences.
  const std::vector<double> v = {0.3, -0.1, 5.0, 1.1}, old = {0.25, 0.0, 0.0, 0.9},
                            ret = {1.0, -1.0, -4.0, 0.5};
  const std::vector<uint8_t> act = {1, 1, 0, 1};
  std::vector<double> gv(4);
  const auto vs =
      valueLoss<double>(4, v.data(), old.data(), ret.data(), 0.2, gv.data(), act.data());
  const std::vector<double> v3 = {0.3, -0.1, 1.1}, old3 = {0.25, 0.0, 0.9}, ret3 = {1.0, -1.0, 0.5};
  EXPECT_DOUBLE_EQ(vs.loss,
                   valueLoss<double>(3, v3.data(), old3.data(), ret3.data(), 0.2, nullptr).loss);
  EXPECT_EQ(gv[2], 0.0);
  const double h = 1e-6;
  for (int k = 0; k < 4; ++k) {
    std::vector<double> vp = v, vm = v;
    vp[k] += h;
    vm[k] -= h;
    const double fd =
        (valueLoss<double>(4, vp.data(), old.data(), ret.data(), 0.2, nullptr, act.data()).loss -
         valueLoss<double>(4, vm.data(), old.data(), ret.data(), 0.2, nullptr, act.data()).loss) /
        (2 * h);
    EXPECT_NEAR(gv[k], fd, 1e-7) << k;
  }
}
