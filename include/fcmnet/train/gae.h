#pragma once
/// @file gae.h
/// Generalised advantage estimation per robot (Schulman et al. 2016), on flat arrays.
///
/// Layout: index [t][e][i] = (t·E + e)·n + i for T steps, E arenas, n robots; episodes end per
/// arena, so `dones` and `timeouts` are [t][e] = t·E + e.
///
/// Convention: `dones[t][e] = 1` means the transition taken at step t ended the episode (the
/// arena was reset after it; the observation stored at t+1 belongs to a new episode).
/// `timeouts[t][e] = 1` marks the done steps that ended by the time limit rather than by success.
/// With V_next(t) = values[t+1] (or `last_values` for t = T-1, the value of the state after the
/// last stored step):
///
///   δ_t = r_t + γ·(1 - done_t)·V_next(t) - V(s_t)             (reference, docs/design.md §4)
///   δ_t = r_t + γ·V(s'_t) - V(s_t)   at a time-out when bootstrap_timeouts, with V(s'_t) =
///         terminal_values[t][e][i], the value of the state the time-out cut off (before reset)
///   A_t = δ_t + γ·λ·(1 - done_t)·A_{t+1}     (never across an episode boundary),  R_t = A_t + V_t
///
/// Sums are accumulated in double.

#include <cstdint>

namespace fcmnet::train {

struct GaeParams {
  double gamma = 0.99;              ///< discount per step
  double lambda = 0.95;             ///< GAE λ
  bool bootstrap_timeouts = false;  ///< *(ours)* bootstrap through time-limit ends
};

/// Computes advantages and returns, both [T][E][n].
/// @param rewards, values [T][E][n]; dones, timeouts [T][E] (timeouts may be null unless
///   `p.bootstrap_timeouts`); terminal_values [T][E][n], read only where a time-out is
///   bootstrapped (may be null otherwise); last_values [E][n].
/// @throw std::invalid_argument when a needed array is null or a dimension is not positive.
void computeGae(int T, int E, int n, const float* rewards, const float* values,
                const uint8_t* dones, const uint8_t* timeouts, const float* terminal_values,
                const float* last_values, const GaeParams& p, float* advantages, float* returns);

}  // namespace fcmnet::train
