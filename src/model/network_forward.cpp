// Network's forward pass: the matrix products, the stages (the layers over m rows, which
// RobotStep runs one robot at a time) and the batched forward made of them.
#include "fcmnet/core/network.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

#include "lstm_kernels.h"
#include "network_index.h"

namespace fcmnet {

using namespace kernels;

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

// The members defined in this file (Network<T> itself is instantiated in network_layout.cpp).
#define FCMNET_NETWORK_FORWARD(T)                                                                  \
  template void Network<T>::linear(const T*, const StageKernel<T>&, size_t, int, int, int,         \
                                   const T*, int, T*, int, bool) const;                            \
  template void Network<T>::biasLinear(const T*, const StageKernel<T>&, size_t, int, int, int,     \
                                       const T*, int, T*, int, const T*) const;                    \
  template void Network<T>::encode(const T*, const StageKernel<T>&, int, const T*, T*, T*) const;  \
  template void Network<T>::cellBias(const T*, T*) const;                                          \
  template void Network<T>::cellInputs(const T*, const StageKernel<T>&, int, int, int, const T*,   \
                                       const T*, T*, int) const;                                   \
  template void Network<T>::memoryCell(const T*, const StageKernel<T>&, int, T*, int, const T*,    \
                                       const T*, T*, T*, int) const;                               \
  template void Network<T>::channelCell(const T*, const StageKernel<T>&, int, T*, const T*,        \
                                        const T*, bool, T*, T*, T*) const;                         \
  template void Network<T>::codecEncode(const T*, const StageKernel<T>&, int, int, const T*, T*,   \
                                        T*) const;                                                 \
  template void Network<T>::binarizeMessage(const StepKey&, int, int, bool, int, const T*, T*);    \
  template void Network<T>::codecDecode(const T*, const StageKernel<T>&, int, int, const T*, T*,   \
                                        T*) const;                                                 \
  template void Network<T>::applyHead(const T*, const StageKernel<T>&, int, const T*, int, T*)     \
      const;                                                                                       \
  template void Network<T>::forward(const T*, const ForwardArgs<T>&, Workspace<T>&) const;         \
  template void Network<T>::forward(const T*, const ForwardArgs<T>&, Workspace<T>&,                \
                                    const PairRunner&) const;                                      \
  template void Network<T>::forwardImpl(const T*, const ForwardArgs<T>&, Workspace<T>&,            \
                                        const PairRunner*) const;                                  \
  template void Network<T>::cellsForward(const T*, const T*, const ForwardArgs<T>&, Workspace<T>&, \
                                         int, int, T*, T*) const;                                  \
  template void Network<T>::channelsForward(const T*, const T*, const ForwardArgs<T>&,             \
                                            Workspace<T>&, int, int, T*, T*) const;                \
  template void Network<T>::commnetForward(const T*, const T*, Workspace<T>&, int) const;
FCMNET_NETWORK_FORWARD(float)
FCMNET_NETWORK_FORWARD(double)
#undef FCMNET_NETWORK_FORWARD

}  // namespace fcmnet
