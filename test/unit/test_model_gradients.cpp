// Double-precision central finite-difference checks of the hand-written backward passes.
#include <gtest/gtest.h>

#include <functional>

#include "fcmnet/core/network.h"
#include "fcmnet/core/policy.h"
#include "lstm_kernels.h"  // src/model: the model's internal kernels
#include "model_test_util.h"

namespace fcmnet {
namespace {

using test::fillUniform;
using test::relErr;

constexpr double kEps = 1e-5;
constexpr double kTol = 1e-6;

/// Central difference of f at x[i].
double numGrad(const std::function<double()>& f, double* x) {
  const double old = *x;
  *x = old + kEps;
  const double fp = f();
  *x = old - kEps;
  const double fm = f();
  *x = old;
  return (fp - fm) / (2 * kEps);
}

struct Case {
  ModelConfig config;
  bool critic = false;
  bool random_keys = false;
  bool apply_loss = false;
  bool stochastic = false;
  bool with_memory = true;
  double codec_recon = 0;  ///< BackwardArgs::codec_recon_coef: L gains coef · reconstruction loss
  double codec_noise = 0;  ///< BackwardArgs::codec_noise_coef: L gains coef · bit-noise penalty
  int bit_drop_from = 0;   ///< ForwardArgs::bit_drop_from
  double bit_drop_prob = 0;  ///< ForwardArgs::bit_drop_prob
  bool features = false;     ///< L gains <wf, features> (ForwardArgs::features, d_features)
};

/// Checks d L/d params and d L/d (initial memory) for L = <wy, head> + <wh, h'> + <wc, c'>
/// (+ <wf, features> with cs.features).
void checkNetwork(const Case& cs, int batch = 2) {
  const NetworkSpec spec = cs.critic ? criticSpec(cs.config) : actorSpec(cs.config);
  Network<double> net(spec);
  Workspace<double> ws(spec, batch);
  Parameters<double> params(net.layout());
  fillUniform(params.data(), params.size(), 11, -0.6, 0.6);
  const int n = spec.n, R = batch * n, H = spec.hidden, O = spec.out;
  std::vector<double> in(size_t(R) * spec.in_dim), mh(size_t(R) * H), mc(size_t(R) * H);
  fillUniform(in.data(), in.size(), 12);
  fillUniform(mh.data(), mh.size(), 13, -0.5, 0.5);
  fillUniform(mc.data(), mc.size(), 14, -0.5, 0.5);
  std::vector<double> wy(size_t(R) * O), wh(size_t(R) * H), wc(size_t(R) * H);
  fillUniform(wy.data(), wy.size(), 15);
  fillUniform(wh.data(), wh.size(), 16);
  fillUniform(wc.data(), wc.size(), 17);
  std::vector<StepKey> keys(batch);
  for (int b = 0; b < batch; ++b) keys[b] = {7, uint64_t(100 + b), uint64_t(3 * b + 1)};
  std::vector<double> head(size_t(R) * O), nh(size_t(R) * H), nc(size_t(R) * H);
  const int F = spec.headIn();
  std::vector<double> feat(size_t(R) * F), wf(size_t(R) * F);
  fillUniform(wf.data(), wf.size(), 18);

  ForwardArgs<double> fa;
  fa.batch = batch;
  fa.input = in.data();
  fa.mem_h = cs.with_memory ? mh.data() : nullptr;
  fa.mem_c = cs.with_memory ? mc.data() : nullptr;
  fa.keys = keys.data();
  fa.apply_loss = cs.apply_loss;
  fa.stochastic = cs.stochastic;
  fa.bit_drop_from = cs.bit_drop_from;
  fa.bit_drop_prob = cs.bit_drop_prob;
  fa.head = head.data();
  fa.new_mem_h = nh.data();
  fa.new_mem_c = nc.data();
  if (cs.features) fa.features = feat.data();
  std::vector<double> scratch_grad(params.size());
  auto loss = [&]() {
    net.forward(params.data(), fa, ws);
    double l = 0;
    for (size_t i = 0; i < head.size(); ++i) l += wy[i] * head[i];
    for (size_t i = 0; i < nh.size(); ++i) l += wh[i] * nh[i] + wc[i] * nc[i];
    if (cs.features)
      for (size_t i = 0; i < feat.size(); ++i) l += wf[i] * feat[i];
    if (cs.codec_recon != 0 || cs.codec_noise != 0) {  // the terms' values, as backward reports
      double sum = 0, noise = 0;
      BackwardArgs<double> vb;
      vb.d_head = wy.data();
      vb.grad = scratch_grad.data();
      vb.codec_recon_sum = &sum;
      vb.codec_noise_sum = &noise;
      net.backward(params.data(), vb, ws);
      EXPECT_GT(sum, 0.0);
      EXPECT_GT(noise, 0.0);
      l += cs.codec_recon * sum / batch + cs.codec_noise * noise / batch;
    }
    return l;
  };
  loss();             // the reference forward: records the binarization noise
  if (cs.features) {  // the features are the head's input: head = W·features + b
    const TensorInfo& w = net.layout().find(spec.prefix + ".head.weight");
    const TensorInfo& bias = net.layout().find(spec.prefix + ".head.bias");
    double worst = 0;
    for (int r = 0; r < R; ++r)
      for (int o = 0; o < O; ++o) {
        double y = params.data()[bias.offset + o];
        for (int f = 0; f < F; ++f)
          y += params.data()[w.offset + size_t(o) * F + f] * feat[size_t(r) * F + f];
        worst = std::max(worst, std::abs(y - head[size_t(r) * O + o]));
      }
    EXPECT_LT(worst, 1e-12) << "features are not the head's input";
  }
  if (cs.bit_drop_prob > 0) {  // some bits dropped, none below bit_drop_from
    const int nb = spec.bits;
    int dropped = 0, low = 0;
    for (int b = 0; b < batch; ++b)
      for (int k = 0; k < n; ++k)
        for (int p = 1; p < n; ++p)
          for (int j = 0; j < nb; ++j) {
            const bool d = bitDropUniform(keys[b], k, p, j) < cs.bit_drop_prob;
            dropped += j >= cs.bit_drop_from && d;
            low += j < cs.bit_drop_from && d;
          }
    EXPECT_GT(dropped, 0) << "the bit-dropout case should drop some bits";
    EXPECT_GT(low, 0) << "bits below bit_drop_from would have been dropped too: kept";
  }
  if (cs.apply_loss) {
    int lost = 0;
    for (int b = 0; b < batch; ++b)
      for (int q = 0; q < n * n; ++q) lost += ws.lost(b)[q];
    EXPECT_GT(lost, 0) << "the loss case should drop some messages";
  }
  std::vector<double> grad(params.size(), 0.0), dmh(mh.size()), dmc(mc.size());
  BackwardArgs<double> ba;
  ba.d_head = wy.data();
  ba.d_new_mem_h = wh.data();
  ba.d_new_mem_c = wc.data();
  ba.grad = grad.data();
  ba.d_mem_h = dmh.data();
  ba.d_mem_c = dmc.data();
  ba.codec_recon_coef = cs.codec_recon;
  ba.codec_noise_coef = cs.codec_noise;
  if (cs.features) ba.d_features = wf.data();
  // (loss() above ran a backward of its own for the reconstruction value: forward again, with
  // the same keys and so the same noise, for this backward)
  if (cs.codec_recon != 0 || cs.codec_noise != 0) net.forward(params.data(), fa, ws);
  net.backward(params.data(), ba, ws);
  fa.reuse_noise = true;  // b(x) = x + fixed ε: the straight-through gradient is exact

  double worst = 0;
  std::string worst_name;
  for (const TensorInfo& t : params.tensors()) {
    for (size_t i = 0; i < t.size; ++i) {
      const double g = numGrad(loss, params.data() + t.offset + i);
      const double e = relErr(grad[t.offset + i], g);
      if (e > worst) {
        worst = e;
        worst_name = t.name + "[" + std::to_string(i) + "]";
      }
    }
  }
  EXPECT_LT(worst, kTol) << "worst parameter gradient " << worst_name;
  if (cs.with_memory) {
    double wm = 0;
    for (size_t i = 0; i < mh.size(); ++i) {
      wm = std::max(wm, relErr(dmh[i], numGrad(loss, mh.data() + i)));
      wm = std::max(wm, relErr(dmc[i], numGrad(loss, mc.data() + i)));
    }
    EXPECT_LT(wm, kTol) << "self-memory input gradient";
  }
  // every parameter tensor of the network must receive some gradient (nothing disconnected)
  for (const TensorInfo& t : params.tensors()) {
    // provably unused: W_hh of the memory without initial memory, of channels with n = 1
    if (!cs.with_memory && t.name == spec.prefix + ".memory.weight_hh") continue;
    if (n == 1 && t.name.find(".channel0.weight_hh") != std::string::npos) continue;
    double s = 0;
    for (size_t i = 0; i < t.size; ++i) s += std::abs(grad[t.offset + i]);
    EXPECT_GT(s, 0.0) << t.name << " gets no gradient";
  }
}

TEST(NnGradients, DenseLayer) {
  const int m = 3, k = 4, nout = 5;
  std::vector<double> x(m * k), w(nout * k), b(nout), y(m * nout), wy(m * nout);
  fillUniform(x.data(), x.size(), 1);
  fillUniform(w.data(), w.size(), 2);
  fillUniform(b.data(), b.size(), 3);
  fillUniform(wy.data(), wy.size(), 4);
  auto loss = [&]() {
    kernels::gemmNT<double>(m, nout, k, x.data(), k, w.data(), k, y.data(), nout, false);
    kernels::addBias<double>(m, nout, y.data(), nout, b.data());
    kernels::tanhRows<double>(m, nout, y.data(), nout);
    double l = 0;
    for (size_t i = 0; i < y.size(); ++i) l += wy[i] * y[i];
    return l;
  };
  loss();
  std::vector<double> dpre(m * nout), dw(nout * k, 0.0), db(nout, 0.0), dx(m * k);
  for (size_t i = 0; i < y.size(); ++i) dpre[i] = wy[i] * (1 - y[i] * y[i]);
  kernels::gemmTN<double>(nout, k, m, dpre.data(), nout, x.data(), k, dw.data(), k);
  kernels::addColSum<double>(m, nout, dpre.data(), nout, db.data());
  kernels::gemmNN<double>(m, k, nout, dpre.data(), nout, w.data(), k, dx.data(), k, false);
  for (size_t i = 0; i < w.size(); ++i) EXPECT_LT(relErr(dw[i], numGrad(loss, &w[i])), kTol);
  for (size_t i = 0; i < b.size(); ++i) EXPECT_LT(relErr(db[i], numGrad(loss, &b[i])), kTol);
  for (size_t i = 0; i < x.size(); ++i) EXPECT_LT(relErr(dx[i], numGrad(loss, &x[i])), kTol);
}

TEST(NnGradients, LstmCell) {
  const int H = 5;
  std::vector<double> pre(4 * H), cin(H), a(4 * H), c(H), h(H), wh(H), wc(H);
  fillUniform(pre.data(), pre.size(), 21, -2, 2);
  fillUniform(cin.data(), cin.size(), 22);
  fillUniform(wh.data(), wh.size(), 23);
  fillUniform(wc.data(), wc.size(), 24);
  auto loss = [&]() {
    a = pre;
    kernels::lstmRow<double>(a.data(), nullptr, cin.data(), c.data(), h.data(), H);
    double l = 0;
    for (int j = 0; j < H; ++j) l += wh[j] * h[j] + wc[j] * c[j];
    return l;
  };
  loss();
  std::vector<double> dg(4 * H), dcin(H), scratch(2 * H);
  kernels::lstmBackRow<double>(a.data(), cin.data(), c.data(), wh.data(), nullptr, wc.data(),
                               dg.data(), dcin.data(), scratch.data(), H);
  for (int j = 0; j < 4 * H; ++j) EXPECT_LT(relErr(dg[j], numGrad(loss, &pre[j])), kTol) << j;
  for (int j = 0; j < H; ++j) EXPECT_LT(relErr(dcin[j], numGrad(loss, &cin[j])), kTol) << j;
}

TEST(NnGradients, PolicyLogProbAndEntropy) {
  std::vector<double> z = {0.3, -1.2, 2.0, 0.1, -0.4};
  for (int a = 0; a < 5; ++a) {
    std::vector<double> d(5, 0.0);
    logProbGrad(z.data(), 5, a, 1.0, d.data());
    for (int j = 0; j < 5; ++j)
      EXPECT_LT(relErr(d[j], numGrad([&] { return logProb(z.data(), 5, a); }, &z[j])), kTol);
  }
  std::vector<double> d(5, 0.0);
  entropyGrad(z.data(), 5, 1.0, d.data());
  for (int j = 0; j < 5; ++j)
    EXPECT_LT(relErr(d[j], numGrad([&] { return entropy(z.data(), 5); }, &z[j])), kTol);
  std::vector<double> ls(5);
  logSoftmax(z.data(), 5, ls.data());
  double s = 0;
  for (double v : ls) s += std::exp(v);
  EXPECT_NEAR(s, 1.0, 1e-12);
  EXPECT_EQ(argmaxAction(z.data(), 5), 2);
  EXPECT_EQ(sampleAction(z.data(), 5, 0.0), 0);
  EXPECT_EQ(sampleAction(z.data(), 5, 0.999999), 4);
}

TEST(NnGradients, FcmnetActorFixedOrder) {
  checkNetwork({test::smallConfig()});
}

TEST(NnGradients, FcmnetCritic) {
  Case c{test::smallConfig()};
  c.critic = true;
  checkNetwork(c);
}

TEST(NnGradients, FcmnetZeroInitialMemory) {
  Case c{test::smallConfig()};
  c.with_memory = false;
  checkNetwork(c);
}

TEST(NnGradients, FcmnetRandomOrder) {
  Case c{test::smallConfig(Variant::kFcmnet, 4)};
  c.config.order = MessageOrder::kRandom;
  checkNetwork(c, 3);
}

TEST(NnGradients, FcmnetMessageLoss) {
  Case c{test::smallConfig(Variant::kFcmnet, 4)};
  c.config.loss_prob = 0.3;
  c.apply_loss = true;
  checkNetwork(c, 3);
}

/// Binarized messages (3 bits), sampled, with message loss.
Case binarizedCase() {
  Case c{test::smallConfig()};
  c.config.bits = 3;
  c.stochastic = true;
  c.config.loss_prob = 0.2;
  c.apply_loss = true;
  return c;
}

TEST(NnGradients, FcmnetBinarizedStraightThrough) {
  checkNetwork(binarizedCase(), 3);
}

TEST(NnGradients, FcmnetBinarizedBitDropout) {
  Case c = binarizedCase();
  c.config.bits = 5;
  c.bit_drop_from = 2;
  c.bit_drop_prob = 0.5;
  checkNetwork(c, 3);
}

TEST(NnGradients, FcmnetBinarizedCodecReconstruction) {
  Case c = binarizedCase();
  c.codec_recon = 2.5;
  checkNetwork(c, 3);
}

// The bit-noise penalty (ppo.bit_noise_coef), alone and with the reconstruction term, and with
// dropped bits (which count 0).
TEST(NnGradients, FcmnetBinarizedBitNoise) {
  Case c = binarizedCase();
  c.codec_noise = 3.0;
  checkNetwork(c, 3);
  c.codec_recon = 1.5;
  checkNetwork(c, 3);
  Case d = binarizedCase();
  d.config.bits = 5;
  d.bit_drop_from = 2;
  d.bit_drop_prob = 0.5;
  d.codec_noise = 3.0;
  checkNetwork(d, 3);
}

// The value backward reports for the bit-noise term: with the codec's last encoder layer at zero
// every x is 0 and every bit has variance 1, so each sample's mean is exactly 1; with that layer
// scaled up the bits saturate and the variance goes to 0.
TEST(NnGradients, BitNoiseValueIsTheBitVariance) {
  const ModelConfig cfg = binarizedCase().config;
  const NetworkSpec spec = actorSpec(cfg);
  Network<double> net(spec);
  const int batch = 3, R = batch * spec.n;
  Workspace<double> ws(spec, batch);
  Parameters<double> params(net.layout());
  fillUniform(params.data(), params.size(), 21, -0.6, 0.6);
  std::vector<double> in(size_t(R) * spec.in_dim), head(size_t(R) * spec.out);
  fillUniform(in.data(), in.size(), 22);
  std::vector<StepKey> keys(batch);
  for (int b = 0; b < batch; ++b) keys[b] = {7, uint64_t(100 + b), uint64_t(3 * b + 1)};
  auto noiseSum = [&]() {
    ForwardArgs<double> fa;
    fa.batch = batch;
    fa.input = in.data();
    fa.keys = keys.data();
    fa.stochastic = true;
    fa.head = head.data();
    net.forward(params.data(), fa, ws);
    std::vector<double> dy(head.size(), 0.0), grad(params.size(), 0.0);
    double noise = 0;
    BackwardArgs<double> ba;
    ba.d_head = dy.data();
    ba.grad = grad.data();
    ba.codec_noise_sum = &noise;
    net.backward(params.data(), ba, ws);
    return noise;
  };
  const double base = noiseSum();
  EXPECT_GT(base, 0.0);
  EXPECT_LT(base, batch);
  auto scaleEnc2 = [&](double f) {
    for (int k = 0; k < spec.n; ++k)
      for (const char* w : {".codec.enc2.weight", ".codec.enc2.bias"}) {
        const TensorInfo& t = net.layout().find(spec.prefix + ".channel" + std::to_string(k) + w);
        for (size_t i = 0; i < t.size; ++i) params.data()[t.offset + i] *= f;
      }
  };
  scaleEnc2(1e6);
  EXPECT_LT(noiseSum(), 1e-3 * base) << "saturated bits are not noisy";
  scaleEnc2(0.0);
  EXPECT_NEAR(noiseSum(), double(batch), 1e-12) << "x = 0: every bit has variance 1";
}

// The auxiliary-head path (ppo.goal_aux_coef): features out, their gradient in, through the
// binarized channels and, for the critic, a real-valued network.
TEST(NnGradients, FeaturesGradient) {
  Case c = binarizedCase();
  c.features = true;
  checkNetwork(c, 3);
  Case r{test::smallConfig(Variant::kFcmnet)};
  r.features = true;
  checkNetwork(r);
}

TEST(NnGradients, FourierInputFeatures) {
  Case c = binarizedCase();
  c.config.input_fourier = 2;
  checkNetwork(c, 3);
}

TEST(NnGradients, Nocomm) {
  checkNetwork({test::smallConfig(Variant::kNocomm)});
}

TEST(NnGradients, Commnet) {
  Case c{test::smallConfig(Variant::kCommnet)};
  c.config.commnet_rounds = 2;
  checkNetwork(c);
  c.critic = true;
  checkNetwork(c);
}

TEST(NnGradients, SingleRobot) {
  checkNetwork({test::smallConfig(Variant::kFcmnet, 1)});
}

/// Inputs and output gradients of one forward+backward, in double (converted for float runs).
struct FwdBwdInputs {
  std::vector<double> params, in, mh, mc, dy, dh, dc;
  std::vector<StepKey> keys;
};

/// Parameter and initial-memory gradients of one forward+backward of `spec` in precision T.
template <typename T>
std::vector<T> gradientsIn(const NetworkSpec& spec, int batch, const FwdBwdInputs& x) {
  auto cv = [](const std::vector<double>& v) { return std::vector<T>(v.begin(), v.end()); };
  const std::vector<T> p = cv(x.params), in = cv(x.in), mh = cv(x.mh), mc = cv(x.mc), dy = cv(x.dy),
                       dh = cv(x.dh), dc = cv(x.dc);
  Network<T> net(spec);
  Workspace<T> ws(spec, batch);
  std::vector<T> y(dy.size()), out(p.size() + 2 * mh.size(), T(0));
  ForwardArgs<T> fa;
  fa.batch = batch;
  fa.input = in.data();
  fa.mem_h = mh.data();
  fa.mem_c = mc.data();
  fa.keys = x.keys.data();
  fa.head = y.data();
  net.forward(p.data(), fa, ws);
  BackwardArgs<T> ba;
  ba.d_head = dy.data();
  ba.d_new_mem_h = dh.data();
  ba.d_new_mem_c = dc.data();
  ba.grad = out.data();
  ba.d_mem_h = out.data() + p.size();
  ba.d_mem_c = out.data() + p.size() + mh.size();
  net.backward(p.data(), ba, ws);
  return out;  // [params | d mem_h | d mem_c]
}

/// The float training path has kernels of its own (AVX-512 / AVX2 row kernels for H a multiple of
/// 16 / 8, the small kernel for large batches, a column-major long-depth weight-gradient product):
/// the float backward must match the (finite-difference checked) double backward of the same
/// parameters and inputs.
void checkFloatMatchesDouble(const ModelConfig& config, bool critic) {
  const NetworkSpec spec = critic ? criticSpec(config) : actorSpec(config);
  const int batch = 420;  // R = batch·n >= 1024 rows: the large-batch paths
  const int R = batch * spec.n, H = spec.hidden;
  FwdBwdInputs x;
  Parameters<double> pd(spec.layout());
  fillUniform(pd.data(), pd.size(), 21, -0.3, 0.3);
  x.params.assign(pd.data(), pd.data() + pd.size());
  auto filled = [](size_t size, uint64_t seed, double lo, double hi) {
    std::vector<double> v(size);
    fillUniform(v.data(), size, seed, lo, hi);
    return v;
  };
  x.in = filled(size_t(R) * spec.in_dim, 22, -1, 1);
  x.mh = filled(size_t(R) * H, 23, -0.5, 0.5);
  x.mc = filled(size_t(R) * H, 24, -0.5, 0.5);
  x.dy = filled(size_t(R) * spec.out, 25, -1, 1);
  x.dh = filled(size_t(R) * H, 26, -1, 1);
  x.dc = filled(size_t(R) * H, 27, -1, 1);
  x.keys.resize(batch);
  for (int b = 0; b < batch; ++b) x.keys[b] = {5, uint64_t(b), uint64_t(2 * b)};
  const std::vector<double> gd = gradientsIn<double>(spec, batch, x);
  const std::vector<float> gf = gradientsIn<float>(spec, batch, x);
  // per tensor (and the memory gradients as one): the largest difference relative to the largest
  // gradient
  std::vector<std::pair<std::string, std::pair<size_t, size_t>>> parts;
  for (const TensorInfo& t : pd.tensors()) parts.push_back({t.name, {t.offset, t.size}});
  parts.push_back({"self-memory input gradient", {pd.size(), 2 * x.mh.size()}});
  for (const auto& [name, range] : parts) {
    double scale = 0, diff = 0;
    for (size_t i = range.first; i < range.first + range.second; ++i) {
      scale = std::max(scale, std::abs(gd[i]));
      diff = std::max(diff, std::abs(gd[i] - double(gf[i])));
    }
    EXPECT_GT(scale, 0.0) << name;
    EXPECT_LT(diff, 2e-4 * scale) << name << ": float and double gradients differ";
  }
}

TEST(NnGradients, FloatBackwardMatchesDouble) {
  ModelConfig c = test::smallConfig(Variant::kFcmnet, 3);
  c.hidden = 16;  // a multiple of 16: the AVX-512 (and AVX2) row kernels
  c.actor_embed = 24;
  c.critic_embed = 20;
  checkFloatMatchesDouble(c, false);
  checkFloatMatchesDouble(c, true);
  c.hidden = 24;  // a multiple of 8 only: the AVX2 row kernels, the generic ones on AVX-512
  checkFloatMatchesDouble(c, false);
  c.hidden = 12;  // the generic float path
  checkFloatMatchesDouble(c, false);
  c.variant = Variant::kNocomm;
  c.hidden = 16;
  checkFloatMatchesDouble(c, false);
}

}  // namespace
}  // namespace fcmnet
FCMNET_GTEST_MAIN
