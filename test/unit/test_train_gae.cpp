// GAE against a hand-computed example: a success end, a time-limit end treated as terminal, and
// the same time-limit end bootstrapped.
#include <gtest/gtest.h>

#include <vector>

#include "fcmnet/train/gae.h"

using fcmnet::train::computeGae;
using fcmnet::train::GaeParams;

namespace {
// T = 3, E = 2, n = 1, gamma = lambda = 0.5.
// Arena 0: rewards 1 2 3, values 0.5 1 1.5, done at t=1 (success), V(s_T) = 2.
// Arena 1: rewards 0 0 1, values 1 1 1, time-out at t=2 with V(cut-off state) = 4; V(s_T) = 10
//          belongs to the next episode and must not be used.
struct Example {
  // [t][e]
  std::vector<float> rewards{1, 0, 2, 0, 3, 1};
  std::vector<float> values{0.5f, 1, 1, 1, 1.5f, 1};
  std::vector<uint8_t> dones{0, 0, 1, 0, 0, 1};
  std::vector<uint8_t> timeouts{0, 0, 0, 0, 0, 1};
  std::vector<float> terminal{0, 0, 0, 0, 0, 4};
  std::vector<float> last{2, 10};
};
}  // namespace

TEST(Gae, TimeLimitIsTerminalByDefault) {
  Example x;
  std::vector<float> adv(6), ret(6);
  GaeParams p{0.5, 0.5, false};
  computeGae(3, 2, 1, x.rewards.data(), x.values.data(), x.dones.data(), x.timeouts.data(),
             x.terminal.data(), x.last.data(), p, adv.data(), ret.data());
  // Arena 0 by hand: t2: 3 + .5*2 - 1.5 = 2.5; t1 (done): 2 - 1 = 1; t0: 1 + .5*1 - .5 = 1,
  // A0 = 1 + .25*1 = 1.25.
  EXPECT_NEAR(adv[4], 2.5, 1e-6);
  EXPECT_NEAR(adv[2], 1.0, 1e-6);
  EXPECT_NEAR(adv[0], 1.25, 1e-6);
  EXPECT_NEAR(ret[0], 1.75, 1e-6);
  EXPECT_NEAR(ret[2], 2.0, 1e-6);
  EXPECT_NEAR(ret[4], 4.0, 1e-6);
  // Arena 1: t2: 1 - 1 = 0; t1: .5 - 1 = -.5; t0: -.5 + .25*(-.5) = -.625.
  EXPECT_NEAR(adv[5], 0.0, 1e-6);
  EXPECT_NEAR(adv[3], -0.5, 1e-6);
  EXPECT_NEAR(adv[1], -0.625, 1e-6);
  EXPECT_NEAR(ret[1], 0.375, 1e-6);
}

TEST(Gae, BootstrapsThroughTimeouts) {
  Example x;
  std::vector<float> adv(6), ret(6);
  GaeParams p{0.5, 0.5, true};
  computeGae(3, 2, 1, x.rewards.data(), x.values.data(), x.dones.data(), x.timeouts.data(),
             x.terminal.data(), x.last.data(), p, adv.data(), ret.data());
  // Arena 1: t2: 1 + .5*4 - 1 = 2; t1: -.5 + .25*2 = 0; t0: -.5 + .25*0 = -.5.
  EXPECT_NEAR(adv[5], 2.0, 1e-6);
  EXPECT_NEAR(adv[3], 0.0, 1e-6);
  EXPECT_NEAR(adv[1], -0.5, 1e-6);
  // Arena 0 has no time-out: unchanged.
  EXPECT_NEAR(adv[0], 1.25, 1e-6);
  EXPECT_NEAR(adv[2], 1.0, 1e-6);
  // A success end is never bootstrapped, even with a terminal value present.
  x.terminal[2] = 100;
  computeGae(3, 2, 1, x.rewards.data(), x.values.data(), x.dones.data(), x.timeouts.data(),
             x.terminal.data(), x.last.data(), p, adv.data(), ret.data());
  EXPECT_NEAR(adv[2], 1.0, 1e-6);
}

TEST(Gae, RobotsAreIndependentAndInnermost) {
  // n = 2: robot 1 has twice robot 0's rewards and values, so (GAE being linear) twice its
  // advantages; a layout mix-up would break this.
  Example x;
  std::vector<float> r2(12), v2(12), t2(12), l2(4);
  for (int k = 0; k < 6; ++k) {
    r2[2 * k] = x.rewards[k], r2[2 * k + 1] = 2 * x.rewards[k];
    v2[2 * k] = x.values[k], v2[2 * k + 1] = 2 * x.values[k];
    t2[2 * k] = x.terminal[k], t2[2 * k + 1] = 2 * x.terminal[k];
  }
  for (int e = 0; e < 2; ++e) l2[2 * e] = x.last[e], l2[2 * e + 1] = 2 * x.last[e];
  std::vector<float> adv(12), ret(12);
  computeGae(3, 2, 2, r2.data(), v2.data(), x.dones.data(), x.timeouts.data(), t2.data(), l2.data(),
             GaeParams{0.5, 0.5, false}, adv.data(), ret.data());
  const float expected0[6] = {1.25f, -0.625f, 1.0f, -0.5f, 2.5f, 0.0f};
  for (int k = 0; k < 6; ++k) {
    EXPECT_NEAR(adv[2 * k], expected0[k], 1e-6) << k;
    EXPECT_NEAR(adv[2 * k + 1], 2 * expected0[k], 1e-6) << k;
  }
}

TEST(Gae, LambdaOneIsDiscountedReturnMinusValue) {
  // One arena, no done: with lambda = 1, A_t = sum_k gamma^k r_{t+k} + gamma^(T-t) V_T - V_t.
  const int T = 5;
  std::vector<float> r{1, -2, 0.5f, 3, 1}, v{0.1f, 0.2f, -0.3f, 0.4f, 0.5f}, last{2};
  std::vector<uint8_t> d(T, 0);
  std::vector<float> adv(T), ret(T);
  const double g = 0.9;
  computeGae(T, 1, 1, r.data(), v.data(), d.data(), nullptr, nullptr, last.data(),
             GaeParams{g, 1.0, false}, adv.data(), ret.data());
  for (int t = 0; t < T; ++t) {
    double G = 0, disc = 1;
    for (int k = t; k < T; ++k) G += disc * r[k], disc *= g;
    G += disc * last[0];
    EXPECT_NEAR(ret[t], G, 1e-5) << t;
    EXPECT_NEAR(adv[t], G - v[t], 1e-5) << t;
  }
}

TEST(Gae, RejectsMissingArrays) {
  std::vector<float> a(1);
  std::vector<uint8_t> d(1);
  EXPECT_THROW(computeGae(1, 1, 1, a.data(), a.data(), d.data(), nullptr, nullptr, a.data(),
                          GaeParams{0.9, 0.9, true}, a.data(), a.data()),
               std::invalid_argument);
  EXPECT_THROW(computeGae(0, 1, 1, a.data(), a.data(), d.data(), nullptr, nullptr, a.data(),
                          GaeParams{}, a.data(), a.data()),
               std::invalid_argument);
}
