#pragma once
/// @file lstm_kernels.h
/// Row kernels and GEMM wrappers shared by the batched network and the per-robot step, so both
/// compute the same arithmetic. Internal to fcmnet_nn (Eigen only).

// GCC 12 reports false -Wmaybe-uninitialized inside Eigen's AVX-512 intrinsics (inlined into our
// code, so the SYSTEM include does not silence it). Disabled for translation units using Eigen.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Warray-bounds"
#pragma GCC diagnostic ignored "-Wstringop-overflow"
#endif
#include <Eigen/Core>

namespace fcmnet::kernels {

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

/// C[m][n] (+)= A[m][k] · W[k][n]  (input gradients: dX = dY · W).
template <typename T>
inline void gemmNN(int m, int n, int k, const T* A, int lda, const T* W, int ldw, T* C, int ldc,
                   bool acc) {
  if (m == 0 || n == 0) return;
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

/// G[m][n] += D[k][m]^T · X[k][n]  (weight gradients: dW += dY^T · X over k rows).
template <typename T>
inline void gemmTN(int m, int n, int k, const T* D, int ldd, const T* X, int ldx, T* G, int ldg) {
  if (m == 0 || n == 0 || k == 0) return;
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

/// Adds a bias to every row.
template <typename T>
inline void addBias(int rows, int n, T* C, int ldc, const T* b) {
  CArrMap<T> bias(b, n);
  for (int r = 0; r < rows; ++r) ArrMap<T>(C + size_t(r) * ldc, n) += bias;
}

template <typename T>
inline void tanhRows(int rows, int n, T* C, int ldc) {
  for (int r = 0; r < rows; ++r) {
    ArrMap<T> v(C + size_t(r) * ldc, n);
    v = v.tanh();
  }
}

/// LSTM cell forward for one row. `a` [4H]: pre-activations W_ih·x + b (+ `hh` = W_hh·h when not
/// null) -> activations (σ(i), σ(f), tanh(g), σ(o)) in place. c' = σ(f)⊙cin + σ(i)⊙tanh(g)
/// (cin null = zero state), h' = σ(o)⊙tanh(c').
template <typename T>
inline void lstmRow(T* a, const T* hh, const T* cin, T* cout, T* hout, int H) {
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

}  // namespace fcmnet::kernels
