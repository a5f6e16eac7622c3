#pragma once
/// @file masked_policy.h
/// The categorical policy over the available actions only (a task with action masks, train/task.h):
/// with M the available set (avail[j] != 0),
///   π(a) = exp(z_a) / Σ_{j∈M} exp(z_j) for a ∈ M, 0 otherwise;  H = -Σ_{j∈M} π_j log π_j.
/// The logits of unavailable actions take no part (as SMAC's MAPPO sets them to -1e10). Without a
/// mask the plain functions of core/policy.h apply. Every function needs one available action.
/// Choosing an action under a mask (greedy or sampled) has one implementation, serving the robots
/// and the trainer alike: fcmnet::maskedArgmaxAction and fcmnet::maskedSampleAction of
/// core/policy.h.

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

}  // namespace fcmnet::train
