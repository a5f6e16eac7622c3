#pragma once
/// @file lstm_kernels.h
/// Row kernels and GEMM wrappers shared by the batched network and the per-robot step, so both
/// compute the same arithmetic. Private to fcmnet_model (src/model, not installed); the model's
/// tests and bench_model include it to test and time the kernels themselves.
///
/// GCC 12 reports false -Wmaybe-uninitialized, -Warray-bounds and -Wstringop-overflow inside
/// Eigen's AVX-512 intrinsics once they are inlined into these kernels (so the SYSTEM include does
/// not silence them, and neither does a push/pop around this header: the warnings are issued where
/// the templates are instantiated). CMakeLists.txt switches those three off for the targets that
/// include this header (FCMNET_KERNEL_WARNINGS), and nowhere else.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <type_traits>
#include <vector>
// The fast float paths: AVX-512 (16-wide), else AVX2 + FMA (8-wide), else the generic code (every
// path computes the same products; see each kernel for what it guarantees).
#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
#include <immintrin.h>
#endif

namespace fcmnet::kernels {

/// The fast float path compiled in: "avx512", "avx2" (AVX2 + FMA, no AVX-512) or "generic".
#if defined(__AVX512F__)
constexpr const char* kKernelIsa = "avx512";
#elif defined(__AVX2__) && defined(__FMA__)
constexpr const char* kKernelIsa = "avx2";
#else
constexpr const char* kKernelIsa = "generic";
#endif

template <typename T>
using MatR = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <typename T>
using MapS = Eigen::Map<MatR<T>, 0, Eigen::OuterStride<>>;
template <typename T>
using CMapS = Eigen::Map<const MatR<T>, 0, Eigen::OuterStride<>>;
template <typename T>
using ArrMap = Eigen::Map<Eigen::Array<T, Eigen::Dynamic, 1>>;
template <typename T>
using CArrMap = Eigen::Map<const Eigen::Array<T, Eigen::Dynamic, 1>>;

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

// AVX2 (16 registers): a loaded register used by several FMAs stays a register. Without the
// empty asm GCC folds the load into every FMA that uses it, and the kernel becomes load-port
// bound: ~40 % slower for the panel kernel's weights at the training shapes, ~70 instead of
// ~100 GFLOP/s for the weight gradient's X. No instruction; the values are the same. AVX-512
// (32 registers) does not need it.
#if defined(__GNUC__) && !defined(__AVX512F__)
#define FCMNET_IN_REGISTER(x) __asm__("" : "+x"(x))
#else
#define FCMNET_IN_REGISTER(x) (void)(x)
#endif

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
#undef FCMNET_IN_REGISTER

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
