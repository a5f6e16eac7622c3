#pragma once
/// @file gemm_kernels.h
/// The forward and input-gradient products: C (+)= A·W^T (gemmNT, with packed small panels for
/// the per-robot rows) and C (+)= A·W (gemmNN). Private to fcmnet_model; see lstm_kernels.h.
#include "kernel_base.h"

namespace fcmnet::kernels {

/// C[m][n] (+)= A[m][k] · W[n][k]^T  (W row-major [out][in], the PyTorch weight layout).
template <typename T>
inline void gemmNT(int m, int n, int k, const T* A, int lda, const T* W, int ldw, T* C, int ldc,
                   bool acc) {
  if (m == 0 || n == 0) return;
  MapS<T> c(C, m, n, Eigen::OuterStride<>(ldc));
  if (k == 0) {
    if (!acc) c.setZero();
    return;
  }
  CMapS<T> a(A, m, k, Eigen::OuterStride<>(lda));
  CMapS<T> w(W, n, k, Eigen::OuterStride<>(ldw));
  if (acc)
    c.noalias() += a * w.transpose();
  else
    c.noalias() = a * w.transpose();
}

/// Width of the column panels of packWeights().
constexpr int kPanel = 32;

/// gemmSmallT's weight layout for an n x k operand whose element (j, q) is at
/// W[j·stride_j + q·stride_q]: panels of kPanel of the n columns, each panel [k][width]
/// contiguous, so the small kernel streams the weights sequentially. Same size as W.
template <typename T>
inline void packPanels(const T* W, int n, int k, size_t stride_j, size_t stride_q, T* out) {
  for (int j0 = 0; j0 < n; j0 += kPanel) {
    const int w = n - j0 < kPanel ? n - j0 : kPanel;
    T* dst = out + size_t(j0) * k;
    for (int q = 0; q < k; ++q)
      for (int j = 0; j < w; ++j)
        dst[size_t(q) * w + j] = W[size_t(j0 + j) * stride_j + size_t(q) * stride_q];
  }
}
/// Packs a weight W [n][k] (row-major, the PyTorch layout) for gemmSmallT (C = A·W^T).
template <typename T>
inline void packWeights(const T* W, int n, int k, T* out) {
  packPanels(W, n, k, size_t(k), 1, out);
}

template <typename T, int M, int W>
inline void gemmSmallPanel(int k, const T* A, int lda, const T* P, T* C, int ldc, bool acc,
                           const T* bias) {
  T s[M][W];
  for (int r = 0; r < M; ++r)
    for (int j = 0; j < W; ++j) s[r][j] = acc ? C[size_t(r) * ldc + j] : (bias ? bias[j] : T(0));
  for (int q = 0; q < k; ++q) {
    const T* w = P + size_t(q) * W;
    for (int r = 0; r < M; ++r) {
      const T a = A[size_t(r) * lda + q];
      for (int j = 0; j < W; ++j) s[r][j] += a * w[j];
    }
  }
  for (int r = 0; r < M; ++r)
    for (int j = 0; j < W; ++j) C[size_t(r) * ldc + j] = s[r][j];
}

#if defined(__AVX512F__)
/// float, AVX-512: a panel of 32 columns in two registers per row, M rows; for M < 4 (unless
/// Invariant) the k loop is split into S interleaved partial sums so that the FMA latency is
/// hidden. `bias` (not with acc; null: none) starts the first partial sums of every row. The
/// loops over S and M carry `#pragma GCC unroll`: where GCC did not inline the kernel it kept the
/// accumulators as a stack array otherwise, stored on every k step (half the speed).
template <int M, bool Invariant>
inline void gemmSmallPanelF(int k, const float* A, int lda, const float* P, int w, float* C,
                            int ldc, bool acc, const float* bias) {
  // w <= 32 columns, panel rows of w floats; masked loads/stores cover a narrow last panel
  const __mmask16 m0 = w >= 16 ? __mmask16(0xFFFF) : __mmask16((1u << w) - 1);
  const __mmask16 m1 =
      w >= 32 ? __mmask16(0xFFFF) : (w <= 16 ? __mmask16(0) : __mmask16((1u << (w - 16)) - 1));
  // Invariant: one sum per column whatever M is, so a row's result does not depend on how many
  // rows share the call (as with Eigen's GEMM); else small M trade that for latency hiding.
  constexpr int S = Invariant ? 1 : (M == 1 ? 4 : (M < 4 ? 2 : 1));
  __m512 s0[S][M], s1[S][M];
#pragma GCC unroll 16
  for (int u = 0; u < S; ++u)
#pragma GCC unroll 16
    for (int r = 0; r < M; ++r) {
      s0[u][r] = _mm512_setzero_ps();
      s1[u][r] = _mm512_setzero_ps();
    }
  if (bias && !acc) {
    const __m512 b0 = _mm512_maskz_loadu_ps(m0, bias), b1 = _mm512_maskz_loadu_ps(m1, bias + 16);
#pragma GCC unroll 16
    for (int r = 0; r < M; ++r) {
      s0[0][r] = b0;
      s1[0][r] = b1;
    }
  }
  int q = 0;
  for (; q + S <= k; q += S) {
#pragma GCC unroll 16
    for (int u = 0; u < S; ++u) {
      const __m512 w0 = _mm512_maskz_loadu_ps(m0, P + size_t(q + u) * w);
      const __m512 w1 = _mm512_maskz_loadu_ps(m1, P + size_t(q + u) * w + 16);
#pragma GCC unroll 16
      for (int r = 0; r < M; ++r) {
        const __m512 a = _mm512_set1_ps(A[size_t(r) * lda + q + u]);
        s0[u][r] = _mm512_fmadd_ps(a, w0, s0[u][r]);
        s1[u][r] = _mm512_fmadd_ps(a, w1, s1[u][r]);
      }
    }
  }
  for (; q < k; ++q) {
    const __m512 w0 = _mm512_maskz_loadu_ps(m0, P + size_t(q) * w);
    const __m512 w1 = _mm512_maskz_loadu_ps(m1, P + size_t(q) * w + 16);
#pragma GCC unroll 16
    for (int r = 0; r < M; ++r) {
      const __m512 a = _mm512_set1_ps(A[size_t(r) * lda + q]);
      s0[0][r] = _mm512_fmadd_ps(a, w0, s0[0][r]);
      s1[0][r] = _mm512_fmadd_ps(a, w1, s1[0][r]);
    }
  }
#pragma GCC unroll 16
  for (int r = 0; r < M; ++r) {
    __m512 t0 = s0[0][r], t1 = s1[0][r];
#pragma GCC unroll 16
    for (int u = 1; u < S; ++u) {
      t0 = _mm512_add_ps(t0, s0[u][r]);
      t1 = _mm512_add_ps(t1, s1[u][r]);
    }
    float* c = C + size_t(r) * ldc;
    if (acc) {
      t0 = _mm512_add_ps(t0, _mm512_maskz_loadu_ps(m0, c));
      t1 = _mm512_add_ps(t1, _mm512_maskz_loadu_ps(m1, c + 16));
    }
    _mm512_mask_storeu_ps(c, m0, t0);
    _mm512_mask_storeu_ps(c + 16, m1, t1);
  }
}
static_assert(kPanel == 32, "gemmSmallPanelF assumes 32-column panels");
#elif defined(__AVX2__) && defined(__FMA__)
/// float, AVX2 + FMA (no AVX-512): the AVX-512 kernel's arithmetic with 8-wide registers. A panel
/// row is NV <= 4 registers (the last one masked when the panel is narrower); the 16 registers
/// hold the accumulators of a group of at most 12 / NV rows (12 accumulators, the NV weights of
/// the panel row, one broadcast), so a call's M rows are run in groups over the same panel (the
/// later groups read it from L1). Every column of a row is one chain of FMAs in k order starting
/// from 0 (or the bias) whatever the group, then + C with acc: with Invariant (S = 1) a row's
/// result does not depend on M (NnKernels.SmallKernelMatchesReferenceAndIsBatchInvariant), and is
/// the AVX-512 kernel's, bit for bit (compared by hand on an AVX-512 machine). Without Invariant,
/// groups of fewer than 8 accumulators split the k loop into S interleaved partial sums (FMA
/// latency; S <= 4, at most 12 accumulators).
namespace avx2 {

// The register-block loops carry `#pragma GCC unroll`: unrolled that early, the accumulators
// stay in registers (without it GCC kept them as a stack array, stored on every k step).
// A weight register used by several FMAs stays a register (FCMNET_IN_REGISTER, above).

/// Lanes 0..w-1 set (w in 1..8), for the masked loads and stores of a narrow panel.
inline __m256i laneMask(int w) {
  return _mm256_cmpgt_epi32(_mm256_set1_epi32(w), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
}

/// Register v of a panel row (the last one masked when Masked).
template <int NV, bool Masked>
inline __m256 loadPanel(const float* p, int v, __m256i mlast) {
  return Masked && v == NV - 1 ? _mm256_maskload_ps(p + 8 * v, mlast) : _mm256_loadu_ps(p + 8 * v);
}

/// s[r][v] += A[r][q] · P[q][v] for the Rg rows and NV registers of a panel row: the broadcasts
/// first (Rg + 1 registers besides the accumulators) or the weights first (NV + 1), whichever
/// leaves the accumulators in registers.
template <int Rg, int NV, bool Masked>
inline void panelStep(const float* a, int lda, const float* p, __m256i mlast, __m256 (&s)[Rg][NV]) {
  if constexpr (Rg <= NV) {
    __m256 av[Rg];
#pragma GCC unroll 16
    for (int r = 0; r < Rg; ++r) av[r] = _mm256_broadcast_ss(a + size_t(r) * lda);
#pragma GCC unroll 16
    for (int v = 0; v < NV; ++v) {
      __m256 wv = loadPanel<NV, Masked>(p, v, mlast);
      FCMNET_IN_REGISTER(wv);
#pragma GCC unroll 16
      for (int r = 0; r < Rg; ++r) s[r][v] = _mm256_fmadd_ps(av[r], wv, s[r][v]);
    }
  } else {
    __m256 wv[NV];
#pragma GCC unroll 16
    for (int v = 0; v < NV; ++v) {
      wv[v] = loadPanel<NV, Masked>(p, v, mlast);
      FCMNET_IN_REGISTER(wv[v]);
    }
#pragma GCC unroll 16
    for (int r = 0; r < Rg; ++r) {
      const __m256 av = _mm256_broadcast_ss(a + size_t(r) * lda);
#pragma GCC unroll 16
      for (int v = 0; v < NV; ++v) s[r][v] = _mm256_fmadd_ps(av, wv[v], s[r][v]);
    }
  }
}

/// One group of Rg rows of a panel of width w (NV registers, the last one under `mlast` when
/// Masked).
template <int Rg, int NV, bool Masked, bool Invariant>
inline void panelRows(int k, const float* A, int lda, const float* P, int w, __m256i mlast,
                      float* C, int ldc, bool acc, const float* bias) {
  constexpr int S = Invariant || Rg * NV >= 8 ? 1 : (12 / (Rg * NV) < 4 ? 12 / (Rg * NV) : 4);
  __m256 s[S][Rg][NV];
#pragma GCC unroll 16
  for (int u = 0; u < S; ++u) {
#pragma GCC unroll 16
    for (int r = 0; r < Rg; ++r) {
#pragma GCC unroll 16
      for (int v = 0; v < NV; ++v) s[u][r][v] = _mm256_setzero_ps();
    }
  }
  if (bias && !acc) {
#pragma GCC unroll 16
    for (int v = 0; v < NV; ++v) {
      const __m256 b = loadPanel<NV, Masked>(bias, v, mlast);
#pragma GCC unroll 16
      for (int r = 0; r < Rg; ++r) s[0][r][v] = b;
    }
  }
  int q = 0;
  for (; q + S <= k; q += S) {
#pragma GCC unroll 16
    for (int u = 0; u < S; ++u)
      panelStep<Rg, NV, Masked>(A + q + u, lda, P + size_t(q + u) * w, mlast, s[u]);
  }
  for (; q < k; ++q) panelStep<Rg, NV, Masked>(A + q, lda, P + size_t(q) * w, mlast, s[0]);
#pragma GCC unroll 16
  for (int r = 0; r < Rg; ++r) {
    float* c = C + size_t(r) * ldc;
#pragma GCC unroll 16
    for (int v = 0; v < NV; ++v) {
      __m256 t = s[0][r][v];
#pragma GCC unroll 16
      for (int u = 1; u < S; ++u) t = _mm256_add_ps(t, s[u][r][v]);
      if (acc) t = _mm256_add_ps(t, loadPanel<NV, Masked>(c, v, mlast));
      if (Masked && v == NV - 1)
        _mm256_maskstore_ps(c + 8 * v, mlast, t);
      else
        _mm256_storeu_ps(c + 8 * v, t);
    }
  }
}

/// M rows of a panel: groups of at most 12 / NV rows, as even as possible (8 rows of a full panel:
/// 3 + 3 + 2).
template <int M, int NV, bool Masked, bool Invariant>
inline void panelGroups(int k, const float* A, int lda, const float* P, int w, __m256i mlast,
                        float* C, int ldc, bool acc, const float* bias) {
  constexpr int Rmax = 12 / NV, groups = (M + Rmax - 1) / Rmax, Rg = (M + groups - 1) / groups;
  panelRows<Rg, NV, Masked, Invariant>(k, A, lda, P, w, mlast, C, ldc, acc, bias);
  if constexpr (M > Rg)
    panelGroups<M - Rg, NV, Masked, Invariant>(k, A + size_t(Rg) * lda, lda, P, w, mlast,
                                               C + size_t(Rg) * ldc, ldc, acc, bias);
}

}  // namespace avx2

/// The AVX2 panel kernel, with the AVX-512 one's signature (w <= 32 columns).
template <int M, bool Invariant>
inline void gemmSmallPanelF(int k, const float* A, int lda, const float* P, int w, float* C,
                            int ldc, bool acc, const float* bias) {
  if (w == 32) {
    avx2::panelGroups<M, 4, false, Invariant>(k, A, lda, P, w, _mm256_setzero_si256(), C, ldc, acc,
                                              bias);
    return;
  }
  const int nv = (w + 7) / 8;
  const __m256i mlast = avx2::laneMask(w - 8 * (nv - 1));
  switch (nv) {
    case 4:
      return avx2::panelGroups<M, 4, true, Invariant>(k, A, lda, P, w, mlast, C, ldc, acc, bias);
    case 3:
      return avx2::panelGroups<M, 3, true, Invariant>(k, A, lda, P, w, mlast, C, ldc, acc, bias);
    case 2:
      return avx2::panelGroups<M, 2, true, Invariant>(k, A, lda, P, w, mlast, C, ldc, acc, bias);
    default:
      return avx2::panelGroups<M, 1, true, Invariant>(k, A, lda, P, w, mlast, C, ldc, acc, bias);
  }
}
static_assert(kPanel == 32, "gemmSmallPanelF assumes 32-column panels");
#endif

template <typename T, int M, bool Invariant>
inline void gemmSmallRows(int n, int k, const T* A, int lda, const T* Wp, T* C, int ldc, bool acc,
                          bool reverse, const T* bias) {
  const int np = n / kPanel, w = n - np * kPanel;
  auto panel = [&](int i) {
    const int j0 = i * kPanel;
#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
    if constexpr (std::is_same_v<T, float>) {
      gemmSmallPanelF<M, Invariant>(k, A, lda, Wp + size_t(j0) * k, kPanel, C + j0, ldc, acc,
                                    bias ? bias + j0 : nullptr);
      return;
    }
#endif
    gemmSmallPanel<T, M, kPanel>(k, A, lda, Wp + size_t(j0) * k, C + j0, ldc, acc,
                                 bias ? bias + j0 : nullptr);
  };
  auto tail = [&]() {
    if (w == 0) return;
    const int j0 = np * kPanel;
    const T* P = Wp + size_t(j0) * k;
#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
    if constexpr (std::is_same_v<T, float>) {
      gemmSmallPanelF<M, Invariant>(k, A, lda, P, w, C + j0, ldc, acc, bias ? bias + j0 : nullptr);
      return;
    }
#endif
    for (int r = 0; r < M; ++r) {
      T* c = C + size_t(r) * ldc + j0;
      for (int j = 0; j < w; ++j) {
        T s = acc ? c[j] : (bias ? bias[j0 + j] : T(0));
        for (int q = 0; q < k; ++q) s += A[size_t(r) * lda + q] * P[size_t(q) * w + j];
        c[j] = s;
      }
    }
  };
  // Every column is computed the same way in either order; `reverse` only changes which weights
  // are streamed first (alternating it between calls keeps more of the weights in L2).
  if (reverse) {
    tail();
    for (int i = np - 1; i >= 0; --i) panel(i);
  } else {
    for (int i = 0; i < np; ++i) panel(i);
    tail();
  }
}

/// gemmSmallRows for a run-time row count mm in 1..8 (a switch over the template argument).
template <typename T, bool Invariant>
inline void gemmSmallRowsAny(int mm, int n, int k, const T* A, int lda, const T* Wp, T* C, int ldc,
                             bool acc, bool reverse, const T* bias) {
  switch (mm) {
    case 8:
      return gemmSmallRows<T, 8, Invariant>(n, k, A, lda, Wp, C, ldc, acc, reverse, bias);
    case 7:
      return gemmSmallRows<T, 7, Invariant>(n, k, A, lda, Wp, C, ldc, acc, reverse, bias);
    case 6:
      return gemmSmallRows<T, 6, Invariant>(n, k, A, lda, Wp, C, ldc, acc, reverse, bias);
    case 5:
      return gemmSmallRows<T, 5, Invariant>(n, k, A, lda, Wp, C, ldc, acc, reverse, bias);
    case 4:
      return gemmSmallRows<T, 4, Invariant>(n, k, A, lda, Wp, C, ldc, acc, reverse, bias);
    case 3:
      return gemmSmallRows<T, 3, Invariant>(n, k, A, lda, Wp, C, ldc, acc, reverse, bias);
    case 2:
      return gemmSmallRows<T, 2, Invariant>(n, k, A, lda, Wp, C, ldc, acc, reverse, bias);
    default:
      return gemmSmallRows<T, 1, Invariant>(n, k, A, lda, Wp, C, ldc, acc, reverse, bias);
  }
}

/// Small-batch product C[m][n] (+)= A[m][k] · W^T with W packed by packWeights(): streams the
/// weights once per 8 rows with register-blocked accumulators. For team steps, per-robot inference
/// and rollout steps, where Eigen's GEMM would spend more time packing the weights than
/// multiplying. `invariant`: every row's result independent of m (one partial sum per column;
/// slower for m < 4): then splitting a batch into calls of any sizes gives the same bits.
/// `bias` [n] (only without acc; null: none): C = bias + A·W^T, the bias starting the sums (no
/// separate pass over C). It is also the faster kernel for large m in float with AVX-512
/// (~1.6x Eigen's GEMM at 20480 x 128 -> 1536: it writes C once and never reads it) and with AVX2
/// (~1.5x there, see Network::forward), which the batched forward uses.
template <typename T>
inline void gemmSmallT(int m, int n, int k, const T* A, int lda, const T* Wp, T* C, int ldc,
                       bool acc, bool reverse = false, bool invariant = false,
                       const T* bias = nullptr) {
  while (m > 0) {
    const int mm = m >= 8 ? 8 : m;
    if (invariant)
      gemmSmallRowsAny<T, true>(mm, n, k, A, lda, Wp, C, ldc, acc, reverse, bias);
    else
      gemmSmallRowsAny<T, false>(mm, n, k, A, lda, Wp, C, ldc, acc, reverse, bias);
    m -= mm;
    A += size_t(mm) * lda;
    C += size_t(mm) * ldc;
  }
}

/// Packs W [k][n] (row-major, ld ldw) for gemmSmallT as C = A·W (the layout packWeights() makes
/// of W^T).
template <typename T>
inline void packColumns(const T* W, int k, int n, int ldw, T* out) {
  packPanels(W, n, k, 1, size_t(ldw), out);
}

/// C[m][n] (+)= A[m][k] · W[k][n]  (input gradients: dX = dY · W). float with AVX-512 or AVX2 and
/// more than 128 rows: W packed into a per-thread buffer and the small kernel (faster than Eigen's
/// GEMM there, as for the forward; NnGradients.FloatBackwardMatchesDouble checks it). AVX2
/// (`bench_model --kernels`, built with -mno-avx512f on an AVX-512 Zen 5, 1 thread, minibatch
/// 4096, packing included): ~1.3-1.8x Eigen's rate at the W_ih and W_hh input gradients, about
/// Eigen's at the head's (depth 5); docs/performance.md, "AVX2 kernels".
template <typename T>
inline void gemmNN(int m, int n, int k, const T* A, int lda, const T* W, int ldw, T* C, int ldc,
                   bool acc) {
  if (m == 0 || n == 0) return;
#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
  if constexpr (std::is_same_v<T, float>) {
    if (m > 128 && k > 0) {
      thread_local std::vector<float> packed;
      if (packed.size() < size_t(k) * n) packed.resize(size_t(k) * n);
      packColumns<float>(W, k, n, ldw, packed.data());
      gemmSmallT<float>(m, n, k, A, lda, packed.data(), C, ldc, acc);
      return;
    }
  }
#endif
  MapS<T> c(C, m, n, Eigen::OuterStride<>(ldc));
  if (k == 0) {
    if (!acc) c.setZero();
    return;
  }
  CMapS<T> a(A, m, k, Eigen::OuterStride<>(lda));
  CMapS<T> w(W, k, n, Eigen::OuterStride<>(ldw));
  if (acc)
    c.noalias() += a * w;
  else
    c.noalias() = a * w;
}

}  // namespace fcmnet::kernels
