#pragma once
/// @file masked_policy.h
/// The categorical policy over the available actions only (a task with action masks, train/task.h):
/// with M the available set (avail[j] != 0),
///   π(a) = exp(z_a) / Σ_{j∈M} exp(z_j) for a ∈ M, 0 otherwise;  H = -Σ_{j∈M} π_j log π_j.
/// The logits of unavailable actions take no part (as SMAC's MAPPO sets them to -1e10). Without a
/// mask the plain functions of core/policy.h apply. Every function needs one available action.

#include <cmath>
#include <cstdint>

namespace fcmnet::train {

/// m = max over M of z, s = Σ_{j∈M} exp(z_j - m).
template <typename T>
inline void maskedMaxAndSumExp(const T* z, const uint8_t* avail, int A, T& m, T& s) {
  bool any = false;
  m = 0;
  for (int j = 0; j < A; ++j)
    if (avail[j] && (!any || z[j] > m)) m = z[j], any = true;
  s = 0;
  for (int j = 0; j < A; ++j)
    if (avail[j]) s += std::exp(z[j] - m);
}

/// Inverse-CDF sample over M given a uniform u in [0, 1).
template <typename T>
inline int maskedSampleAction(const T* z, const uint8_t* avail, int A, double u) {
  T m, s_unused;
  maskedMaxAndSumExp(z, avail, A, m, s_unused);
  double s = 0;
  for (int j = 0; j < A; ++j)
    if (avail[j]) s += std::exp(static_cast<double>(z[j] - m));
  const double target = u * s;
  double acc = 0;
  int last = 0;
  for (int j = 0; j < A; ++j) {
    if (!avail[j]) continue;
    last = j;
    acc += std::exp(static_cast<double>(z[j] - m));
    if (target < acc) return j;
  }
  return last;
}

/// log π(a) over M (-inf for an unavailable a).
template <typename T>
inline T maskedLogProb(const T* z, const uint8_t* avail, int A, int a) {
  if (!avail[a]) return -INFINITY;
  T m, s;
  maskedMaxAndSumExp(z, avail, A, m, s);
  return z[a] - m - std::log(s);
}

/// out[j] = log π(j) over M, and -inf for j ∉ M.
template <typename T>
inline void maskedLogSoftmax(const T* z, const uint8_t* avail, int A, T* out) {
  T m, s;
  maskedMaxAndSumExp(z, avail, A, m, s);
  const T lse = m + std::log(s);
  for (int j = 0; j < A; ++j) out[j] = avail[j] ? z[j] - lse : T(-INFINITY);
}

/// The available action with the largest logit (the first on ties): greedy evaluation.
template <typename T>
inline int maskedArgmax(const T* z, const uint8_t* avail, int A) {
  int best = -1;
  for (int j = 0; j < A; ++j)
    if (avail[j] && (best < 0 || z[j] > z[best])) best = j;
  return best < 0 ? 0 : best;
}

}  // namespace fcmnet::train
