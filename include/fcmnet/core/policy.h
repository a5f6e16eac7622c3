#pragma once
/// @file policy.h
/// Categorical policy over `A` actions given logits z:
///   log π(a) = z_a - logsumexp(z),  H = -Σ π log π,
///   ∂ log π(a)/∂z_j = [j = a] - π_j,  ∂H/∂z_j = -π_j (log π_j + H).

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace fcmnet {

/// m = max_j z_j and s = Σ_j exp(z_j - m) (the stable pieces of logsumexp(z) = m + log s).
template <typename T>
inline void maxAndSumExp(const T* z, int A, T& m, T& s) {
  m = z[0];
  for (int j = 1; j < A; ++j) m = std::max(m, z[j]);
  s = 0;
  for (int j = 0; j < A; ++j) s += std::exp(z[j] - m);
}

/// out[j] = log softmax(z)_j (stable: max subtracted first).
template <typename T>
inline void logSoftmax(const T* z, int A, T* out) {
  T m, s;
  maxAndSumExp(z, A, m, s);
  const T lse = m + std::log(s);
  for (int j = 0; j < A; ++j) out[j] = z[j] - lse;
}

template <typename T>
inline T logProb(const T* z, int A, int action) {
  T m, s;
  maxAndSumExp(z, A, m, s);
  return z[action] - m - std::log(s);
}

template <typename T>
inline T entropy(const T* z, int A) {
  T m, s;
  maxAndSumExp(z, A, m, s);
  const T lse = m + std::log(s);
  T h = 0;
  for (int j = 0; j < A; ++j) {
    const T lp = z[j] - lse;
    h -= std::exp(lp) * lp;
  }
  return h;
}

/// d[j] += scale · ∂ log π(action)/∂z_j.
template <typename T>
inline void logProbGrad(const T* z, int A, int action, T scale, T* d) {
  T m, s;
  maxAndSumExp(z, A, m, s);
  for (int j = 0; j < A; ++j)
    d[j] += scale * ((j == action ? T(1) : T(0)) - std::exp(z[j] - m) / s);
}

/// d[j] += scale · ∂H/∂z_j.
template <typename T>
inline void entropyGrad(const T* z, int A, T scale, T* d) {
  T m, s;
  maxAndSumExp(z, A, m, s);
  const T lse = m + std::log(s);
  const T h = entropy(z, A);
  for (int j = 0; j < A; ++j) {
    const T lp = z[j] - lse;
    d[j] += scale * (-std::exp(lp) * (lp + h));
  }
}

/// Index of the largest logit among the available actions (avail[j] != 0; the first one on ties),
/// or argmaxAction(z, A) when `avail` is null: a task's action mask (train/task.h) at execution.
/// With no available action: 0. The one implementation: the policy node, the rollout collector and
/// the evaluator all call it, so a ROS team and the evaluator pick the same action from the same
/// logits.
template <typename T>
inline int maskedArgmaxAction(const T* z, const uint8_t* avail, int A);
/// Inverse-CDF sample over the available actions given a uniform u in [0, 1) (sampleAction
/// when `avail` is null): the robots' and the rollout collector's one implementation.
template <typename T>
inline int maskedSampleAction(const T* z, const uint8_t* avail, int A, double u);

/// Index of the largest logit (the first one on ties).
template <typename T>
inline int argmaxAction(const T* z, int A) {
  int best = 0;
  for (int j = 1; j < A; ++j)
    if (z[j] > z[best]) best = j;
  return best;
}

/// Inverse-CDF sample given a uniform u in [0, 1).
template <typename T>
inline int sampleAction(const T* z, int A, double u) {
  T m = z[0];
  for (int j = 1; j < A; ++j) m = std::max(m, z[j]);
  double s = 0;
  for (int j = 0; j < A; ++j) s += std::exp(static_cast<double>(z[j] - m));
  const double target = u * s;
  double acc = 0;
  for (int j = 0; j < A; ++j) {
    acc += std::exp(static_cast<double>(z[j] - m));
    if (target < acc) return j;
  }
  return A - 1;
}

template <typename T>
inline int maskedArgmaxAction(const T* z, const uint8_t* avail, int A) {
  if (!avail) return argmaxAction(z, A);
  int best = -1;
  for (int j = 0; j < A; ++j)
    if (avail[j] && (best < 0 || z[j] > z[best])) best = j;
  return best < 0 ? 0 : best;
}

template <typename T>
inline int maskedSampleAction(const T* z, const uint8_t* avail, int A, double u) {
  if (!avail) return sampleAction(z, A, u);
  const int best = maskedArgmaxAction(z, avail, A);
  const T m = z[best];
  double s = 0;
  for (int j = 0; j < A; ++j)
    if (avail[j]) s += std::exp(static_cast<double>(z[j] - m));
  const double target = u * s;
  double acc = 0;
  int last = best;
  for (int j = 0; j < A; ++j) {
    if (!avail[j]) continue;
    last = j;
    acc += std::exp(static_cast<double>(z[j] - m));
    if (target < acc) return j;
  }
  return last;
}

}  // namespace fcmnet
