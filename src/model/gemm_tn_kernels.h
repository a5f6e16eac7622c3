#pragma once
/// @file gemm_tn_kernels.h
/// The weight-gradient product G += D^T·X (gemmTN) with its register-blocked float kernel.
/// Private to fcmnet_model; see lstm_kernels.h.
#include "kernel_base.h"

namespace fcmnet::kernels {

#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
/// The float weight-gradient kernel, G[m][n] += D[k][m]^T · X[k][n], for the long-depth products
/// of the batched backward (k = the minibatch's rows). A block of TnRows rows of G times TnVecs
/// registers of its columns stays in registers over a chunk of kTnChunk rows of D and X (a chunk
/// of D and X fits in L2): per k step TnVecs loads of X's row, one broadcast of each of the
/// block's TnRows values of D's row, TnRows·TnVecs FMAs. Each element of G is one chain of FMAs
/// in k order starting from G's value, whatever the blocking, so the result does not depend on
/// the shape's split into blocks (nor on the thread count: the callers give each thread its own
/// G). Replaces Eigen's product here (which packs both operands for every call): 1.5-2x faster at
/// the training shapes (docs/performance.md).
namespace tn {
constexpr int kTnChunk = 256;
#if defined(__AVX512F__)
constexpr int kTnRows = 8, kTnVecs = 3, kTnLanes = 16;
using Vec = __m512;
using Mask = __mmask16;
inline Mask laneMaskOf(int w) {
  return Mask(w >= 16 ? 0xFFFF : (1u << w) - 1);
}
inline Vec load(const float* p, Mask m, bool masked) {
  return masked ? _mm512_maskz_loadu_ps(m, p) : _mm512_loadu_ps(p);
}
inline void store(float* p, Vec v, Mask m, bool masked) {
  if (masked)
    _mm512_mask_storeu_ps(p, m, v);
  else
    _mm512_storeu_ps(p, v);
}
inline Vec bcast(const float* p) {
  return _mm512_set1_ps(*p);
}
inline Vec fma(Vec a, Vec b, Vec c) {
  return _mm512_fmadd_ps(a, b, c);
}
#else
constexpr int kTnRows = 4, kTnVecs = 3, kTnLanes = 8;
using Vec = __m256;
using Mask = __m256i;
inline Mask laneMaskOf(int w) {
  return avx2::laneMask(w);
}
inline Vec load(const float* p, Mask m, bool masked) {
  return masked ? _mm256_maskload_ps(p, m) : _mm256_loadu_ps(p);
}
inline void store(float* p, Vec v, Mask m, bool masked) {
  if (masked)
    _mm256_maskstore_ps(p, m, v);
  else
    _mm256_storeu_ps(p, v);
}
inline Vec bcast(const float* p) {
  return _mm256_broadcast_ss(p);
}
inline Vec fma(Vec a, Vec b, Vec c) {
  return _mm256_fmadd_ps(a, b, c);
}
#endif

/// G[R][NV registers] += D[kc][R]^T · X[kc][NV registers], the last register under `last` when
/// Masked. (`#pragma GCC unroll` keeps the accumulators in registers; see namespace avx2.)
template <int R, int NV, bool Masked>
inline void block(int kc, const float* D, int ldd, const float* X, int ldx, float* G, int ldg,
                  Mask last) {
  Vec acc[R][NV];
#pragma GCC unroll 16
  for (int i = 0; i < R; ++i) {
#pragma GCC unroll 16
    for (int j = 0; j < NV; ++j)
      acc[i][j] = load(G + size_t(i) * ldg + kTnLanes * j, last, Masked && j == NV - 1);
  }
  for (int q = 0; q < kc; ++q) {
    const float* x = X + size_t(q) * ldx;
    const float* d = D + size_t(q) * ldd;
    Vec xv[NV];
#pragma GCC unroll 16
    for (int j = 0; j < NV; ++j) {
      xv[j] = load(x + kTnLanes * j, last, Masked && j == NV - 1);
      FCMNET_IN_REGISTER(xv[j]);
    }
#pragma GCC unroll 16
    for (int i = 0; i < R; ++i) {
      const Vec dv = bcast(d + i);
#pragma GCC unroll 16
      for (int j = 0; j < NV; ++j) acc[i][j] = fma(dv, xv[j], acc[i][j]);
    }
  }
#pragma GCC unroll 16
  for (int i = 0; i < R; ++i) {
#pragma GCC unroll 16
    for (int j = 0; j < NV; ++j)
      store(G + size_t(i) * ldg + kTnLanes * j, acc[i][j], last, Masked && j == NV - 1);
  }
}

/// R rows of G, all n columns: full blocks of kTnVecs registers, then the rest (masked).
template <int R>
inline void rows(int n, int kc, const float* D, int ldd, const float* X, int ldx, float* G,
                 int ldg) {
  constexpr int W = kTnLanes * kTnVecs;
  int c = 0;
  for (; c + W <= n; c += W)
    block<R, kTnVecs, false>(kc, D, ldd, X + c, ldx, G + c, ldg, laneMaskOf(kTnLanes));
  const int rest = n - c;
  if (rest == 0) return;
  const int nv = (rest + kTnLanes - 1) / kTnLanes;
  const Mask last = laneMaskOf(rest - kTnLanes * (nv - 1));
  static_assert(kTnVecs == 3, "rows() handles remainders of 1 to 3 registers");
  if (nv == 1)
    block<R, 1, true>(kc, D, ldd, X + c, ldx, G + c, ldg, last);
  else if (nv == 2)
    block<R, 2, true>(kc, D, ldd, X + c, ldx, G + c, ldg, last);
  else
    block<R, 3, true>(kc, D, ldd, X + c, ldx, G + c, ldg, last);
}

/// The last r < kTnRows rows.
template <int R>
inline void restRows(int r, int n, int kc, const float* D, int ldd, const float* X, int ldx,
                     float* G, int ldg) {
  if constexpr (R > 0) {
    if (r == R)
      rows<R>(n, kc, D, ldd, X, ldx, G, ldg);
    else
      restRows<R - 1>(r, n, kc, D, ldd, X, ldx, G, ldg);
  }
}
}  // namespace tn

inline void gemmTNF(int m, int n, int k, const float* D, int ldd, const float* X, int ldx, float* G,
                    int ldg) {
  // Fewer columns than a register's lanes and many rows (the encoder's gradient, n = the
  // observation size): G^T = X^T·D has full registers. fma(x, d, g) == fma(d, x, g), so every
  // element is the same FMA chain either way.
  if (n < tn::kTnLanes && m >= 2 * tn::kTnLanes) {
    thread_local std::vector<float> t;
    t.resize(size_t(n) * m);
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < n; ++j) t[size_t(j) * m + i] = G[size_t(i) * ldg + j];
    gemmTNF(n, m, k, X, ldx, D, ldd, t.data(), m);
    for (int i = 0; i < m; ++i)
      for (int j = 0; j < n; ++j) G[size_t(i) * ldg + j] = t[size_t(j) * m + i];
    return;
  }
  for (int q0 = 0; q0 < k; q0 += tn::kTnChunk) {
    const int kc = std::min(tn::kTnChunk, k - q0);
    const float* Dq = D + size_t(q0) * ldd;
    const float* Xq = X + size_t(q0) * ldx;
    int r = 0;
    for (; r + tn::kTnRows <= m; r += tn::kTnRows)
      tn::rows<tn::kTnRows>(n, kc, Dq + r, ldd, Xq, ldx, G + size_t(r) * ldg, ldg);
    if (r < m)
      tn::restRows<tn::kTnRows - 1>(m - r, n, kc, Dq + r, ldd, Xq, ldx, G + size_t(r) * ldg, ldg);
  }
}
#endif

/// G[m][n] += D[k][m]^T · X[k][n]  (weight gradients: dW += dY^T · X over k rows).
template <typename T>
inline void gemmTN(int m, int n, int k, const T* D, int ldd, const T* X, int ldx, T* G, int ldg) {
  if (m == 0 || n == 0 || k == 0) return;
#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
  // float: the register-blocked kernel above. The double path (the finite-difference checked one)
  // stays Eigen's; NnGradients.FloatBackwardMatchesDouble compares the two.
  if constexpr (std::is_same_v<T, float>) {
    gemmTNF(m, n, k, D, ldd, X, ldx, G, ldg);
    return;
  }
#endif
  MapS<T> g(G, m, n, Eigen::OuterStride<>(ldg));
  CMapS<T> d(D, k, m, Eigen::OuterStride<>(ldd));
  CMapS<T> x(X, k, n, Eigen::OuterStride<>(ldx));
  g.noalias() += d.transpose() * x;
}

}  // namespace fcmnet::kernels
