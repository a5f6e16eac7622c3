// Network's backward pass: the gradients of a forward on the same workspace, through the head,
// the channels (and their codecs), the self-memory cell, the commnet rounds and the encoder.
#include "fcmnet/core/network.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

#include "lstm_kernels.h"
#include "network_index.h"

namespace fcmnet {

using namespace kernels;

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

// The members defined in this file (Network<T> itself is instantiated in network_layout.cpp).
#define FCMNET_NETWORK_BACKWARD(T)                                                                \
  template void Network<T>::backward(const T*, const BackwardArgs<T>&, Workspace<T>&) const;      \
  template void Network<T>::channelsBackward(const T*, const BackwardArgs<T>&, Workspace<T>&, T*) \
      const;                                                                                      \
  template void Network<T>::commnetBackward(const T*, Workspace<T>&, T*, int) const;
FCMNET_NETWORK_BACKWARD(float)
FCMNET_NETWORK_BACKWARD(double)
#undef FCMNET_NETWORK_BACKWARD

}  // namespace fcmnet
