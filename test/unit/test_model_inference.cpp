// Per-robot step-wise inference against the batched forward; the information-flow property of the
// channels; determinism and threading of the batched forward/backward.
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

ActorModel makeActor(const ModelConfig& c, uint64_t seed) {
  Parameters<float> p(actorSpec(c).layout());
  initParameters(actorSpec(c), p, seed);
  // larger weights than the init so that every path matters numerically
  for (size_t i = 0; i < p.size(); ++i) p.data()[i] += 0.1f * std::sin(float(i) * 0.37f);
  return ActorModel(c, std::move(p));
}

TEST(NnStepKey, ChainsAndOrders) {
  int chain[5];
  channelChain(0, std::vector<int>{0, 1, 2, 3, 4}, chain);
  EXPECT_EQ(std::vector<int>(chain, chain + 5), (std::vector<int>{1, 2, 3, 4, 0}));
  channelChain(4, std::vector<int>{0, 1, 2, 3, 4}, chain);
  EXPECT_EQ(std::vector<int>(chain, chain + 5), (std::vector<int>{0, 1, 2, 3, 4}));
  channelChain(2, std::vector<int>{3, 2, 0, 4, 1}, chain);
  EXPECT_EQ(std::vector<int>(chain, chain + 5), (std::vector<int>{3, 0, 4, 1, 2}));
  EXPECT_EQ(robotOrder({1, 2, 3}, 5, false), (std::vector<int>{0, 1, 2, 3, 4}));
  std::set<std::vector<int>> seen;
  for (uint64_t s = 0; s < 200; ++s) {
    std::vector<int> o = robotOrder({9, 4, s}, 5, true);
    EXPECT_EQ(o, robotOrder({9, 4, s}, 5, true));  // pure function of the key
    std::vector<int> sorted = o;
    std::sort(sorted.begin(), sorted.end());
    EXPECT_EQ(sorted, (std::vector<int>{0, 1, 2, 3, 4}));
    seen.insert(o);
  }
  EXPECT_GT(seen.size(), 90u);  // 200 draws of 120 permutations
  int lost = 0;
  for (uint64_t s = 0; s < 10000; ++s) lost += messageLost({1, 2, s}, 1, 2, 0.03);
  EXPECT_NEAR(lost / 10000.0, 0.03, 0.006);
  EXPECT_FALSE(messageLost({1, 2, 3}, 1, 2, 0.0));
  EXPECT_NE(binarizeUniform({1, 2, 3}, 0, 1, 0), binarizeUniform({1, 2, 3}, 0, 1, 1));
  EXPECT_EQ(binarize(0.3f, 0.9, false), 1.f);
  EXPECT_EQ(binarize(-0.3f, 0.0, false), -1.f);
  EXPECT_EQ(binarize(0.5f, 0.74, true), 1.f);  // P(+1) = 0.75
  EXPECT_EQ(binarize(0.5f, 0.76, true), -1.f);
}

struct StepCase {
  ModelConfig config;
  bool stochastic = false;
  bool loss = false;
};

/// Runs the team through RobotStep (channels in a scrambled order) and the batched forward.
void compareRobotStep(const StepCase& sc) {
  const ActorModel model = makeActor(sc.config, 5);
  const int n = sc.config.num_agents, H = sc.config.hidden, A = sc.config.num_actions;
  const int D = sc.config.obsDim();
  std::vector<RobotStep> robots;
  for (int i = 0; i < n; ++i) robots.emplace_back(model, i);
  TeamForward team(model);
  std::vector<float> mh(n * H, 0.f), mc(n * H, 0.f);
  int lost_total = 0;
  for (uint64_t step = 0; step < 6; ++step) {
    const StepKey key{42, 7, step};
    std::vector<float> obs(n * D);
    fillUniform(obs.data(), obs.size(), 100 + step);
    for (int i = 0; i < n; ++i) robots[i].begin(obs.data() + i * D, key, sc.stochastic);
    // channels in a scrambled order, each chain position by position
    const int K = model.spec().numChannels();
    for (int kk = 0; kk < K; ++kk) {
      const int k = (kk * 3 + 1) % K;
      WireMessage msg;
      int r = -1;
      for (int i = 0; i < n; ++i)
        if (robots[i].position(k) == 0) r = i;
      ASSERT_GE(r, 0);
      for (int p = 0; p < n; ++p) {
        ASSERT_EQ(robots[r].position(k), p);
        const bool lost = sc.loss && robots[r].incomingLost(k);
        lost_total += lost;
        msg = robots[r].runChannel(k, p == 0 || lost ? nullptr : &msg);
        const int next = robots[r].successor(k);
        if (p < n - 1) {
          ASSERT_GE(next, 0);
          EXPECT_EQ(robots[next].predecessor(k), r);
          EXPECT_FALSE(msg.empty());
          if (sc.config.bits > 0) {
            EXPECT_EQ(msg.bits.size(), size_t((sc.config.bits + 7) / 8));
          }
        } else {
          EXPECT_EQ(next, -1);
          EXPECT_TRUE(msg.empty());
        }
        r = next;
      }
    }
    std::vector<float> logits(n * A), nh(n * H), nc(n * H);
    team.run(obs.data(), mh.data(), mc.data(), key, sc.stochastic, sc.loss, logits.data(),
             nh.data(), nc.data());
    {  // the Eigen-GEMM batched path (no transposed weights) agrees with the small kernel
      Workspace<float> ws(model.spec(), 1);
      std::vector<float> l2(n * A);
      ForwardArgs<float> fa;
      fa.batch = 1;
      fa.input = obs.data();
      fa.mem_h = mh.data();
      fa.mem_c = mc.data();
      fa.keys = &key;
      fa.stochastic = sc.stochastic;
      fa.apply_loss = sc.loss;
      fa.head = l2.data();
      model.network().forward(model.params().data(), fa, ws);
      for (int q = 0; q < n * A; ++q)
        EXPECT_NEAR(l2[q], logits[q], 1e-5f * std::max(1.f, std::abs(logits[q])));
    }
    for (int i = 0; i < n; ++i) {
      const RobotStep::Result res = robots[i].finish(true);
      EXPECT_EQ(res.action, argmaxAction(logits.data() + i * A, A)) << "robot " << i;
      for (int a = 0; a < A; ++a) {
        const float ref = logits[i * A + a];
        EXPECT_NEAR(res.logits[a], ref, 1e-5f * std::max(1.f, std::abs(ref)))
            << "robot " << i << " action " << a << " step " << step;
      }
      for (int j = 0; j < H; ++j) {
        EXPECT_NEAR(robots[i].memoryH()[j], nh[i * H + j], 1e-5f);
        EXPECT_NEAR(robots[i].memoryC()[j], nc[i * H + j], 1e-5f);
      }
    }
    mh = nh;
    mc = nc;
  }
  if (sc.loss) {
    EXPECT_GT(lost_total, 0);
  }
}

ModelConfig stepConfig() {
  ModelConfig c;  // the real sizes: H = 64, n = 5
  return c;
}

TEST(NnRobotStep, FixedOrderEqualsBatched) {
  compareRobotStep({stepConfig()});
}

TEST(NnRobotStep, RandomOrderEqualsBatched) {
  StepCase sc{stepConfig()};
  sc.config.order = MessageOrder::kRandom;
  compareRobotStep(sc);
}

TEST(NnRobotStep, MessageLossEqualsBatched) {
  StepCase sc{stepConfig()};
  sc.config.loss_prob = 0.3;
  sc.config.order = MessageOrder::kRandom;
  sc.loss = true;
  compareRobotStep(sc);
}

TEST(NnRobotStep, BinarizedEqualsBatched) {
  StepCase sc{stepConfig()};
  sc.config.bits = 20;
  compareRobotStep(sc);  // evaluation: sign
  sc.stochastic = true;  // acting: the same noise from the key on both sides
  sc.loss = true;
  sc.config.loss_prob = 0.2;
  compareRobotStep(sc);
}

TEST(NnRobotStep, FourierInputEqualsBatched) {
  StepCase sc{stepConfig()};
  sc.config.input_fourier = 3;
  compareRobotStep(sc);
  sc.config.bits = 20;
  sc.config.binarizer = Binarizer::kStochastic;
  sc.stochastic = true;
  compareRobotStep(sc);
}

TEST(NnRobotStep, Nocomm) {
  compareRobotStep({test::smallConfig(Variant::kNocomm, 4)});
}

/// TeamForward with the cells split over two threads against one thread: bitwise the same.
void compareTwoThreads(const StepCase& sc, double spin_us) {
  const ActorModel model = makeActor(sc.config, 9);
  const int n = sc.config.num_agents, H = sc.config.hidden, A = sc.config.num_actions;
  TeamForward one(model), two(model, 2, spin_us);
  EXPECT_EQ(two.threads(), 2);
  std::vector<float> mh(n * H, 0.f), mc(n * H, 0.f);
  for (uint64_t step = 0; step < 8; ++step) {
    const StepKey key{3, 1, step};
    std::vector<float> obs(n * sc.config.obsDim());
    fillUniform(obs.data(), obs.size(), 200 + step);
    std::vector<float> l1(n * A), h1(n * H), c1(n * H), l2(n * A, NAN), h2(n * H), c2(n * H);
    one.run(obs.data(), mh.data(), mc.data(), key, sc.stochastic, sc.loss, l1.data(), h1.data(),
            c1.data());
    two.run(obs.data(), mh.data(), mc.data(), key, sc.stochastic, sc.loss, l2.data(), h2.data(),
            c2.data());
    ASSERT_EQ(l1, l2) << "logits, step " << step;
    ASSERT_EQ(h1, h2) << "memory h, step " << step;
    ASSERT_EQ(c1, c2) << "memory c, step " << step;
    mh = h1;
    mc = c1;
  }
}

TEST(NnTeamForward, TwoThreadsBitwiseOneThread) {
  compareTwoThreads({stepConfig()}, 200);
  StepCase sc{stepConfig()};
  sc.config.order = MessageOrder::kRandom;
  sc.config.loss_prob = 0.3;
  sc.loss = true;
  compareTwoThreads(sc, 200);
  sc.config.bits = 20;
  sc.stochastic = true;
  compareTwoThreads(sc, 200);
  for (int n : {2, 3, 8}) {
    StepCase m{stepConfig()};
    m.config.num_agents = n;
    compareTwoThreads(m, 200);
  }
  compareTwoThreads({test::smallConfig(Variant::kNocomm, 4)},
                    200);                // not split: runs as one thread
  compareTwoThreads({stepConfig()}, 0);  // the helper sleeps between steps: woken every step
  const ActorModel model = makeActor(stepConfig(), 1);
  EXPECT_THROW(TeamForward(model, 3), std::invalid_argument);
  EXPECT_THROW(TeamForward(model, 0), std::invalid_argument);
  EXPECT_THROW(TeamForward(model, 2, -1.0), std::invalid_argument);
}

TEST(NnRobotStep, RejectsMisuse) {
  const ActorModel model = makeActor(stepConfig(), 1);
  EXPECT_THROW(RobotStep(model, 5), std::invalid_argument);
  RobotStep r(model, 1);
  std::vector<float> obs(12, 0.f);
  r.begin(obs.data(), {1, 1, 1});
  EXPECT_THROW(r.finish(true), std::logic_error);
  WireMessage bad;
  bad.h.assign(3, 0.f);
  bad.c.assign(3, 0.f);
  EXPECT_EQ(r.position(0), 0);  // ch0 = [1,2,3,4,0]
  EXPECT_THROW(r.runChannel(0, &bad), std::invalid_argument);
  EXPECT_THROW(r.runChannel(1, &bad), std::invalid_argument);
  WireMessage nan;
  nan.h.assign(64, NAN);
  nan.c.assign(64, 0.f);
  EXPECT_THROW(r.runChannel(1, &nan), std::invalid_argument);
  r.runChannel(0, nullptr);
  EXPECT_THROW(r.runChannel(0, nullptr), std::logic_error);
  EXPECT_THROW(r.position(7), std::invalid_argument);
}

/// Changing robot j's observation changes robot k's channel-c output iff j precedes k in chain c
/// (or j == k); the self-memory output iff j == k.
void checkInformationFlow(bool random) {
  ModelConfig c = test::smallConfig(Variant::kFcmnet, 5);
  c.order = random ? MessageOrder::kRandom : MessageOrder::kFixed;
  const NetworkSpec spec = actorSpec(c);
  Network<double> net(spec);
  Workspace<double> ws(spec, 1);
  Parameters<double> params(net.layout());
  fillUniform(params.data(), params.size(), 3, -0.7, 0.7);
  const int n = 5, D = spec.in_dim, H = spec.hidden, F = spec.headIn();
  std::vector<double> obs(n * D), head(n * spec.out);
  fillUniform(obs.data(), obs.size(), 4);
  ForwardArgs<double> a;
  a.batch = 1;
  a.input = obs.data();
  const StepKey key{5, 6, 7};
  a.keys = &key;
  a.head = head.data();
  net.forward(params.data(), a, ws);
  const std::vector<double> base(ws.headInput(), ws.headInput() + n * F);
  std::vector<int> chains(n * n);
  for (int k = 0; k < n; ++k) std::copy(ws.chain(0, k), ws.chain(0, k) + n, &chains[k * n]);
  if (random) {
    EXPECT_NE(std::vector<int>(ws.order(0), ws.order(0) + n), robotOrder(key, n, false));
  }
  for (int j = 0; j < n; ++j) {
    std::vector<double> o2 = obs;
    for (int d = 0; d < D; ++d) o2[j * D + d] += 0.5;
    a.input = o2.data();
    net.forward(params.data(), a, ws);
    for (int k = 0; k < n; ++k) {
      for (int ch = 0; ch <= n; ++ch) {  // ch == n: the self-memory block
        double diff = 0;
        for (int h = 0; h < H; ++h)
          diff = std::max(diff,
                          std::abs(ws.headInput()[k * F + ch * H + h] - base[k * F + ch * H + h]));
        bool expect;
        if (ch == n) {
          expect = j == k;
        } else {
          const int* chain = &chains[ch * n];
          const int pj = int(std::find(chain, chain + n, j) - chain);
          const int pk = int(std::find(chain, chain + n, k) - chain);
          expect = pj <= pk;
        }
        if (expect)
          EXPECT_GT(diff, 1e-9) << "robot " << j << " should reach robot " << k << " on ch " << ch;
        else
          EXPECT_EQ(diff, 0.0) << "robot " << j << " must not reach robot " << k << " on ch " << ch;
      }
    }
  }
}

TEST(NnInformationFlow, FixedOrder) {
  checkInformationFlow(false);
}
TEST(NnInformationFlow, RandomOrder) {
  checkInformationFlow(true);
}

/// Same inputs -> bitwise same outputs and gradients; a fixed thread count is deterministic and
/// splitting over threads matches one thread closely.
/// Bit dropout at probability 1 from bit K computes what the model cut to its first K bits
/// computes (keepMessageBits, `fcmnet export --keep-bits`); at 0.5 it differs from both.
TEST(NnBitDropout, ProbabilityOneIsTheCutModel) {
  ModelConfig c;
  c.bits = 12;
  const int keep = 5, n = c.num_agents, H = c.hidden, A = c.num_actions;
  const ActorModel full = makeActor(c, 31);
  ModelConfig ck = c;
  ck.bits = keep;
  const Parameters<float> cut = keepMessageBits(c, full.params(), keep);
  EXPECT_EQ(cut.size(), Parameters<float>(actorSpec(ck).layout()).size());
  EXPECT_THROW(keepMessageBits(c, full.params(), 13), std::invalid_argument);
  EXPECT_THROW(keepMessageBits(c, full.params(), 0), std::invalid_argument);
  for (const int B : {6, 40}) {  // 30 rows: Eigen's products; 200 rows: the large-batch kernel
    const int R = B * n;
    std::vector<float> in(size_t(R) * c.obsDim()), mh(size_t(R) * H), mc(size_t(R) * H);
    fillUniform(in.data(), in.size(), 41);
    fillUniform(mh.data(), mh.size(), 42, -0.3, 0.3);
    fillUniform(mc.data(), mc.size(), 43, -0.3, 0.3);
    std::vector<StepKey> keys(B);
    for (int b = 0; b < B; ++b) keys[b] = {4, uint64_t(b), uint64_t(3 * b)};
    auto run = [&](const ModelConfig& cfg, const Parameters<float>& p, double prob) {
      const NetworkSpec spec = actorSpec(cfg);
      Network<float> net(spec);
      Workspace<float> ws(spec, B);
      std::vector<float> head(size_t(R) * A), nh(size_t(R) * H);
      ForwardArgs<float> fa;
      fa.batch = B;
      fa.input = in.data();
      fa.mem_h = mh.data();
      fa.mem_c = mc.data();
      fa.keys = keys.data();
      fa.bit_drop_from = keep;
      fa.bit_drop_prob = prob;
      fa.head = head.data();
      fa.new_mem_h = nh.data();
      net.forward(p.data(), fa, ws);
      head.insert(head.end(), nh.begin(), nh.end());
      return head;
    };
    const std::vector<float> cut_out = run(ck, cut, 0.0), drop1 = run(c, full.params(), 1.0),
                             drop_half = run(c, full.params(), 0.5),
                             none = run(c, full.params(), 0);
    double worst = 0, d_half = 0, d_none = 0;
    for (size_t i = 0; i < cut_out.size(); ++i) {
      worst = std::max(worst, test::relErr(cut_out[i], drop1[i], 1e-3));
      d_half = std::max(d_half, double(std::abs(drop_half[i] - drop1[i])));
      d_none = std::max(d_none, double(std::abs(none[i] - drop1[i])));
    }
    EXPECT_LT(worst, 1e-5) << "B=" << B << ": dropout 1 vs the cut model";
    EXPECT_GT(d_half, 1e-3) << "B=" << B << ": dropout 0.5 should differ from 1";
    EXPECT_GT(d_none, 1e-3) << "B=" << B << ": no dropout should differ from dropout 1";
  }
}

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
  const ActorModel a = makeActor(raw, 4);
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
TEST(NnKernels, IsaPath) {
  std::printf("kernels: %s\n", kernels::kKernelIsa);
#if defined(FCMNET_EXPECT_NO_AVX512)
  EXPECT_STRNE(kernels::kKernelIsa, "avx512");
#endif
}

/// gemmSmallT (the float SIMD kernel of this build, the generic one for double) against a double
/// reference for every row count of a block, narrow and partial panels, padded leading
/// dimensions (nothing written past a row's n columns), bias and accumulation; with `invariant`
/// every row is bitwise the row computed alone, and `reverse` never changes a bit.
template <typename T>
void checkSmallKernel() {
  const int ns[] = {1, 5, 8, 13, 32, 40, 81};
  const int ks[] = {1, 3, 64, 67};
  for (int n : ns)
    for (int k : ks) {
      const int mmax = 19, lda = k + 3, ldc = n + 5;
      std::vector<T> A(size_t(mmax) * lda), W(size_t(n) * k), Wp(W.size()), bias(n), C0(n);
      fillUniform(A.data(), A.size(), 31 + n + k);
      fillUniform(W.data(), W.size(), 32 + n * k);
      fillUniform(bias.data(), bias.size(), 33 + n);
      fillUniform(C0.data(), C0.size(), 34 + k);
      kernels::packWeights<T>(W.data(), n, k, Wp.data());
      for (int mode = 0; mode < 3; ++mode) {  // 0: C = A·W^T, 1: C += A·W^T, 2: C = b + A·W^T
        const bool acc = mode == 1;
        const T* b = mode == 2 ? bias.data() : nullptr;
        for (int inv = 0; inv < 2; ++inv) {
          // every row computed alone (the invariant reference)
          std::vector<T> single(size_t(mmax) * n);
          for (int r = 0; r < mmax; ++r) {
            std::vector<T> c(C0);
            kernels::gemmSmallT<T>(1, n, k, A.data() + size_t(r) * lda, lda, Wp.data(), c.data(), n,
                                   acc, false, inv == 1, b);
            std::copy(c.begin(), c.end(), single.begin() + size_t(r) * n);
          }
          for (int m : {1, 2, 3, 4, 5, 7, 8, 9, 16, 19})
            for (int rev = 0; rev < 2; ++rev) {
              const T sentinel = T(12345);
              std::vector<T> C(size_t(m) * ldc, sentinel);
              for (int r = 0; r < m; ++r)
                std::copy(C0.begin(), C0.end(), C.begin() + size_t(r) * ldc);
              kernels::gemmSmallT<T>(m, n, k, A.data(), lda, Wp.data(), C.data(), ldc, acc,
                                     rev == 1, inv == 1, b);
              for (int r = 0; r < m; ++r) {
                for (int j = 0; j < n; ++j) {
                  double ref = acc ? double(C0[j]) : (b ? double(b[j]) : 0.0), mag = 1.0;
                  for (int q = 0; q < k; ++q) {
                    ref += double(A[size_t(r) * lda + q]) * double(W[size_t(j) * k + q]);
                    mag += std::abs(double(A[size_t(r) * lda + q]) * double(W[size_t(j) * k + q]));
                  }
                  const T got = C[size_t(r) * ldc + j];
                  ASSERT_NEAR(double(got), ref, 1e-5 * mag)
                      << "n " << n << " k " << k << " m " << m << " row " << r << " mode " << mode;
                  if (inv == 1) {
                    ASSERT_EQ(got, single[size_t(r) * n + j])
                        << "invariant: n " << n << " k " << k << " m " << m << " row " << r;
                  }
                }
                for (int j = n; j < ldc; ++j)
                  ASSERT_EQ(C[size_t(r) * ldc + j], sentinel) << "written past n: n " << n;
              }
              if (rev == 1) continue;
              std::vector<T> Cr(size_t(m) * ldc, sentinel);
              for (int r = 0; r < m; ++r)
                std::copy(C0.begin(), C0.end(), Cr.begin() + size_t(r) * ldc);
              kernels::gemmSmallT<T>(m, n, k, A.data(), lda, Wp.data(), Cr.data(), ldc, acc, true,
                                     inv == 1, b);
              ASSERT_EQ(Cr, C) << "reverse changed the result: n " << n << " k " << k;
            }
        }
      }
    }
}

TEST(NnKernels, SmallKernelMatchesReferenceAndIsBatchInvariant) {
  checkSmallKernel<float>();
  checkSmallKernel<double>();
}

/// gemmTN (G += D^T·X, the weight gradients) against a double reference for every row count of a
/// register block, full and masked column blocks, depths across the kernel's k chunks and padded
/// leading dimensions (nothing written past a row's n columns), and narrow products with many
/// rows (which the kernel runs transposed). The float SIMD kernel promises
/// more: every element is one chain of FMAs in k order from G's value, so it equals, bit for bit,
/// that chain written out with std::fma.
template <typename T>
void checkTNKernel() {
  const bool fmaChain =
      std::is_same_v<T, float> && std::strcmp(kernels::kKernelIsa, "generic") != 0;
  for (int n : {1, 5, 8, 16, 17, 24, 47, 48, 49, 97})
    for (int k : {1, 7, 255, 256, 257, 600})
      for (int m : {1, 3, 4, 5, 7, 8, 9, 17, 33, 40}) {  // 33, 40: the transposed narrow case
        const int ldd = m + 3, ldx = n + 5, ldg = n + 2;
        const T sentinel = T(12345);
        std::vector<T> D(size_t(k) * ldd), X(size_t(k) * ldx), G0(size_t(m) * ldg, sentinel);
        fillUniform(D.data(), D.size(), 51 + m + k);
        fillUniform(X.data(), X.size(), 52 + n * k);
        for (int r = 0; r < m; ++r) fillUniform(G0.data() + size_t(r) * ldg, n, 53 + r + n);
        std::vector<T> G(G0);
        kernels::gemmTN<T>(m, n, k, D.data(), ldd, X.data(), ldx, G.data(), ldg);
        for (int r = 0; r < m; ++r) {
          for (int j = 0; j < n; ++j) {
            double ref = double(G0[size_t(r) * ldg + j]), mag = 1.0;
            T chain = G0[size_t(r) * ldg + j];
            for (int q = 0; q < k; ++q) {
              const T d = D[size_t(q) * ldd + r], x = X[size_t(q) * ldx + j];
              ref += double(d) * double(x);
              mag += std::abs(double(d) * double(x));
              chain = std::fma(d, x, chain);
            }
            const T got = G[size_t(r) * ldg + j];
            ASSERT_NEAR(double(got), ref, 1e-5 * mag) << "n " << n << " k " << k << " m " << m;
            if (fmaChain) {
              ASSERT_EQ(got, chain) << "not the k-ordered FMA chain: n " << n << " k " << k << " m "
                                    << m << " row " << r << " col " << j;
            }
          }
          for (int j = n; j < ldg; ++j)
            ASSERT_EQ(G[size_t(r) * ldg + j], sentinel) << "written past n: n " << n << " m " << m;
        }
      }
}

TEST(NnKernels, WeightGradientKernelMatchesReference) {
  checkTNKernel<float>();
  checkTNKernel<double>();
}

/// The fused float row kernels (H a multiple of 8 on AVX2, 16 on AVX-512; other H the array
/// expressions) against the double row kernels.
TEST(NnKernels, FusedLstmRowsMatchDouble) {
  for (int H : {8, 12, 16, 24, 64}) {
    for (int variant = 0; variant < 2; ++variant) {  // 0: with hh, cin, dh2, dc; 1: without
      const bool full = variant == 0;
      std::vector<double> a(4 * H), hh(4 * H), cin(H), dh1(H), dh2(H), dc(H);
      fillUniform(a.data(), a.size(), 41 + H, -3, 3);
      fillUniform(hh.data(), hh.size(), 42 + H, -1, 1);
      fillUniform(cin.data(), cin.size(), 43 + H, -2, 2);
      fillUniform(dh1.data(), dh1.size(), 44 + H);
      fillUniform(dh2.data(), dh2.size(), 45 + H);
      fillUniform(dc.data(), dc.size(), 46 + H);
      auto cv = [](const std::vector<double>& v) { return std::vector<float>(v.begin(), v.end()); };
      std::vector<double> ad(a), cd(H), hd(H), dgd(4 * H), dcind(H), sd(2 * H);
      kernels::lstmRow<double>(ad.data(), full ? hh.data() : nullptr, full ? cin.data() : nullptr,
                               cd.data(), hd.data(), H);
      std::vector<float> af = cv(a), hhf = cv(hh), cinf = cv(cin), cf(H), hf(H);
      kernels::lstmRow<float>(af.data(), full ? hhf.data() : nullptr, full ? cinf.data() : nullptr,
                              cf.data(), hf.data(), H);
      for (int j = 0; j < 4 * H; ++j) ASSERT_NEAR(af[j], ad[j], 2e-6) << "H " << H;
      for (int j = 0; j < H; ++j) {
        ASSERT_NEAR(cf[j], cd[j], 4e-6) << "H " << H;
        ASSERT_NEAR(hf[j], hd[j], 4e-6) << "H " << H;
      }
      // backward from the float activations (the same in both precisions up to rounding)
      kernels::lstmBackRow<double>(ad.data(), full ? cin.data() : nullptr, cd.data(), dh1.data(),
                                   full ? dh2.data() : nullptr, full ? dc.data() : nullptr,
                                   dgd.data(), dcind.data(), sd.data(), H);
      const std::vector<float> dh1f = cv(dh1), dh2f = cv(dh2), dcf = cv(dc);
      std::vector<float> dg(4 * H), dg2(4 * H), colsum(4 * H, 0.5f), dcin(H), sf(2 * H);
      kernels::lstmBackRow2<float>(af.data(), full ? cinf.data() : nullptr, cf.data(), dh1f.data(),
                                   full ? dh2f.data() : nullptr, full ? dcf.data() : nullptr,
                                   dg.data(), dg2.data(), colsum.data(), dcin.data(), sf.data(), H);
      for (int j = 0; j < 4 * H; ++j) {
        ASSERT_NEAR(dg[j], dgd[j], 2e-5) << "H " << H << " gate value " << j;
        ASSERT_EQ(dg2[j], dg[j]);
        ASSERT_EQ(colsum[j], 0.5f + dg[j]);
      }
      for (int j = 0; j < H; ++j) ASSERT_NEAR(dcin[j], dcind[j], 2e-5) << "H " << H;
    }
  }
}

}  // namespace
}  // namespace fcmnet

FCMNET_GTEST_MAIN
