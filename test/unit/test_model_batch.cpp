// The batched forward/backward: determinism and threading, gradient reduction, chunk plans, bad
// arguments; the config's validation, Fourier features and the initialisation.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <set>
#include <stdexcept>
#include <thread>
#include <type_traits>

#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/core/robot_step.h"
#include "lstm_kernels.h"  // src/model: the model's internal kernels
#include "model_test_util.h"

namespace fcmnet {
namespace {

using test::fillUniform;
using test::perturbedActor;

TEST(NnBatch, DeterministicAndThreaded) {
  ModelConfig c;
  c.order = MessageOrder::kRandom;
  c.loss_prob = 0.1;
  c.bits = 20;
  const NetworkSpec spec = actorSpec(c);
  const int B = 37, n = 5, R = B * n, H = 64, A = 5;
  Parameters<float> params(spec.layout());
  initParameters(spec, params, 9);
  std::vector<float> in(R * spec.in_dim), mh(R * H), mc(R * H), dy(R * A);
  fillUniform(in.data(), in.size(), 1);
  fillUniform(mh.data(), mh.size(), 2, -0.3, 0.3);
  fillUniform(mc.data(), mc.size(), 3, -0.3, 0.3);
  fillUniform(dy.data(), dy.size(), 4);
  std::vector<StepKey> keys(B);
  for (int b = 0; b < B; ++b) keys[b] = {1, uint64_t(b / 4), uint64_t(b)};
  auto run = [&](int threads, std::vector<float>& head, std::vector<float>& grad,
                 std::vector<float>& dmh) {
    BatchRunner<float> runner(spec, B, threads);
    head.assign(R * A, 0.f);
    grad.assign(params.size(), 0.f);
    dmh.assign(R * H, 0.f);
    ForwardArgs<float> fa;
    fa.batch = B;
    fa.input = in.data();
    fa.mem_h = mh.data();
    fa.mem_c = mc.data();
    fa.keys = keys.data();
    fa.stochastic = true;
    fa.apply_loss = true;
    fa.head = head.data();
    runner.forward(params.data(), fa);
    BackwardArgs<float> ba;
    ba.d_head = dy.data();
    ba.grad = grad.data();
    ba.d_mem_h = dmh.data();
    runner.backward(params.data(), ba);
  };
  std::vector<float> h1, g1, d1, h1b, g1b, d1b, h2, g2, d2, h2b, g2b, d2b;
  run(1, h1, g1, d1);
  run(1, h1b, g1b, d1b);
  run(2, h2, g2, d2);
  run(2, h2b, g2b, d2b);
  EXPECT_EQ(h1, h1b);
  EXPECT_EQ(g1, g1b);
  EXPECT_EQ(d1, d1b);
  EXPECT_EQ(h2, h2b);
  EXPECT_EQ(g2, g2b);
  EXPECT_EQ(d2, d2b);
  for (size_t i = 0; i < h1.size(); ++i) EXPECT_NEAR(h1[i], h2[i], 1e-5f);
  double gmax = 0;
  for (float g : g1) gmax = std::max(gmax, double(std::abs(g)));
  for (size_t i = 0; i < g1.size(); ++i) ASSERT_NEAR(g1[i], g2[i], 1e-4 * gmax) << i;
  for (size_t i = 0; i < d1.size(); ++i) ASSERT_NEAR(d1[i], d2[i], 1e-5f) << i;
  for (float v : h1) ASSERT_TRUE(std::isfinite(v));
}

// The threaded backward's gradient reduction (split by parameter range over the runner's
// threads) adds the chunks' gradients to the caller's in chunk order, element by element: the
// chunks recomputed one by one on 1-thread runners and summed so give the same bits. B = 37 at 3
// threads: chunks of 12, 12 and 13 samples; the parameter count is no multiple of the ranges.
TEST(NnBatch, GradientReductionSumsChunksInOrder) {
  ModelConfig c;
  c.order = MessageOrder::kRandom;
  c.loss_prob = 0.1;
  const NetworkSpec spec = actorSpec(c);
  const int B = 37, n = 5, R = B * n, H = 64, A = 5, I = spec.in_dim, threads = 3;
  Parameters<float> params(spec.layout());
  initParameters(spec, params, 5);
  ASSERT_NE(params.size() % 16, 0u);
  std::vector<float> in(R * I), mh(R * H), mc(R * H), dy(R * A), init(params.size());
  fillUniform(in.data(), in.size(), 11);
  fillUniform(mh.data(), mh.size(), 12, -0.3, 0.3);
  fillUniform(mc.data(), mc.size(), 13, -0.3, 0.3);
  fillUniform(dy.data(), dy.size(), 14);
  fillUniform(init.data(), init.size(), 15);  // backward adds to what the caller holds
  std::vector<StepKey> keys(B);
  for (int b = 0; b < B; ++b) keys[b] = {2, uint64_t(b / 3), uint64_t(b)};
  auto pass = [&](BatchRunner<float>& r, int b0, int nb, float* grad) {
    std::vector<float> head(size_t(nb) * n * A);
    ForwardArgs<float> fa;
    fa.batch = nb;
    fa.input = in.data() + size_t(b0) * n * I;
    fa.mem_h = mh.data() + size_t(b0) * n * H;
    fa.mem_c = mc.data() + size_t(b0) * n * H;
    fa.keys = keys.data() + b0;
    fa.apply_loss = true;
    fa.head = head.data();
    r.forward(params.data(), fa);
    BackwardArgs<float> ba;
    ba.d_head = dy.data() + size_t(b0) * n * A;
    ba.grad = grad;
    ba.codec_recon_batch = B;
    r.backward(params.data(), ba);
  };
  std::vector<float> got = init;
  BatchRunner<float> runner(spec, B, threads);
  pass(runner, 0, B, got.data());
  std::vector<float> want = init, chunk(params.size());
  for (int t = 0; t < threads; ++t) {
    const int b0 = B * t / threads, b1 = B * (t + 1) / threads;
    BatchRunner<float> one(spec, b1 - b0, 1);
    std::fill(chunk.begin(), chunk.end(), 0.0f);
    pass(one, b0, b1 - b0, chunk.data());
    for (size_t i = 0; i < want.size(); ++i) want[i] += chunk[i];
  }
  ASSERT_EQ(got.size(), want.size());
  size_t differ = 0;
  for (size_t i = 0; i < got.size(); ++i) differ += std::memcmp(&got[i], &want[i], 4) != 0;
  EXPECT_EQ(differ, 0u) << "of " << got.size() << " gradient entries";
}

// runChunks runs every chunk once, thread t the contiguous chunks [t·C/T, (t+1)·C/T) (C chunks on
// T = min(threads, C) threads), and rethrows a chunk's exception.
TEST(NnBatch, RunChunksRunsEachChunkOnceInContiguousRanges) {
  ModelConfig c;
  const NetworkSpec spec = actorSpec(c);
  for (int threads : {1, 2, 3}) {
    BatchRunner<float> runner(spec, 8, threads);
    for (int chunks : {1, 2, 5, 8, 13}) {
      std::vector<int> runs(chunks, 0);
      std::vector<std::thread::id> who(chunks);
      runner.runChunks(chunks, [&](int k) {
        ++runs[k];
        who[k] = std::this_thread::get_id();
      });
      const int T = std::min(threads, chunks);
      std::set<std::thread::id> ids;
      for (int k = 0; k < chunks; ++k) {
        EXPECT_EQ(runs[k], 1) << threads << " threads, chunk " << k << " of " << chunks;
        ids.insert(who[k]);
      }
      EXPECT_EQ(int(ids.size()), T) << threads << " threads, " << chunks << " chunks";
      for (int t = 0; t < T; ++t) {
        const int k0 = chunks * t / T, k1 = chunks * (t + 1) / T;
        for (int k = k0; k < k1; ++k) EXPECT_EQ(who[k], who[k0]) << "chunk " << k;
      }
      EXPECT_EQ(who[0], std::this_thread::get_id());  // chunk 0 on the calling thread
    }
    EXPECT_THROW(runner.runChunks(4,
                                  [](int k) {
                                    if (k == 3) throw std::runtime_error("chunk 3");
                                  }),
                 std::runtime_error);
  }
}

/// Explicit order / loss-mask overrides (as the CLI and a rollout store them) reproduce the
/// key-derived ones bitwise; a different mask changes the output.
TEST(NnBatch, ExplicitPlanEqualsKeyPlan) {
  ModelConfig c;
  c.order = MessageOrder::kRandom;
  c.loss_prob = 0.3;
  const NetworkSpec spec = actorSpec(c);
  Network<float> net(spec);
  const int B = 6, n = 5, R = B * n;
  Workspace<float> ws(spec, B);
  Parameters<float> params(spec.layout());
  initParameters(spec, params, 4);
  std::vector<float> in(R * 12), h1(R * 5), h2(R * 5), h3(R * 5);
  fillUniform(in.data(), in.size(), 8);
  std::vector<StepKey> keys(B);
  for (int b = 0; b < B; ++b) keys[b] = {3, uint64_t(b), 11};
  ForwardArgs<float> fa;
  fa.batch = B;
  fa.input = in.data();
  fa.keys = keys.data();
  fa.apply_loss = true;
  fa.head = h1.data();
  net.forward(params.data(), fa, ws);
  std::vector<int> order(R);
  std::vector<uint8_t> lost(B * n * n);
  int nlost = 0;
  for (int b = 0; b < B; ++b) {
    std::copy(ws.order(b), ws.order(b) + n, &order[b * n]);
    std::copy(ws.lost(b), ws.lost(b) + n * n, &lost[b * n * n]);
    for (int q = 0; q < n * n; ++q) nlost += ws.lost(b)[q];
  }
  EXPECT_GT(nlost, 0);
  ForwardArgs<float> fb = fa;
  fb.keys = nullptr;
  fb.apply_loss = false;
  fb.order = order.data();
  fb.lost = lost.data();
  fb.head = h2.data();
  net.forward(params.data(), fb, ws);
  EXPECT_EQ(h1, h2);
  for (auto& l : lost) l = 0;
  fb.head = h3.data();
  net.forward(params.data(), fb, ws);
  EXPECT_NE(h1, h3);
}

TEST(NnBatch, RejectsBadArguments) {
  ModelConfig c;
  c.order = MessageOrder::kRandom;
  const NetworkSpec spec = actorSpec(c);
  Network<float> net(spec);
  Workspace<float> ws(spec, 2);
  Parameters<float> params(spec.layout());
  std::vector<float> in(3 * 5 * 12), head(3 * 5 * 5);
  ForwardArgs<float> fa;
  fa.batch = 3;
  fa.input = in.data();
  fa.head = head.data();
  EXPECT_THROW(net.forward(params.data(), fa, ws), std::invalid_argument);  // batch > max
  fa.batch = 1;
  EXPECT_THROW(net.forward(params.data(), fa, ws), std::invalid_argument);  // random order, no keys
  const int bad_order[5] = {0, 1, 1, 3, 4};
  fa.order = bad_order;
  EXPECT_THROW(net.forward(params.data(), fa, ws), std::invalid_argument);
}

TEST(NnConfig, Validate) {
  ModelConfig c;
  EXPECT_NO_THROW(c.validate());
  EXPECT_EQ(c.obsDim(), 12);
  EXPECT_EQ(c.stateDim(), 36);
  auto msg = [](ModelConfig m) {
    try {
      m.validate();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  ModelConfig b = c;  // (unknown words for the enums: NnWeights.EnumWordsRoundTrip)
  b.num_agents = 0;
  EXPECT_NE(msg(b).find("num_agents = 0"), std::string::npos);
  b = c;
  b.loss_prob = 1.0;
  EXPECT_NE(msg(b).find("loss_prob"), std::string::npos);
  b = c;
  b.variant = Variant::kNocomm;
  b.bits = 20;
  EXPECT_NE(msg(b).find("bits"), std::string::npos);
  b = c;
  b.input_fourier = 9;
  EXPECT_NE(msg(b).find("input_fourier = 9: must be in [0, 8]"), std::string::npos);
}

// Fourier input features: sin/cos(2^k·π·o) laid out as documented, their weight starts at zero,
// and at zero the model computes bitwise what the same weights compute without the features (a
// warm start from a model without them starts as that model).
TEST(NnFourier, FeaturesAndZeroWeightsAddNothing) {
  const float in[3] = {0.25f, -0.5f, 1.0f};
  float phi[12];
  kernels::fourierFeatures<float>(1, 3, 2, in, phi);
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 3; ++j) {
      const double a = std::ldexp(M_PI, k) * in[j];
      EXPECT_NEAR(phi[k * 6 + j], std::sin(a), 1e-6) << k << " " << j;
      EXPECT_NEAR(phi[k * 6 + 3 + j], std::cos(a), 1e-6) << k << " " << j;
    }
  ModelConfig raw;
  raw.bits = 20;
  ModelConfig four = raw;
  four.input_fourier = 4;
  const NetworkSpec sf = actorSpec(four);
  EXPECT_EQ(sf.fourierDim(), 2 * 4 * 12);
  Parameters<float> pf(sf.layout());
  initParameters(sf, pf, 3);
  const float* wf = pf.tensor("actor.encoder_fourier.weight");
  EXPECT_TRUE(std::all_of(wf, wf + 128 * 96, [](float v) { return v == 0.f; }));
  const ActorModel a = perturbedActor(raw, 4);
  for (const TensorInfo& t : a.params().tensors())
    std::memcpy(pf.tensor(t.name), a.params().tensor(t.name), t.size * sizeof(float));
  const ActorModel b(four, std::move(pf));
  TeamForward ta(a), tb(b);
  const int n = 5, H = 64, A = 5;
  std::vector<float> obs(n * 12), mh(n * H, 0.f), mc(n * H, 0.f);
  fillUniform(obs.data(), obs.size(), 17);
  std::vector<float> la(n * A), lb(n * A), ha(n * H), hb(n * H), ca(n * H), cb(n * H);
  const StepKey key{1, 2, 3};
  ta.run(obs.data(), mh.data(), mc.data(), key, false, false, la.data(), ha.data(), ca.data());
  tb.run(obs.data(), mh.data(), mc.data(), key, false, false, lb.data(), hb.data(), cb.data());
  EXPECT_EQ(la, lb);
  EXPECT_EQ(ha, hb);
  // and non-zero feature weights change the result
  Parameters<float> pc = b.params();
  float* wc = pc.tensor("actor.encoder_fourier.weight");
  for (int i = 0; i < 128 * 96; ++i) wc[i] = 0.1f * std::sin(0.37f * float(i));
  const ActorModel c(four, std::move(pc));
  TeamForward tc(c);
  std::vector<float> lc(n * A);
  tc.run(obs.data(), mh.data(), mc.data(), key, false, false, lc.data(), ha.data(), ca.data());
  EXPECT_NE(la, lc);
}

TEST(NnInit, ForgetBiasAndOrthogonal) {
  ModelConfig c;
  const NetworkSpec spec = actorSpec(c);
  Parameters<float> p(spec.layout());
  initParameters(spec, p, 3);
  const float* b = p.tensor("actor.channel2.bias_ih");
  for (int j = 0; j < 256; ++j) EXPECT_EQ(b[j], (j >= 64 && j < 128) ? 1.f : 0.f);
  for (int j = 0; j < 256; ++j) EXPECT_EQ(p.tensor("actor.memory.bias_hh")[j], 0.f);
  for (int j = 0; j < 128; ++j) EXPECT_EQ(p.tensor("actor.encoder.bias")[j], 0.f);
  // encoder weight [128][12]: orthonormal columns
  const float* w = p.tensor("actor.encoder.weight");
  for (int a = 0; a < 12; ++a)
    for (int bb = 0; bb < 12; ++bb) {
      double s = 0;
      for (int i = 0; i < 128; ++i) s += double(w[i * 12 + a]) * w[i * 12 + bb];
      EXPECT_NEAR(s, a == bb ? 1.0 : 0.0, 1e-5);
    }
  Parameters<float> q(spec.layout());
  initParameters(spec, q, 3);
  EXPECT_TRUE(std::equal(p.data(), p.data() + p.size(), q.data()));
}

/// The kernel path this test program runs (test_model_*_noavx512: never the AVX-512 one).

}  // namespace
}  // namespace fcmnet

FCMNET_GTEST_MAIN
