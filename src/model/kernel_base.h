#pragma once
/// @file kernel_base.h
/// What the model's kernel headers share: the ISA compiled for, the Eigen maps over raw rows and
/// the AVX2 register pin. Private to fcmnet_model (src/model); users include lstm_kernels.h.
///
/// GCC 12 reports false -Wmaybe-uninitialized, -Warray-bounds and -Wstringop-overflow inside
/// Eigen's AVX-512 intrinsics once they are inlined into these kernels (so the SYSTEM include does
/// not silence them, and neither does a push/pop around a header: the warnings are issued where
/// the templates are instantiated). CMakeLists.txt switches those three off for the targets that
/// include lstm_kernels.h (FCMNET_KERNEL_WARNINGS), and nowhere else.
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

}  // namespace fcmnet::kernels
