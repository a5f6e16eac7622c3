// The model's kernels (src/model/lstm_kernels.h) against plain references: the ISA path compiled
// in, the small-panel and weight-gradient GEMMs, the fused LSTM rows against double.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <set>
#include <stdexcept>
#include <thread>
#include <type_traits>

#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/core/robot_step.h"
#include "lstm_kernels.h"  // src/model: the model's internal kernels
#include "model_test_util.h"

namespace fcmnet {
namespace {

using test::fillUniform;

TEST(NnKernels, IsaPath) {
  std::printf("kernels: %s\n", kernels::kKernelIsa);
#if defined(FCMNET_EXPECT_NO_AVX512)
  EXPECT_STRNE(kernels::kKernelIsa, "avx512");
#endif
}

/// gemmSmallT (the float SIMD kernel of this build, the generic one for double) against a double
/// reference for every row count of a block, narrow and partial panels, padded leading
/// dimensions (nothing written past a row's n columns), bias and accumulation; with `invariant`
/// every row is bitwise the row computed alone, and `reverse` never changes a bit.
template <typename T>
void checkSmallKernel() {
  const int ns[] = {1, 5, 8, 13, 32, 40, 81};
  const int ks[] = {1, 3, 64, 67};
  for (int n : ns)
    for (int k : ks) {
      const int mmax = 19, lda = k + 3, ldc = n + 5;
      std::vector<T> A(size_t(mmax) * lda), W(size_t(n) * k), Wp(W.size()), bias(n), C0(n);
      fillUniform(A.data(), A.size(), 31 + n + k);
      fillUniform(W.data(), W.size(), 32 + n * k);
      fillUniform(bias.data(), bias.size(), 33 + n);
      fillUniform(C0.data(), C0.size(), 34 + k);
      kernels::packWeights<T>(W.data(), n, k, Wp.data());
      for (int mode = 0; mode < 3; ++mode) {  // 0: C = A·W^T, 1: C += A·W^T, 2: C = b + A·W^T
        const bool acc = mode == 1;
        const T* b = mode == 2 ? bias.data() : nullptr;
        for (int inv = 0; inv < 2; ++inv) {
          // every row computed alone (the invariant reference)
          std::vector<T> single(size_t(mmax) * n);
          for (int r = 0; r < mmax; ++r) {
            std::vector<T> c(C0);
            kernels::gemmSmallT<T>(1, n, k, A.data() + size_t(r) * lda, lda, Wp.data(), c.data(), n,
                                   acc, false, inv == 1, b);
            std::copy(c.begin(), c.end(), single.begin() + size_t(r) * n);
          }
          for (int m : {1, 2, 3, 4, 5, 7, 8, 9, 16, 19})
            for (int rev = 0; rev < 2; ++rev) {
              const T sentinel = T(12345);
              std::vector<T> C(size_t(m) * ldc, sentinel);
              for (int r = 0; r < m; ++r)
                std::copy(C0.begin(), C0.end(), C.begin() + size_t(r) * ldc);
              kernels::gemmSmallT<T>(m, n, k, A.data(), lda, Wp.data(), C.data(), ldc, acc,
                                     rev == 1, inv == 1, b);
              for (int r = 0; r < m; ++r) {
                for (int j = 0; j < n; ++j) {
                  double ref = acc ? double(C0[j]) : (b ? double(b[j]) : 0.0), mag = 1.0;
                  for (int q = 0; q < k; ++q) {
                    ref += double(A[size_t(r) * lda + q]) * double(W[size_t(j) * k + q]);
                    mag += std::abs(double(A[size_t(r) * lda + q]) * double(W[size_t(j) * k + q]));
                  }
                  const T got = C[size_t(r) * ldc + j];
                  ASSERT_NEAR(double(got), ref, 1e-5 * mag)
                      << "n " << n << " k " << k << " m " << m << " row " << r << " mode " << mode;
                  if (inv == 1) {
                    ASSERT_EQ(got, single[size_t(r) * n + j])
                        << "invariant: n " << n << " k " << k << " m " << m << " row " << r;
                  }
                }
                for (int j = n; j < ldc; ++j)
                  ASSERT_EQ(C[size_t(r) * ldc + j], sentinel) << "written past n: n " << n;
              }
              if (rev == 1) continue;
              std::vector<T> Cr(size_t(m) * ldc, sentinel);
              for (int r = 0; r < m; ++r)
                std::copy(C0.begin(), C0.end(), Cr.begin() + size_t(r) * ldc);
              kernels::gemmSmallT<T>(m, n, k, A.data(), lda, Wp.data(), Cr.data(), ldc, acc, true,
                                     inv == 1, b);
              ASSERT_EQ(Cr, C) << "reverse changed the result: n " << n << " k " << k;
            }
        }
      }
    }
}

TEST(NnKernels, SmallKernelMatchesReferenceAndIsBatchInvariant) {
  checkSmallKernel<float>();
  checkSmallKernel<double>();
}

/// gemmTN (G += D^T·X, the weight gradients) against a double reference for every row count of a
/// register block, full and masked column blocks, depths across the kernel's k chunks and padded
/// leading dimensions (nothing written past a row's n columns), and narrow products with many
/// rows (which the kernel runs transposed). The float SIMD kernel promises
/// more: every element is one chain of FMAs in k order from G's value, so it equals, bit for bit,
/// that chain written out with std::fma.
template <typename T>
void checkTNKernel() {
  const bool fmaChain =
      std::is_same_v<T, float> && std::strcmp(kernels::kKernelIsa, "generic") != 0;
  for (int n : {1, 5, 8, 16, 17, 24, 47, 48, 49, 97})
    for (int k : {1, 7, 255, 256, 257, 600})
      for (int m : {1, 3, 4, 5, 7, 8, 9, 17, 33, 40}) {  // 33, 40: the transposed narrow case
        const int ldd = m + 3, ldx = n + 5, ldg = n + 2;
        const T sentinel = T(12345);
        std::vector<T> D(size_t(k) * ldd), X(size_t(k) * ldx), G0(size_t(m) * ldg, sentinel);
        fillUniform(D.data(), D.size(), 51 + m + k);
        fillUniform(X.data(), X.size(), 52 + n * k);
        for (int r = 0; r < m; ++r) fillUniform(G0.data() + size_t(r) * ldg, n, 53 + r + n);
        std::vector<T> G(G0);
        kernels::gemmTN<T>(m, n, k, D.data(), ldd, X.data(), ldx, G.data(), ldg);
        for (int r = 0; r < m; ++r) {
          for (int j = 0; j < n; ++j) {
            double ref = double(G0[size_t(r) * ldg + j]), mag = 1.0;
            T chain = G0[size_t(r) * ldg + j];
            for (int q = 0; q < k; ++q) {
              const T d = D[size_t(q) * ldd + r], x = X[size_t(q) * ldx + j];
              ref += double(d) * double(x);
              mag += std::abs(double(d) * double(x));
              chain = std::fma(d, x, chain);
            }
            const T got = G[size_t(r) * ldg + j];
            ASSERT_NEAR(double(got), ref, 1e-5 * mag) << "n " << n << " k " << k << " m " << m;
            if (fmaChain) {
              ASSERT_EQ(got, chain) << "not the k-ordered FMA chain: n " << n << " k " << k << " m "
                                    << m << " row " << r << " col " << j;
            }
          }
          for (int j = n; j < ldg; ++j)
            ASSERT_EQ(G[size_t(r) * ldg + j], sentinel) << "written past n: n " << n << " m " << m;
        }
      }
}

TEST(NnKernels, WeightGradientKernelMatchesReference) {
  checkTNKernel<float>();
  checkTNKernel<double>();
}

/// The fused float row kernels (H a multiple of 8 on AVX2, 16 on AVX-512; other H the array
/// expressions) against the double row kernels.
TEST(NnKernels, FusedLstmRowsMatchDouble) {
  for (int H : {8, 12, 16, 24, 64}) {
    for (int variant = 0; variant < 2; ++variant) {  // 0: with hh, cin, dh2, dc; 1: without
      const bool full = variant == 0;
      std::vector<double> a(4 * H), hh(4 * H), cin(H), dh1(H), dh2(H), dc(H);
      fillUniform(a.data(), a.size(), 41 + H, -3, 3);
      fillUniform(hh.data(), hh.size(), 42 + H, -1, 1);
      fillUniform(cin.data(), cin.size(), 43 + H, -2, 2);
      fillUniform(dh1.data(), dh1.size(), 44 + H);
      fillUniform(dh2.data(), dh2.size(), 45 + H);
      fillUniform(dc.data(), dc.size(), 46 + H);
      auto cv = [](const std::vector<double>& v) { return std::vector<float>(v.begin(), v.end()); };
      std::vector<double> ad(a), cd(H), hd(H), dgd(4 * H), dcind(H), sd(2 * H);
      kernels::lstmRow<double>(ad.data(), full ? hh.data() : nullptr, full ? cin.data() : nullptr,
                               cd.data(), hd.data(), H);
      std::vector<float> af = cv(a), hhf = cv(hh), cinf = cv(cin), cf(H), hf(H);
      kernels::lstmRow<float>(af.data(), full ? hhf.data() : nullptr, full ? cinf.data() : nullptr,
                              cf.data(), hf.data(), H);
      for (int j = 0; j < 4 * H; ++j) ASSERT_NEAR(af[j], ad[j], 2e-6) << "H " << H;
      for (int j = 0; j < H; ++j) {
        ASSERT_NEAR(cf[j], cd[j], 4e-6) << "H " << H;
        ASSERT_NEAR(hf[j], hd[j], 4e-6) << "H " << H;
      }
      // backward from the float activations (the same in both precisions up to rounding)
      kernels::lstmBackRow<double>(ad.data(), full ? cin.data() : nullptr, cd.data(), dh1.data(),
                                   full ? dh2.data() : nullptr, full ? dc.data() : nullptr,
                                   dgd.data(), dcind.data(), sd.data(), H);
      const std::vector<float> dh1f = cv(dh1), dh2f = cv(dh2), dcf = cv(dc);
      std::vector<float> dg(4 * H), dg2(4 * H), colsum(4 * H, 0.5f), dcin(H), sf(2 * H);
      kernels::lstmBackRow2<float>(af.data(), full ? cinf.data() : nullptr, cf.data(), dh1f.data(),
                                   full ? dh2f.data() : nullptr, full ? dcf.data() : nullptr,
                                   dg.data(), dg2.data(), colsum.data(), dcin.data(), sf.data(), H);
      for (int j = 0; j < 4 * H; ++j) {
        ASSERT_NEAR(dg[j], dgd[j], 2e-5) << "H " << H << " gate value " << j;
        ASSERT_EQ(dg2[j], dg[j]);
        ASSERT_EQ(colsum[j], 0.5f + dg[j]);
      }
      for (int j = 0; j < H; ++j) ASSERT_NEAR(dcin[j], dcind[j], 2e-5) << "H " << H;
    }
  }
}

}  // namespace
}  // namespace fcmnet

FCMNET_GTEST_MAIN
