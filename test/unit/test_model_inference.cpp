// Per-robot step-wise inference against the batched forward; the information-flow property of the
// channels; bit dropout. The batched runs are in test_model_batch.cpp, the kernels in
// test_model_kernels.cpp.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numeric>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <type_traits>

#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/weights_file.h"
#include "lstm_kernels.h"  // src/model: the model's internal kernels
#include "model_test_util.h"

namespace fcmnet {
namespace {

using test::fillUniform;
using test::perturbedActor;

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
void compareRobotStepOf(const ActorModel& model, const StepCase& sc) {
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
    const int stride = std::gcd(3, K) == 1 ? 3 : K - 1;  // coprime to K: every channel once
    for (int kk = 0; kk < K; ++kk) {
      const int k = (kk * stride + 1) % K;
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

void compareRobotStep(const StepCase& sc) {
  compareRobotStepOf(perturbedActor(sc.config, 5), sc);
}

ModelConfig stepConfig() {
  ModelConfig c;  // the real sizes: H = 64, n = 5
  return c;
}

TEST(NnRobotStep, FixedOrderEqualsBatched) {
  compareRobotStep({stepConfig()});
}

// Trained weights (the shipped teams) take every path with weights far from the init's.
TEST(NnRobotStep, ShippedTeamsEqualBatched) {
  for (const char* w :
       {"models/fcmnet_fixed.safetensors", "models/fcmnet_n2_noexpert.safetensors",
        "models/fcmnet_n3_noexpert.safetensors", "models/fcmnet_n8_noexpert.safetensors"}) {
    SCOPED_TRACE(w);
    WeightsFile f = loadWeights(w);
    const StepCase sc{f.config};
    compareRobotStepOf(ActorModel(f.config, std::move(f.actor)), sc);
  }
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
  const ActorModel model = perturbedActor(sc.config, 9);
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
  const ActorModel model = perturbedActor(stepConfig(), 1);
  EXPECT_THROW(TeamForward(model, 3), std::invalid_argument);
  EXPECT_THROW(TeamForward(model, 0), std::invalid_argument);
  EXPECT_THROW(TeamForward(model, 2, -1.0), std::invalid_argument);
}

TEST(NnRobotStep, RejectsMisuse) {
  const ActorModel model = perturbedActor(stepConfig(), 1);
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
  const ActorModel full = perturbedActor(c, 31);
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

}  // namespace
}  // namespace fcmnet

FCMNET_GTEST_MAIN
