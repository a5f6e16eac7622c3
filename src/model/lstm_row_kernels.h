#pragma once
/// @file lstm_row_kernels.h
/// Row kernels: biases, column sums, Fourier features, tanh and the LSTM cell forward and
/// backward for one row. Private to fcmnet_model; see lstm_kernels.h.
#include "kernel_base.h"

namespace fcmnet::kernels {

/// db[n] += Σ_rows D[rows][n].
template <typename T>
inline void addColSum(int rows, int n, const T* D, int ldd, T* db) {
  ArrMap<T> acc(db, n);
  for (int r = 0; r < rows; ++r) acc += CArrMap<T>(D + size_t(r) * ldd, n);
}

/// Sets every row to `b`.
template <typename T>
inline void setRows(int rows, int n, T* C, int ldc, const T* b) {
  for (int r = 0; r < rows; ++r) std::copy(b, b + n, C + size_t(r) * ldc);
}

/// Adds a bias to every row.
template <typename T>
inline void addBias(int rows, int n, T* C, int ldc, const T* b) {
  CArrMap<T> bias(b, n);
  for (int r = 0; r < rows; ++r) ArrMap<T>(C + size_t(r) * ldc, n) += bias;
}

/// Fourier input features (ModelConfig::input_fourier = K): row r of `out` [rows][2K·I] holds,
/// for k = 0..K-1, sin(2^k·π·in_rj) for j < I then cos(2^k·π·in_rj) for j < I.
template <typename T>
inline void fourierFeatures(int rows, int I, int K, const T* in, T* out) {
  for (int r = 0; r < rows; ++r) {
    const T* x = in + size_t(r) * I;
    T* o = out + size_t(r) * 2 * K * I;
    for (int k = 0; k < K; ++k, o += 2 * I) {
      const T f = static_cast<T>(std::ldexp(M_PI, k));
      for (int j = 0; j < I; ++j) {
        o[j] = std::sin(f * x[j]);
        o[I + j] = std::cos(f * x[j]);
      }
    }
  }
}

template <typename T>
inline void tanhRows(int rows, int n, T* C, int ldc) {
  for (int r = 0; r < rows; ++r) {
    ArrMap<T> v(C + size_t(r) * ldc, n);
    v = v.tanh();
  }
}

// The fused float row kernels below run on Eigen's packets of the widest ISA compiled for: 16
// floats (AVX-512) or 8 (AVX2 + FMA), for H a multiple of kRowPacket.
#if defined(__AVX512F__)
using RowPacket = Eigen::internal::Packet16f;
constexpr int kRowPacket = 16;
#define FCMNET_ROW_KERNELS 1
#elif defined(__AVX2__) && defined(__FMA__)
using RowPacket = Eigen::internal::Packet8f;
constexpr int kRowPacket = 8;
#define FCMNET_ROW_KERNELS 1
#endif

#if defined(FCMNET_ROW_KERNELS)
/// lstmRow for float, H a multiple of kRowPacket (16 on AVX-512, 8 on AVX2): one pass over the
/// four gates per packet of columns with Eigen's own packet functions (the same logistic and tanh
/// approximations as the array expressions below), instead of six array passes. Both the batched
/// forward and the per-robot step use it, so they still compute the same floats. A team step:
/// ~6 us less (of ~34, AVX-512).
inline void lstmRowF(float* a, const float* hh, const float* cin, float* cout, float* hout, int H) {
  using P = RowPacket;
  const Eigen::internal::scalar_logistic_op<float> sig;
  for (int j = 0; j < H; j += kRowPacket) {
    P pi = Eigen::internal::ploadu<P>(a + j), pf = Eigen::internal::ploadu<P>(a + H + j),
      pg = Eigen::internal::ploadu<P>(a + 2 * H + j),
      po = Eigen::internal::ploadu<P>(a + 3 * H + j);
    if (hh) {
      pi = Eigen::internal::padd(pi, Eigen::internal::ploadu<P>(hh + j));
      pf = Eigen::internal::padd(pf, Eigen::internal::ploadu<P>(hh + H + j));
      pg = Eigen::internal::padd(pg, Eigen::internal::ploadu<P>(hh + 2 * H + j));
      po = Eigen::internal::padd(po, Eigen::internal::ploadu<P>(hh + 3 * H + j));
    }
    pi = sig.packetOp(pi);
    pf = sig.packetOp(pf);
    po = sig.packetOp(po);
    pg = Eigen::internal::ptanh(pg);
    P c = Eigen::internal::pmul(pi, pg);
    if (cin)
      c = Eigen::internal::padd(Eigen::internal::pmul(pf, Eigen::internal::ploadu<P>(cin + j)), c);
    Eigen::internal::pstoreu(a + j, pi);
    Eigen::internal::pstoreu(a + H + j, pf);
    Eigen::internal::pstoreu(a + 2 * H + j, pg);
    Eigen::internal::pstoreu(a + 3 * H + j, po);
    Eigen::internal::pstoreu(cout + j, c);
    Eigen::internal::pstoreu(hout + j, Eigen::internal::pmul(po, Eigen::internal::ptanh(c)));
  }
}
#endif

/// LSTM cell forward for one row. `a` [4H]: pre-activations W_ih·x + b (+ `hh` = W_hh·h when not
/// null) -> activations (σ(i), σ(f), tanh(g), σ(o)) in place. c' = σ(f)⊙cin + σ(i)⊙tanh(g)
/// (cin null = zero state), h' = σ(o)⊙tanh(c').
template <typename T>
inline void lstmRow(T* a, const T* hh, const T* cin, T* cout, T* hout, int H) {
#if defined(FCMNET_ROW_KERNELS)
  if constexpr (std::is_same_v<T, float>) {
    if (H % kRowPacket == 0) {
      lstmRowF(a, hh, cin, cout, hout, H);
      return;
    }
  }
#endif
  ArrMap<T> g(a, 4 * H);
  if (hh) g += CArrMap<T>(hh, 4 * H);
  ArrMap<T> ai(a, H), af(a + H, H), ag(a + 2 * H, H), ao(a + 3 * H, H);
  ai = ai.logistic();
  af = af.logistic();
  ag = ag.tanh();
  ao = ao.logistic();
  ArrMap<T> c(cout, H);
  if (cin)
    c = af * CArrMap<T>(cin, H) + ai * ag;
  else
    c = ai * ag;
  ArrMap<T>(hout, H) = ao * c.tanh();
}

/// LSTM cell backward for one row. `a`: the activations of lstmRow; `cin` (null = 0), `c`: c'.
/// dh = dh1 (+ dh2), dc (null = 0) the gradients w.r.t. h', c'. Writes d(pre-activations) to
/// `dgate` [4H] and, when not null, d(cin) to `dcin` (may alias dc). `scratch` [2H].
template <typename T>
inline void lstmBackRow(const T* a, const T* cin, const T* c, const T* dh1, const T* dh2,
                        const T* dc, T* dgate, T* dcin, T* scratch, int H) {
  CArrMap<T> ai(a, H), af(a + H, H), ag(a + 2 * H, H), ao(a + 3 * H, H);
  ArrMap<T> tc(scratch, H), dct(scratch + H, H);
  tc = CArrMap<T>(c, H).tanh();
  ArrMap<T> dgo(dgate + 3 * H, H);
  if (dh2) {
    // dh = dh1 + dh2, stored in dgo's slot temporarily
    dgo = CArrMap<T>(dh1, H) + CArrMap<T>(dh2, H);
  } else {
    dgo = CArrMap<T>(dh1, H);
  }
  if (dc)
    dct = CArrMap<T>(dc, H) + dgo * ao * (T(1) - tc * tc);
  else
    dct = dgo * ao * (T(1) - tc * tc);
  dgo = dgo * tc * ao * (T(1) - ao);
  ArrMap<T>(dgate, H) = dct * ag * ai * (T(1) - ai);
  if (cin)
    ArrMap<T>(dgate + H, H) = dct * CArrMap<T>(cin, H) * af * (T(1) - af);
  else
    ArrMap<T>(dgate + H, H).setZero();
  ArrMap<T>(dgate + 2 * H, H) = dct * ai * (T(1) - ag * ag);
  if (dcin) ArrMap<T>(dcin, H) = dct * af;
}

#if defined(FCMNET_ROW_KERNELS)
/// lstmBackRow for float, H a multiple of kRowPacket (16 on AVX-512, 8 on AVX2): one pass per
/// packet of columns over the four gates, writing d(pre-activations) to `dgate` and, when not null,
/// to `dgate2` as well (the batched backward keeps one copy in its compact per-position buffer and
/// one in the gate row), and adding them to `colsum` [4H] when not null (the bias gradient, without
/// another pass over all gate rows). Same arithmetic, in the same order, as lstmBackRow's array
/// expressions.
inline void lstmBackRowF(const float* a, const float* cin, const float* c, const float* dh1,
                         const float* dh2, const float* dc, float* dgate, float* dgate2,
                         float* colsum, float* dcin, int H) {
  using P = RowPacket;
  namespace ei = Eigen::internal;
  const P one = ei::pset1<P>(1.0f);
  for (int j = 0; j < H; j += kRowPacket) {
    const P ai = ei::ploadu<P>(a + j), af = ei::ploadu<P>(a + H + j),
            ag = ei::ploadu<P>(a + 2 * H + j), ao = ei::ploadu<P>(a + 3 * H + j);
    const P tc = ei::ptanh(ei::ploadu<P>(c + j));
    P dh = ei::ploadu<P>(dh1 + j);
    if (dh2) dh = ei::padd(dh, ei::ploadu<P>(dh2 + j));
    P dct = ei::pmul(ei::pmul(dh, ao), ei::psub(one, ei::pmul(tc, tc)));
    if (dc) dct = ei::padd(ei::ploadu<P>(dc + j), dct);
    const P dgo = ei::pmul(ei::pmul(ei::pmul(dh, tc), ao), ei::psub(one, ao));
    const P dgi = ei::pmul(ei::pmul(ei::pmul(dct, ag), ai), ei::psub(one, ai));
    const P dgf =
        cin ? ei::pmul(ei::pmul(ei::pmul(dct, ei::ploadu<P>(cin + j)), af), ei::psub(one, af))
            : ei::pset1<P>(0.0f);
    const P dgg = ei::pmul(ei::pmul(dct, ai), ei::psub(one, ei::pmul(ag, ag)));
    const P d[4] = {dgi, dgf, dgg, dgo};
    for (int q = 0; q < 4; ++q) {
      ei::pstoreu(dgate + q * H + j, d[q]);
      if (dgate2) ei::pstoreu(dgate2 + q * H + j, d[q]);
      if (colsum)
        ei::pstoreu(colsum + q * H + j, ei::padd(ei::ploadu<P>(colsum + q * H + j), d[q]));
    }
    if (dcin) ei::pstoreu(dcin + j, ei::pmul(dct, af));
  }
}
#endif

/// lstmBackRow, plus: `dgate2` (null: none) receives a second copy of d(pre-activations) and
/// `colsum` (null: none) accumulates them. The float AVX-512 / AVX2 path fuses all of it in one
/// pass.
template <typename T>
inline void lstmBackRow2(const T* a, const T* cin, const T* c, const T* dh1, const T* dh2,
                         const T* dc, T* dgate, T* dgate2, T* colsum, T* dcin, T* scratch, int H) {
#if defined(FCMNET_ROW_KERNELS)
  if constexpr (std::is_same_v<T, float>) {
    if (H % kRowPacket == 0) {
      lstmBackRowF(a, cin, c, dh1, dh2, dc, dgate, dgate2, colsum, dcin, H);
      return;
    }
  }
#endif
  lstmBackRow<T>(a, cin, c, dh1, dh2, dc, dgate, dcin, scratch, H);
  if (dgate2) std::copy(dgate, dgate + 4 * H, dgate2);
  if (colsum) ArrMap<T>(colsum, 4 * H) += CArrMap<T>(dgate, 4 * H);
}

}  // namespace fcmnet::kernels
