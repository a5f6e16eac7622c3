#include "fcmnet/core/network.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

#include "lstm_kernels.h"
#include "network_index.h"

namespace fcmnet {

using namespace kernels;

int NetworkSpec::headIn() const {
  switch (variant) {
    case Variant::kFcmnet:
      return (n + 1) * hidden;
    case Variant::kNocomm:
      return hidden;
    case Variant::kCommnet:
      return 2 * hidden;
  }
  return hidden;
}

ParameterLayout NetworkSpec::layout() const {
  ParameterLayout l;
  const std::string p = prefix + ".";
  const int G = 4 * hidden;
  auto cellName = [&](int c) {
    return c == memCell() ? p + "memory" : p + "channel" + std::to_string(c);
  };
  l.add(p + "encoder.weight", {embed, in_dim});
  l.add(p + "encoder.bias", {embed});
  if (fourier > 0) l.add(p + "encoder_fourier.weight", {embed, fourierDim()});
  for (int c = 0; c < numCells(); ++c) l.add(cellName(c) + ".weight_ih", {G, embed});
  for (int c = 0; c < numCells(); ++c) l.add(cellName(c) + ".bias_ih", {G});
  for (int c = 0; c < numCells(); ++c) l.add(cellName(c) + ".bias_hh", {G});
  for (int c = 0; c < numCells(); ++c) l.add(cellName(c) + ".weight_hh", {G, hidden});
  if (variant == Variant::kCommnet) {
    for (int r = 0; r < commnet_rounds; ++r) {
      const std::string q = p + "commnet.round" + std::to_string(r);
      l.add(q + ".weight", {hidden, embed + hidden});
      l.add(q + ".bias", {hidden});
    }
  }
  if (bits > 0) {
    for (int k = 0; k < numChannels(); ++k) {
      const std::string q = p + "channel" + std::to_string(k) + ".codec.";
      l.add(q + "enc1.weight", {hidden, 2 * hidden});
      l.add(q + "enc1.bias", {hidden});
      l.add(q + "enc2.weight", {bits, hidden});
      l.add(q + "enc2.bias", {bits});
      l.add(q + "dec1.weight", {hidden, bits});
      l.add(q + "dec1.bias", {hidden});
      l.add(q + "dec2.weight", {2 * hidden, hidden});
      l.add(q + "dec2.bias", {2 * hidden});
    }
  }
  l.add(p + "head.weight", {out, headIn()});
  l.add(p + "head.bias", {out});
  return l;
}

Parameters<float> keepMessageBits(const ModelConfig& config, const Parameters<float>& actor,
                                  int keep) {
  if (config.bits <= 0)
    throw std::invalid_argument(
        "the model has real-valued messages (bits 0); cutting bits "
        "applies to binarized models");
  if (keep < 1 || keep > config.bits)
    throw std::invalid_argument("keep " + std::to_string(keep) + " outside [1, " +
                                std::to_string(config.bits) + "] (the model's bits)");
  ModelConfig c = config;
  c.bits = keep;
  Parameters<float> out(actorSpec(c).layout());
  const int H = config.hidden, B = config.bits;
  const std::string dec1 = ".codec.dec1.weight";
  for (const TensorInfo& t : out.tensors()) {
    const float* src = actor.tensor(t.name);
    float* dst = out.tensor(t.name);
    if (t.name.size() > dec1.size() &&
        t.name.compare(t.name.size() - dec1.size(), dec1.size(), dec1) == 0) {
      for (int r = 0; r < H; ++r)  // [H][bits]: the first `keep` columns of every row
        std::copy(src + size_t(r) * B, src + size_t(r) * B + keep, dst + size_t(r) * keep);
    } else {  // everything else, enc2 ([bits][H], [bits]) included: its first t.size values
      std::copy(src, src + t.size, dst);
    }
  }
  return out;
}

NetworkSpec actorSpec(const ModelConfig& config) {
  config.validate();
  NetworkSpec s;
  s.prefix = "actor";
  s.variant = config.variant;
  s.n = config.num_agents;
  s.in_dim = config.actorInDim();
  s.embed = config.actor_embed;
  s.hidden = config.hidden;
  s.out = config.num_actions;
  s.bits = s.variant == Variant::kFcmnet ? config.bits : 0;
  s.commnet_rounds = config.commnet_rounds;
  s.random_order = config.randomOrder();
  s.loss_prob = s.variant == Variant::kFcmnet ? config.loss_prob : 0.0;
  s.fourier = config.input_fourier;
  return s;
}

NetworkSpec criticSpec(const ModelConfig& config) {
  NetworkSpec s = actorSpec(config);
  s.prefix = "critic";
  s.in_dim = config.stateDim();
  s.embed = config.critic_embed;
  s.out = 1;
  s.bits = 0;
  s.loss_prob = 0.0;
  s.fourier = 0;
  return s;
}

// ------------------------------------------------------------------------------------------------
// Workspace
// ------------------------------------------------------------------------------------------------

template <typename T>
Workspace<T>::Workspace(const NetworkSpec& spec, int max_batch)
    : spec_(spec), max_batch_(max_batch) {
  if (max_batch < 1) throw std::invalid_argument("Workspace: max_batch must be >= 1");
  const size_t B = max_batch, n = spec.n, R = B * n, H = spec.hidden, E = spec.embed;
  const size_t cells = spec.numCells(), K = spec.numChannels(), F = spec.headIn();
  order_.resize(B * n);
  chain_.resize(B * n * n);
  lost_.resize(B * n * n);
  in_.resize(R * spec.in_dim);
  phi_.resize(R * spec.fourierDim());
  x_.resize(R * E);
  gates_.resize(R * cells * 4 * H);
  mem_h0_.resize(R * H);
  mem_c0_.resize(R * H);
  mem_c1_.resize(R * H);
  head_in_.resize(R * F);
  d_head_in_.resize(R * F);
  dx_.resize(R * E);
  hin_.resize(K * n * B * H);
  cin_.resize(K * n * B * H);
  cout_.resize(K * n * B * H);
  hh_.resize(B * 4 * H);
  dgate_.resize(B * 4 * H);
  dh_.resize(B * H);
  dc_.resize(B * H);
  mem_tmp_.resize(R * 4 * H);
  if (spec.bits > 0) {
    const size_t P = K * n * B;
    msg_.resize(P * 2 * H);
    e1_.resize(P * H);
    e2_.resize(P * spec.bits);
    bits_.resize(P * spec.bits);
    noise_.resize(P * spec.bits);
    dropped_.resize(P * spec.bits);
    d1_.resize(P * H);
    cs_a_.resize(B * 2 * H);
    cs_b_.resize(B * 2 * H);
    cs_c_.resize(B * 2 * H + B * spec.bits);
  }
  if (spec.variant == Variant::kCommnet) {
    cz_.resize(size_t(spec.commnet_rounds) * R * (E + H));
    cout_r_.resize(size_t(spec.commnet_rounds) * R * H);
    cdz_.resize(R * H);
    cdz2_.resize(R * H);
    cdzin_.resize(R * (E + H));
  }
  bias_.resize(cells * 4 * H);
  colsum_.resize(cells * 4 * H);
  row_scratch_.resize(8 * H);
}

// ------------------------------------------------------------------------------------------------
// Network
// ------------------------------------------------------------------------------------------------

template <typename T>
Network<T>::Network(const NetworkSpec& spec) : spec_(spec), layout_(spec.layout()) {
  const std::string p = spec.prefix + ".";
  enc_w_ = layout_.find(p + "encoder.weight").offset;
  enc_b_ = layout_.find(p + "encoder.bias").offset;
  if (spec_.fourier > 0) enc_f_ = layout_.find(p + "encoder_fourier.weight").offset;
  const std::string first = spec.variant == Variant::kFcmnet ? p + "channel0" : p + "memory";
  wih_ = layout_.find(first + ".weight_ih").offset;
  bih_ = layout_.find(first + ".bias_ih").offset;
  bhh_ = layout_.find(first + ".bias_hh").offset;
  whh_ = layout_.find(first + ".weight_hh").offset;
  head_w_ = layout_.find(p + "head.weight").offset;
  head_b_ = layout_.find(p + "head.bias").offset;
  if (spec.variant == Variant::kCommnet) {
    for (int r = 0; r < spec.commnet_rounds; ++r) {
      const std::string q = p + "commnet.round" + std::to_string(r);
      cn_w_.push_back(layout_.find(q + ".weight").offset);
      cn_b_.push_back(layout_.find(q + ".bias").offset);
    }
  }
  if (spec.bits > 0) {
    static const char* names[8] = {"enc1.weight", "enc1.bias", "enc2.weight", "enc2.bias",
                                   "dec1.weight", "dec1.bias", "dec2.weight", "dec2.bias"};
    for (int k = 0; k < spec.numChannels(); ++k)
      for (int j = 0; j < 8; ++j)
        cd_[j].push_back(
            layout_.find(p + "channel" + std::to_string(k) + ".codec." + names[j]).offset);
  }
}

template <typename T>
void Network<T>::linear(const T* params, const StageKernel<T>& kn, size_t off, int m, int n, int k,
                        const T* A, int lda, T* C, int ldc, bool acc) const {
  if (kn.packed)
    gemmSmallT<T>(m, n, k, A, lda, kn.packed + off, C, ldc, acc, kn.reverse, kn.invariant);
  else
    gemmNT<T>(m, n, k, A, lda, params + off, k, C, ldc, acc);
}

template <typename T>
void Network<T>::biasLinear(const T* params, const StageKernel<T>& kn, size_t off, int m, int n,
                            int k, const T* A, int lda, T* C, int ldc, const T* bias) const {
  if (kn.bias_init && kn.packed) {
    gemmSmallT<T>(m, n, k, A, lda, kn.packed + off, C, ldc, false, kn.reverse, kn.invariant, bias);
    return;
  }
  // bias first, then accumulate: Eigen's `C = A·B` would zero C first (one more pass over C)
  setRows<T>(m, n, C, ldc, bias);
  linear(params, kn, off, m, n, k, A, lda, C, ldc, true);
}

template <typename T>
void Network<T>::makePacked(const T* params, T* out) const {
  std::memcpy(out, params, sizeof(T) * layout_.size());
  auto pk = [&](size_t off, int rows, int cols) {
    packWeights<T>(params + off, rows, cols, out + off);
  };
  const int H = spec_.hidden, G = 4 * H, E = spec_.embed, cells = spec_.numCells();
  pk(enc_w_, E, spec_.in_dim);
  if (spec_.fourier > 0) pk(enc_f_, E, spec_.fourierDim());
  pk(wih_, cells * G, E);
  for (int c = 0; c < cells; ++c) pk(whh_ + size_t(c) * G * H, G, H);
  pk(head_w_, spec_.out, spec_.headIn());
  for (size_t r = 0; r < cn_w_.size(); ++r) pk(cn_w_[r], H, E + H);
  for (int k = 0; k < spec_.numChannels() && spec_.bits > 0; ++k) {
    pk(cd_[0][k], H, 2 * H);
    pk(cd_[2][k], spec_.bits, H);
    pk(cd_[4][k], H, spec_.bits);
    pk(cd_[6][k], 2 * H, H);
  }
}

// ------------------------------------------------------------------------------------------------
// Stages (forward() and RobotStep run the layers through these)
// ------------------------------------------------------------------------------------------------

template <typename T>
void Network<T>::encode(const T* params, const StageKernel<T>& kn, int m, const T* in, T* phi,
                        T* x) const {
  const int E = spec_.embed, I = spec_.in_dim;
  biasLinear(params, kn, enc_w_, m, E, I, in, I, x, E, params + enc_b_);
  if (spec_.fourier > 0) {
    const int D = spec_.fourierDim();
    fourierFeatures<T>(m, I, spec_.fourier, in, phi);
    linear(params, kn, enc_f_, m, E, D, phi, D, x, E, true);
  }
  tanhRows<T>(m, E, x, E);
}

template <typename T>
void Network<T>::cellBias(const T* params, T* bias) const {
  const T* bi = params + bih_;
  const T* bh = params + bhh_;
  const int ldg = spec_.numCells() * 4 * spec_.hidden;
  for (int j = 0; j < ldg; ++j) bias[j] = bi[j] + bh[j];
}

template <typename T>
void Network<T>::cellInputs(const T* params, const StageKernel<T>& kn, int m, int c0, int c1,
                            const T* x, const T* bias, T* gates, int ldg) const {
  // their rows of the stacked W_ih (whole 32-column panels when packed: G is a multiple of 32)
  const int G = 4 * spec_.hidden, E = spec_.embed;
  biasLinear(params, kn, wih_ + size_t(c0) * G * E, m, (c1 - c0) * G, E, x, E,
             gates + size_t(c0) * G, ldg, bias + size_t(c0) * G);
}

template <typename T>
void Network<T>::memoryCell(const T* params, const StageKernel<T>& kn, int m, T* a, int lda,
                            const T* h, const T* c, T* cout, T* hout, int ldh) const {
  const int H = spec_.hidden, G = 4 * H;
  if (h) linear(params, kn, whh_ + size_t(spec_.memCell()) * G * H, m, G, H, h, H, a, lda, true);
  for (int r = 0; r < m; ++r)
    lstmRow<T>(a + size_t(r) * lda, nullptr, c ? c + size_t(r) * H : nullptr, cout + size_t(r) * H,
               hout + size_t(r) * ldh, H);
}

template <typename T>
void Network<T>::channelCell(const T* params, const StageKernel<T>& kn, int k, T* a, const T* h,
                             const T* c, bool lost, T* hh, T* cout, T* hout) const {
  const int H = spec_.hidden, G = 4 * H;
  if (h) {
    linear(params, kn, whh_ + size_t(k) * G * H, 1, G, H, h, H, hh, G, false);
    lstmRow<T>(a, hh, c, cout, hout, H);
  } else if (lost) {
    // forward() multiplies the zero state: W_hh·0 is +0 in every gate, and c is 0 (hh's first H
    // zeros serve as that c: lstmRow never writes hh)
    std::fill_n(hh, G, T(0));
    lstmRow<T>(a, hh, hh, cout, hout, H);
  } else {
    lstmRow<T>(a, nullptr, nullptr, cout, hout, H);
  }
}

template <typename T>
void Network<T>::codecEncode(const T* params, const StageKernel<T>& kn, int k, int m, const T* msg,
                             T* e1, T* x) const {
  const int H = spec_.hidden, nb = spec_.bits;
  linear(params, kn, cd_[0][k], m, H, 2 * H, msg, 2 * H, e1, H, false);
  addBias<T>(m, H, e1, H, params + cd_[1][k]);
  tanhRows<T>(m, H, e1, H);
  linear(params, kn, cd_[2][k], m, nb, H, e1, H, x, nb, false);
  addBias<T>(m, nb, x, nb, params + cd_[3][k]);
  tanhRows<T>(m, nb, x, nb);
}

template <typename T>
void Network<T>::binarizeMessage(const StepKey& key, int k, int to, bool stochastic, int bits,
                                 const T* x, T* b) {
  for (int j = 0; j < bits; ++j) {
    const double u = stochastic ? binarizeUniform(key, k, to, j) : 0.0;
    b[j] = binarize<T>(x[j], u, stochastic);
  }
}

template <typename T>
void Network<T>::codecDecode(const T* params, const StageKernel<T>& kn, int k, int m, const T* b,
                             T* d1, T* out) const {
  const int H = spec_.hidden, nb = spec_.bits;
  linear(params, kn, cd_[4][k], m, H, nb, b, nb, d1, H, false);
  addBias<T>(m, H, d1, H, params + cd_[5][k]);
  tanhRows<T>(m, H, d1, H);
  linear(params, kn, cd_[6][k], m, 2 * H, H, d1, H, out, 2 * H, false);
  addBias<T>(m, 2 * H, out, 2 * H, params + cd_[7][k]);
}

template <typename T>
void Network<T>::applyHead(const T* params, const StageKernel<T>& kn, int m, const T* features,
                           int ldf, T* out) const {
  const int O = spec_.out;
  linear(params, kn, head_w_, m, O, spec_.headIn(), features, ldf, out, O, false);
  addBias<T>(m, O, out, O, params + head_b_);
}

// ------------------------------------------------------------------------------------------------
// Batched forward
// ------------------------------------------------------------------------------------------------

template <typename T>
void Network<T>::forward(const T* params, const ForwardArgs<T>& args, Workspace<T>& ws) const {
  forwardImpl(params, args, ws, nullptr);
}

template <typename T>
void Network<T>::forward(const T* params, const ForwardArgs<T>& args, Workspace<T>& ws,
                         const PairRunner& pair) const {
  forwardImpl(params, args, ws, &pair);
}

template <typename T>
void Network<T>::forwardImpl(const T* params, const ForwardArgs<T>& args, Workspace<T>& ws,
                             const PairRunner* pair) const {
  const int B = args.batch, n = spec_.n, H = spec_.hidden, E = spec_.embed, F = spec_.headIn();
  const int cells = spec_.numCells(), G = 4 * H, R = B * n;
  if (B < 1 || B > ws.max_batch_)
    throw std::invalid_argument("Network::forward: batch " + std::to_string(B) + " outside [1, " +
                                std::to_string(ws.max_batch_) + "]");
  if (!args.input || !args.head)
    throw std::invalid_argument("Network::forward: input and head must be given");
  if (ws.spec_.prefix != spec_.prefix || ws.spec_.headIn() != F || ws.spec_.n != n ||
      ws.spec_.bits != spec_.bits || ws.spec_.in_dim != spec_.in_dim || ws.spec_.embed != E ||
      ws.spec_.fourier != spec_.fourier)
    throw std::invalid_argument("Network::forward: workspace built for another network");
  ws.batch_ = B;
  // Large batches in float with AVX-512 run the small kernel as well: it writes its result once
  // and never reads it, which beats Eigen's GEMM (~1.6x at 20480 x 128 -> 1536); the weights are
  // packed into the workspace (~1 ms) unless the caller packed them. So does the AVX2 kernel
  // (`bench_model --kernels`, built with -march=native -mno-avx512f on an AVX-512 Zen 5, 1 thread,
  // minibatch 4096: ~95-105 against Eigen's ~50-70 GFLOP/s at the W_ih, encoder and channel W_hh
  // shapes, 0.62-0.67 of Eigen's time over all the products of a forward+backward; slower only at
  // the critic's one-column head, +1.4 ms of a ~450 ms forward; docs/performance.md, "AVX2
  // kernels").
#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
  const bool large_packed = std::is_same_v<T, float> && R > kSmallBatchRows;
#else
  const bool large_packed = false;
#endif
  const T* tp = (args.packed && (R <= kSmallBatchRows || large_packed)) ? args.packed : nullptr;
  if (!tp && large_packed) {
    if (ws.packed_.size() != layout_.size()) ws.packed_.resize(layout_.size());
    makePacked(params, ws.packed_.data());
    tp = ws.packed_.data();
  }
  // small path: alternate the weight traversal order between calls (same results, better L2 reuse
  // when the weights are a little larger than L2, as the actor's 1.2 MB are)
  ws.flip_ = tp ? !ws.flip_ : false;
  ws.invariant_ = args.packed_batch_invariant;
  // Products that start from the bias instead of adding to bias-filled rows (one pass less over
  // the gates); not with packed_batch_invariant, whose results must equal the small path's.
  ws.bias_init_ = large_packed && !args.packed_batch_invariant;
  ws.has_mem_h_ = args.mem_h != nullptr;
  ws.has_mem_c_ = args.mem_c != nullptr;

  // --- communication plan: order, chains, loss mask ---
  if (spec_.variant == Variant::kFcmnet) {
    const bool need_keys = (spec_.random_order && !args.order) ||
                           (args.apply_loss && spec_.loss_prob > 0 && !args.lost) ||
                           (spec_.bits > 0 && args.stochastic && !args.reuse_noise) ||
                           (spec_.bits > 0 && args.bit_drop_prob > 0 && !args.reuse_noise);
    if (need_keys && !args.keys)
      throw std::invalid_argument("Network::forward: keys needed (random order, loss or bits)");
    const index::Plan plan{n};
    for (int b = 0; b < B; ++b) {
      int* ord = ws.order_.data() + size_t(b) * n;  // [B][n]
      if (args.order) {
        uint64_t seen = 0;  // n <= 64 (ModelConfig::validate)
        for (int i = 0; i < n; ++i) {
          const int r = args.order[size_t(b) * n + i];
          if (r < 0 || r >= n || ((seen >> r) & 1u))
            throw std::invalid_argument("Network::forward: order of sample " + std::to_string(b) +
                                        " is not a permutation of 0.." + std::to_string(n - 1));
          seen |= uint64_t(1) << r;
          ord[i] = r;
        }
      } else {
        robotOrder(args.keys ? args.keys[b] : StepKey{}, n, spec_.random_order, ord);
      }
      for (int k = 0; k < n; ++k) channelChain(k, ord, n, ws.chain_.data() + plan(b, k, 0));
      for (int k = 0; k < n; ++k)
        for (int p = 0; p < n; ++p) {
          uint8_t l = 0;
          if (p > 0) {
            if (args.lost)
              l = args.lost[plan(b, k, p)] ? 1 : 0;
            else if (args.apply_loss && spec_.loss_prob > 0)
              l = messageLost(args.keys[b], k, p, spec_.loss_prob) ? 1 : 0;
          }
          ws.lost_[plan(b, k, p)] = l;
        }
    }
  }

  // --- encoder and W_ih·x of every cell at once ---
  const StageKernel<T> kn = kernelOf(tp, ws);
  std::memcpy(ws.in_.data(), args.input, sizeof(T) * size_t(R) * spec_.in_dim);
  encode(params, kn, R, ws.in_.data(), ws.phi_.data(), ws.x_.data());
  cellBias(params, ws.bias_.data());
  if (pair && tp && spec_.variant == Variant::kFcmnet) {
    const size_t scratch = size_t(B) * G;
    if (ws.hh2_.size() < scratch) ws.hh2_.resize(scratch);
    if (ws.cs_a2_.size() < scratch / 2) ws.cs_a2_.resize(scratch / 2);
    const int mid = (cells + 1) / 2;
    (*pair)([&](int part) {
      if (part == 0)
        cellsForward(params, tp, args, ws, 0, mid, ws.hh_.data(), ws.cs_a_.data());
      else
        cellsForward(params, tp, args, ws, mid, cells, ws.hh2_.data(), ws.cs_a2_.data());
    });
  } else {
    cellsForward(params, tp, args, ws, 0, cells, ws.hh_.data(), ws.cs_a_.data());
  }
  if (spec_.variant == Variant::kCommnet) commnetForward(params, tp, ws, R);

  // --- head ---
  applyHead(params, kn, R, ws.head_in_.data(), F, args.head);
  if (args.features) std::memcpy(args.features, ws.head_in_.data(), sizeof(T) * size_t(R) * F);
  if (args.new_mem_h)
    for (int r = 0; r < R; ++r)
      std::memcpy(args.new_mem_h + size_t(r) * H, ws.head_in_.data() + size_t(r) * F + memOffset(),
                  sizeof(T) * H);
  if (args.new_mem_c) std::memcpy(args.new_mem_c, ws.mem_c1_.data(), sizeof(T) * size_t(R) * H);
}

template <typename T>
void Network<T>::cellsForward(const T* params, const T* tp, const ForwardArgs<T>& args,
                              Workspace<T>& ws, int c0, int c1, T* hh, T* d2) const {
  const int B = ws.batch_, n = spec_.n, H = spec_.hidden, F = spec_.headIn();
  const int cells = spec_.numCells(), G = 4 * H, ldg = cells * G, R = B * n;
  const StageKernel<T> kn = kernelOf(tp, ws);
  // b + W_ih·x of these cells
  cellInputs(params, kn, R, c0, c1, ws.x_.data(), ws.bias_.data(), ws.gates_.data(), ldg);

  // --- self-memory cell (all rows) ---
  if (c1 == cells) {
    if (args.mem_h) std::memcpy(ws.mem_h0_.data(), args.mem_h, sizeof(T) * size_t(R) * H);
    if (args.mem_c) std::memcpy(ws.mem_c0_.data(), args.mem_c, sizeof(T) * size_t(R) * H);
    memoryCell(params, kn, R, ws.gates_.data() + size_t(spec_.memCell()) * G, ldg,
               args.mem_h ? ws.mem_h0_.data() : nullptr, args.mem_c ? ws.mem_c0_.data() : nullptr,
               ws.mem_c1_.data(), ws.head_in_.data() + memOffset(), F);
  }

  if (spec_.variant == Variant::kFcmnet)
    channelsForward(params, tp, args, ws, c0, std::min(c1, n), hh, d2);
}

template <typename T>
void Network<T>::channelsForward(const T* params, const T* tp, const ForwardArgs<T>& args,
                                 Workspace<T>& ws, int k0, int k1, T* hh, T* d2) const {
  const int B = ws.batch_, n = spec_.n, H = spec_.hidden, F = spec_.headIn();
  const int G = 4 * H, ldg = spec_.numCells() * G, nb = spec_.bits;
  const StageKernel<T> kn = kernelOf(tp, ws);
  const index::Plan plan{n};
  const index::Hops hops{n, ws.max_batch_};
  const index::RowBlocks gate{size_t(ldg), size_t(G)}, head{size_t(F), size_t(H)};
  for (int kk = k0; kk < k1; ++kk) {
    const int k = ws.flip_ ? k1 - 1 - (kk - k0) : kk;
    for (int p = 0; p < n; ++p) {
      T* hin = ws.hin_.data() + hops.first(k, p) * H;
      T* cin = ws.cin_.data() + hops.first(k, p) * H;
      T* cout = ws.cout_.data() + hops.first(k, p) * H;
      // channelCell() gathered over the batch: one W_hh·h product for the position, then the
      // cell's row kernel for every sample (a lost message is the zero state in hin/cin)
      if (p > 0) linear(params, kn, whh_ + size_t(k) * G * H, B, G, H, hin, H, hh, G, false);
      for (int b = 0; b < B; ++b) {
        const int row = index::chainRow(plan, ws.chain_.data(), b, k, p);
        lstmRow<T>(ws.gates_.data() + gate(row, k), p > 0 ? hh + size_t(b) * G : nullptr,
                   p > 0 ? cin + size_t(b) * H : nullptr, cout + size_t(b) * H,
                   ws.head_in_.data() + head(row, k), H);
      }
      if (p == n - 1) break;
      T* hnext = ws.hin_.data() + hops.first(k, p + 1) * H;
      T* cnext = ws.cin_.data() + hops.first(k, p + 1) * H;
      if (nb == 0) {
        for (int b = 0; b < B; ++b) {
          const int row = index::chainRow(plan, ws.chain_.data(), b, k, p);
          if (ws.lost_[plan(b, k, p + 1)]) {
            std::fill_n(hnext + size_t(b) * H, H, T(0));
            std::fill_n(cnext + size_t(b) * H, H, T(0));
          } else {
            std::memcpy(hnext + size_t(b) * H, ws.head_in_.data() + head(row, k), sizeof(T) * H);
            std::memcpy(cnext + size_t(b) * H, cout + size_t(b) * H, sizeof(T) * H);
          }
        }
        continue;
      }
      // binarized message: enc1 -> enc2 -> b(x) -> dec1 -> dec2
      const size_t blk = hops.first(k, p);
      T* msg = ws.msg_.data() + blk * 2 * H;
      T* e1 = ws.e1_.data() + blk * H;
      T* e2 = ws.e2_.data() + blk * nb;
      T* bits = ws.bits_.data() + blk * nb;
      T* noise = ws.noise_.data() + blk * nb;
      uint8_t* dropped = ws.dropped_.data() + blk * nb;
      T* d1 = ws.d1_.data() + blk * H;
      for (int b = 0; b < B; ++b) {
        const int row = index::chainRow(plan, ws.chain_.data(), b, k, p);
        std::memcpy(msg + size_t(b) * 2 * H, ws.head_in_.data() + head(row, k), sizeof(T) * H);
        std::memcpy(msg + size_t(b) * 2 * H + H, cout + size_t(b) * H, sizeof(T) * H);
      }
      codecEncode(params, kn, k, B, msg, e1, e2);
      for (int b = 0; b < B; ++b) {
        const size_t q0 = size_t(b) * nb;
        if (args.reuse_noise) {
          for (int j = 0; j < nb; ++j)
            bits[q0 + j] = dropped[q0 + j] ? T(0) : e2[q0 + j] + noise[q0 + j];
          continue;
        }
        binarizeMessage(args.keys ? args.keys[b] : StepKey{}, k, p + 1, args.stochastic, nb,
                        e2 + q0, bits + q0);
        for (int j = 0; j < nb; ++j) {
          const size_t q = q0 + j;
          if (j >= args.bit_drop_from && args.bit_drop_prob > 0 &&
              bitDropUniform(args.keys[b], k, p + 1, j) < args.bit_drop_prob)
            bits[q] = T(0);  // dropped (a kept bit is ±1, never 0)
          dropped[q] = bits[q] == T(0);
          noise[q] = bits[q] - e2[q];
        }
      }
      codecDecode(params, kn, k, B, bits, d1, d2);
      for (int b = 0; b < B; ++b) {
        if (ws.lost_[plan(b, k, p + 1)]) {
          std::fill_n(hnext + size_t(b) * H, H, T(0));
          std::fill_n(cnext + size_t(b) * H, H, T(0));
        } else {
          std::memcpy(hnext + size_t(b) * H, d2 + size_t(b) * 2 * H, sizeof(T) * H);
          std::memcpy(cnext + size_t(b) * H, d2 + size_t(b) * 2 * H + H, sizeof(T) * H);
        }
      }
    }
  }
}

template <typename T>
void Network<T>::commnetForward(const T* params, const T* tp, Workspace<T>& ws, int R) const {
  const int n = spec_.n, H = spec_.hidden, E = spec_.embed, F = spec_.headIn(), Z = E + H;
  const int B = R / n;
  const T inv = n > 1 ? T(1) / T(n - 1) : T(0);
  for (int r = 0; r < spec_.commnet_rounds; ++r) {
    const T* prev =
        r == 0 ? ws.head_in_.data() + memOffset() : ws.cout_r_.data() + size_t(r - 1) * R * H;
    const int ldp = r == 0 ? F : H;
    T* z = ws.cz_.data() + size_t(r) * R * Z;
    for (int b = 0; b < B; ++b) {
      // sum of the team's states, then mean of the others = (sum - own) / (n - 1)
      ArrMap<T> sum(ws.row_scratch_.data(), H);
      sum.setZero();
      for (int i = 0; i < n; ++i) sum += CArrMap<T>(prev + size_t(index::row(n, b, i)) * ldp, H);
      for (int i = 0; i < n; ++i) {
        const int row = index::row(n, b, i);
        std::memcpy(z + size_t(row) * Z, ws.x_.data() + size_t(row) * E, sizeof(T) * E);
        ArrMap<T>(z + size_t(row) * Z + E, H) =
            (sum - CArrMap<T>(prev + size_t(row) * ldp, H)) * inv;
      }
    }
    T* out = ws.cout_r_.data() + size_t(r) * R * H;
    linear(params, kernelOf(tp, ws), cn_w_[r], R, H, Z, z, Z, out, H, false);
    addBias<T>(R, H, out, H, params + cn_b_[r]);
    tanhRows<T>(R, H, out, H);
  }
  const T* last = ws.cout_r_.data() + size_t(spec_.commnet_rounds - 1) * R * H;
  for (int row = 0; row < R; ++row)
    std::memcpy(ws.head_in_.data() + size_t(row) * F, last + size_t(row) * H, sizeof(T) * H);
}

// ------------------------------------------------------------------------------------------------
// Backward
// ------------------------------------------------------------------------------------------------

template <typename T>
void Network<T>::backward(const T* params, const BackwardArgs<T>& args, Workspace<T>& ws) const {
  const int B = ws.batch_, n = spec_.n, H = spec_.hidden, E = spec_.embed, F = spec_.headIn();
  const int G = 4 * H, cells = spec_.numCells(), ldg = cells * G, R = B * n, O = spec_.out;
  if (B < 1) throw std::invalid_argument("Network::backward: no forward on this workspace");
  if (!args.d_head || !args.grad)
    throw std::invalid_argument("Network::backward: d_head and grad must be given");
  T* grad = args.grad;

  // column sums of the gate gradients (the bias gradients), accumulated by the row kernels
  std::fill(ws.colsum_.begin(), ws.colsum_.end(), T(0));

  // --- head ---
  gemmNN<T>(R, F, O, args.d_head, O, params + head_w_, F, ws.d_head_in_.data(), F, false);
  gemmTN<T>(O, F, R, args.d_head, O, ws.head_in_.data(), F, grad + head_w_, F);
  addColSum<T>(R, O, args.d_head, O, grad + head_b_);
  if (args.d_features)
    ArrMap<T>(ws.d_head_in_.data(), size_t(R) * F) += CArrMap<T>(args.d_features, size_t(R) * F);

  if (spec_.variant == Variant::kCommnet) commnetBackward(params, ws, grad, R);
  if (spec_.variant == Variant::kFcmnet) channelsBackward(params, args, ws, grad);

  // --- self-memory cell ---
  {
    const int mo = spec_.memCell() * G, hoff = memOffset();
    const index::RowBlocks gate{size_t(ldg), size_t(G)};
    T* scratch = ws.row_scratch_.data();
    T* dg = scratch + 2 * H;  // [4H]
    for (int r = 0; r < R; ++r) {
      T* a = ws.gates_.data() + gate(r, spec_.memCell());
      lstmBackRow2<T>(a, ws.has_mem_c_ ? ws.mem_c0_.data() + size_t(r) * H : nullptr,
                      ws.mem_c1_.data() + size_t(r) * H,
                      ws.d_head_in_.data() + size_t(r) * F + hoff,
                      args.d_new_mem_h ? args.d_new_mem_h + size_t(r) * H : nullptr,
                      args.d_new_mem_c ? args.d_new_mem_c + size_t(r) * H : nullptr, dg, a,
                      ws.colsum_.data() + mo, args.d_mem_c ? args.d_mem_c + size_t(r) * H : nullptr,
                      scratch, H);
    }
    const T* whh = params + whh_ + size_t(spec_.memCell()) * G * H;
    if (ws.has_mem_h_)
      gemmTN<T>(G, H, R, ws.gates_.data() + mo, ldg, ws.mem_h0_.data(), H,
                grad + whh_ + size_t(spec_.memCell()) * G * H, H);
    if (args.d_mem_h)
      gemmNN<T>(R, H, G, ws.gates_.data() + mo, ldg, whh, H, args.d_mem_h, H, false);
  }

  // --- W_ih of every cell, biases, encoder ---
  gemmTN<T>(ldg, E, R, ws.gates_.data(), ldg, ws.x_.data(), E, grad + wih_, E);
  {
    // d b_hh == d b_ih: the row kernels' column sums, added to both
    for (int j = 0; j < ldg; ++j) {
      grad[bih_ + j] += ws.colsum_[j];
      grad[bhh_ + j] += ws.colsum_[j];
    }
  }
  gemmNN<T>(R, E, ldg, ws.gates_.data(), ldg, params + wih_, E, ws.dx_.data(), E,
            spec_.variant == Variant::kCommnet);
  // encoder: d pre = dx ⊙ (1 - x²)
  for (int r = 0; r < R; ++r) {
    ArrMap<T> d(ws.dx_.data() + size_t(r) * E, E);
    CArrMap<T> x(ws.x_.data() + size_t(r) * E, E);
    d = d * (T(1) - x * x);
  }
  gemmTN<T>(E, spec_.in_dim, R, ws.dx_.data(), E, ws.in_.data(), spec_.in_dim, grad + enc_w_,
            spec_.in_dim);
  addColSum<T>(R, E, ws.dx_.data(), E, grad + enc_b_);
  if (spec_.fourier > 0) {
    const int D = spec_.fourierDim();
    gemmTN<T>(E, D, R, ws.dx_.data(), E, ws.phi_.data(), D, grad + enc_f_, D);
  }
}

template <typename T>
void Network<T>::channelsBackward(const T* params, const BackwardArgs<T>& args, Workspace<T>& ws,
                                  T* grad) const {
  const int B = ws.batch_, n = spec_.n, H = spec_.hidden, F = spec_.headIn();
  const int G = 4 * H, ldg = spec_.numCells() * G, nb = spec_.bits;
  // codec reconstruction term: per message mean over 2H values, per sample mean over its n(n-1)
  // messages, mean over the batch
  const bool recon = nb > 0 && (args.codec_recon_coef != T(0) || args.codec_recon_sum);
  const T per_msg = T(1) / (T(2 * H) * T(n) * T(n - 1));
  const T loss_batch = T(args.codec_recon_batch > 0 ? args.codec_recon_batch : B);
  const T recon_scale = T(2) * args.codec_recon_coef * per_msg / loss_batch;
  if (recon && ws.recon_.size() < size_t(B) * 2 * H) ws.recon_.resize(size_t(B) * 2 * H);
  T recon_sum = 0;
  // bit-noise term: per message mean over nb bits, per sample mean over its n(n-1) messages
  const bool noisy = nb > 0 && (args.codec_noise_coef != T(0) || args.codec_noise_sum);
  const T per_bit = nb > 0 ? T(1) / (T(nb) * T(n) * T(n - 1)) : T(0);
  const T noise_scale = T(2) * args.codec_noise_coef * per_bit / loss_batch;
  T noise_sum = 0;
  const index::Plan plan{n};
  const index::Hops hops{n, ws.max_batch_};
  const index::RowBlocks gate{size_t(ldg), size_t(G)}, head{size_t(F), size_t(H)};
  T* scratch = ws.row_scratch_.data();
  T* dh = ws.dh_.data();
  T* dc = ws.dc_.data();
  for (int k = 0; k < n; ++k) {
    const T* whh = params + whh_ + size_t(k) * G * H;
    T* colsum = ws.colsum_.data() + size_t(k) * G;
    for (int p = n - 1; p >= 0; --p) {
      const bool last = p == n - 1;
      const T* cin = ws.cin_.data() + hops.first(k, p) * H;
      const T* cout = ws.cout_.data() + hops.first(k, p) * H;
      for (int b = 0; b < B; ++b) {
        const int row = index::chainRow(plan, ws.chain_.data(), b, k, p);
        T* a = ws.gates_.data() + gate(row, k);
        T* dg = ws.dgate_.data() + size_t(b) * G;
        lstmBackRow2<T>(a, p > 0 ? cin + size_t(b) * H : nullptr, cout + size_t(b) * H,
                        ws.d_head_in_.data() + head(row, k), last ? nullptr : dh + size_t(b) * H,
                        last ? nullptr : dc + size_t(b) * H, dg, a, colsum,
                        p > 0 ? dc + size_t(b) * H : nullptr, scratch, H);
      }
      if (p == 0) break;
      gemmTN<T>(G, H, B, ws.dgate_.data(), G, ws.hin_.data() + hops.first(k, p) * H, H,
                grad + whh_ + size_t(k) * G * H, H);
      gemmNN<T>(B, H, G, ws.dgate_.data(), G, whh, H, dh, H, false);
      for (int b = 0; b < B; ++b)
        if (ws.lost_[plan(b, k, p)]) {
          std::fill_n(dh + size_t(b) * H, H, T(0));
          std::fill_n(dc + size_t(b) * H, H, T(0));
        }
      if (nb == 0) continue;
      // codec backward for the message from p-1 to p
      const size_t blk = hops.first(k, p - 1);
      const T* msg = ws.msg_.data() + blk * 2 * H;
      const T* e1 = ws.e1_.data() + blk * H;
      const T* e2 = ws.e2_.data() + blk * nb;
      const T* bits = ws.bits_.data() + blk * nb;
      const T* d1 = ws.d1_.data() + blk * H;
      T* dd2 = ws.cs_a_.data();    // [B][2H]
      T* dd1 = ws.cs_b_.data();    // [B][H]
      T* dbits = ws.cs_c_.data();  // [B][nb]
      for (int b = 0; b < B; ++b) {
        std::memcpy(dd2 + size_t(b) * 2 * H, dh + size_t(b) * H, sizeof(T) * H);
        std::memcpy(dd2 + size_t(b) * 2 * H + H, dc + size_t(b) * H, sizeof(T) * H);
      }
      T* diff = ws.recon_.data();  // [B][2H] dec(b(enc(m))) - m
      if (recon) {
        gemmNT<T>(B, 2 * H, H, d1, H, params + cd_[6][k], H, diff, 2 * H, false);
        addBias<T>(B, 2 * H, diff, 2 * H, params + cd_[7][k]);
        for (size_t q = 0; q < size_t(B) * 2 * H; ++q) {
          diff[q] -= msg[q];
          recon_sum += diff[q] * diff[q] * per_msg;
          dd2[q] += recon_scale * diff[q];
        }
      }
      gemmTN<T>(2 * H, H, B, dd2, 2 * H, d1, H, grad + cd_[6][k], H);
      addColSum<T>(B, 2 * H, dd2, 2 * H, grad + cd_[7][k]);
      gemmNN<T>(B, H, 2 * H, dd2, 2 * H, params + cd_[6][k], H, dd1, H, false);
      for (size_t q = 0; q < size_t(B) * H; ++q) dd1[q] *= T(1) - d1[q] * d1[q];
      gemmTN<T>(H, nb, B, dd1, H, bits, nb, grad + cd_[4][k], nb);
      addColSum<T>(B, H, dd1, H, grad + cd_[5][k]);
      gemmNN<T>(B, nb, H, dd1, H, params + cd_[4][k], nb, dbits, nb, false);
      // straight-through: d b / d x = 1; a dropped bit (0) passes nothing. The noise term
      // (1 - x²) adds -2x to d/dx.
      for (size_t q = 0; q < size_t(B) * nb; ++q) {
        if (bits[q] == T(0)) {
          dbits[q] = T(0);
          continue;
        }
        const T var = T(1) - e2[q] * e2[q];
        if (noisy) {
          noise_sum += var * per_bit;
          dbits[q] -= noise_scale * e2[q];
        }
        dbits[q] *= var;
      }
      gemmTN<T>(nb, H, B, dbits, nb, e1, H, grad + cd_[2][k], H);
      addColSum<T>(B, nb, dbits, nb, grad + cd_[3][k]);
      gemmNN<T>(B, H, nb, dbits, nb, params + cd_[2][k], H, dd1, H, false);
      for (size_t q = 0; q < size_t(B) * H; ++q) dd1[q] *= T(1) - e1[q] * e1[q];
      gemmTN<T>(H, 2 * H, B, dd1, H, msg, 2 * H, grad + cd_[0][k], 2 * H);
      addColSum<T>(B, H, dd1, H, grad + cd_[1][k]);
      gemmNN<T>(B, 2 * H, H, dd1, H, params + cd_[0][k], 2 * H, dd2, 2 * H, false);
      if (recon)  // the target m itself: d/dm of (dec - m)²
        for (size_t q = 0; q < size_t(B) * 2 * H; ++q) dd2[q] -= recon_scale * diff[q];
      for (int b = 0; b < B; ++b) {
        std::memcpy(dh + size_t(b) * H, dd2 + size_t(b) * 2 * H, sizeof(T) * H);
        std::memcpy(dc + size_t(b) * H, dd2 + size_t(b) * 2 * H + H, sizeof(T) * H);
      }
    }
  }
  if (recon && args.codec_recon_sum) *args.codec_recon_sum += recon_sum;
  if (noisy && args.codec_noise_sum) *args.codec_noise_sum += noise_sum;
}

template <typename T>
void Network<T>::commnetBackward(const T* params, Workspace<T>& ws, T* grad, int R) const {
  const int n = spec_.n, H = spec_.hidden, E = spec_.embed, F = spec_.headIn(), Z = E + H;
  const int B = R / n;
  const T inv = n > 1 ? T(1) / T(n - 1) : T(0);
  T* dz = ws.cdz_.data();
  T* dzin = ws.cdzin_.data();
  for (int row = 0; row < R; ++row)
    std::memcpy(dz + size_t(row) * H, ws.d_head_in_.data() + size_t(row) * F, sizeof(T) * H);
  std::fill(ws.dx_.begin(), ws.dx_.begin() + size_t(R) * E, T(0));
  for (int r = spec_.commnet_rounds - 1; r >= 0; --r) {
    const T* out = ws.cout_r_.data() + size_t(r) * R * H;
    for (size_t q = 0; q < size_t(R) * H; ++q) dz[q] *= T(1) - out[q] * out[q];
    const T* z = ws.cz_.data() + size_t(r) * R * Z;
    gemmTN<T>(H, Z, R, dz, H, z, Z, grad + cn_w_[r], Z);
    addColSum<T>(R, H, dz, H, grad + cn_b_[r]);
    gemmNN<T>(R, Z, H, dz, H, params + cn_w_[r], Z, dzin, Z, false);
    // dx += dzin[:, :E]; d prev_j = Σ_{i≠j} dcbar_i / (n-1)
    T* dprev = ws.cdz2_.data();
    for (int b = 0; b < B; ++b) {
      ArrMap<T> sum(ws.row_scratch_.data(), H);
      sum.setZero();
      for (int i = 0; i < n; ++i) sum += CArrMap<T>(dzin + size_t(index::row(n, b, i)) * Z + E, H);
      for (int i = 0; i < n; ++i) {
        const int row = index::row(n, b, i);
        ArrMap<T>(ws.dx_.data() + size_t(row) * E, E) += CArrMap<T>(dzin + size_t(row) * Z, E);
        ArrMap<T>(dprev + size_t(row) * H, H) =
            (sum - CArrMap<T>(dzin + size_t(row) * Z + E, H)) * inv;
      }
    }
    std::memcpy(dz, dprev, sizeof(T) * size_t(R) * H);
  }
  // z^0 is the memory output: add into its head-input gradient
  const int hoff = memOffset();
  for (int row = 0; row < R; ++row)
    ArrMap<T>(ws.d_head_in_.data() + size_t(row) * F + hoff, H) +=
        CArrMap<T>(dz + size_t(row) * H, H);
}

template class Workspace<float>;
template class Workspace<double>;
template class Network<float>;
template class Network<double>;

}  // namespace fcmnet
