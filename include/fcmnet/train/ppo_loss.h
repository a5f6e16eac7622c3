#pragma once
/// @file ppo_loss.h
/// PPO losses with analytic gradients, templated on the scalar type (float for training, double
/// for gradient checks). All reductions are means over the N samples given (robots folded in).
///
/// Policy (per sample j, with p = softmax(z_j), log π = log p[a_j], ρ = exp(log π - log π_old)):
///   L_clip = -(1/N) Σ_j min(ρ_j·A_j, clip(ρ_j, 1-ε, 1+ε)·A_j)
///   H      =  (1/N) Σ_j -Σ_k p_k log p_k
///   L      =  L_clip - c_H·H
/// The clipped term is taken (gradient zero) only when it is strictly smaller than the unclipped
/// one, i.e. A > 0 and ρ > 1+ε, or A < 0 and ρ < 1-ε; exactly at the boundary the gradient is the
/// unclipped one (as in PyTorch, whose clamp passes the gradient at its bounds).
///   ∂L_clip/∂z_jk = -(1/N)·A_j·ρ_j·(1[k = a_j] - p_k)   where not clipped, else 0
///   ∂H/∂z_jk      = -(1/N)·p_k·(log p_k + H_j)
///
/// Value (reference: 0.5·mean of the max of the unclipped and the clipped squared error):
///   V_c = V_old + clip(V - V_old, -ε_v, ε_v)
///   L_V = (1/N) Σ_j 0.5·max((V_j - R_j)², (V_c,j - R_j)²)
///   ∂L_V/∂V_j = (1/N)·(V_j - R_j) where the unclipped error is the max (ties included), else 0.
/// ε_v <= 0 turns value clipping off.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "fcmnet/core/parallel_for.h"
#include "fcmnet/train/masked_policy.h"

namespace fcmnet::train {

/// The most actions a policy has (ModelConfig::num_actions; 2c_vs_64zg has 70).
constexpr int kMaxActions = 128;

template <typename S>
struct PolicyLossStats {
  S loss = 0;           ///< L = L_clip - c_H·H
  S policy_loss = 0;    ///< L_clip
  S entropy = 0;        ///< mean entropy H [nats]
  S approx_kl = 0;      ///< mean of (ρ - 1) - log ρ (≥ 0, unbiased estimate of KL(old‖new))
  S clip_fraction = 0;  ///< fraction of samples with |ρ - 1| > ε
};

template <typename S>
struct ValueLossStats {
  S loss = 0;           ///< L_V
  S clip_fraction = 0;  ///< fraction of samples where the clipped error was taken
};

/// log-softmax of one row of `A` logits into `out` (numerically stable).
template <typename S>
inline void logSoftmax(const S* z, int A, S* out) {
  S m = z[0];
  for (int k = 1; k < A; ++k) m = z[k] > m ? z[k] : m;
  S sum = 0;
  for (int k = 0; k < A; ++k) sum += std::exp(z[k] - m);
  const S lse = m + std::log(sum);
  for (int k = 0; k < A; ++k) out[k] = z[k] - lse;
}

/// 1 / (the number of active samples): N without `active`, 0 when none is active.
template <typename S>
inline S inverseActiveCount(int N, const uint8_t* active) {
  int counted = N;
  if (active) {
    counted = 0;
    for (int j = 0; j < N; ++j) counted += active[j] ? 1 : 0;
  }
  return counted > 0 ? S(1) / S(counted) : S(0);
}

/// s + a·b rounded once where the target has FMA (as the compiler contracts `s += a * b`
/// there), else rounded twice: policyLoss's sums as the loss before masks had them.
template <typename S>
inline S fusedMulAdd(S a, S b, S s) {
#ifdef __FMA__
  return std::fma(a, b, s);
#else
  return a * b + s;
#endif
}

/// Clipped-surrogate policy loss and its gradient with respect to the logits.
/// @param logits [N][A]; actions [N] in [0, A); old_logp, adv [N].
/// @param dlogits [N][A], overwritten with ∂L/∂logits (may be null: loss only).
/// @param new_logp [N], optional output of log π(a_j) under `logits`.
/// @throw std::invalid_argument for N < 1, A < 1 (A <= kMaxActions) or an action out of range.
///
/// Masks (a task with available actions, train/task.h; both null for the path-finding arena):
/// with `avail` [N][A] (1 = available) the policy is the softmax over the available actions
/// alone (masked_policy.h): unavailable actions have probability 0, no entropy and a zero
/// gradient; with `active` [N] (0 = a dead agent's step) the inactive samples are left out, N
/// counts the active ones only and their gradient rows are 0 (no active sample: all zeros).
/// An action must be available.
template <typename S>
PolicyLossStats<S> policyLoss(int N, int A, const S* logits, const int32_t* actions,
                              const S* old_logp, const S* adv, S clip_ratio, S entropy_coef,
                              S* dlogits, S* new_logp = nullptr, const uint8_t* avail = nullptr,
                              const uint8_t* active = nullptr) {
  // One loss with and without masks: the masks enter only per row, by branches, so without them
  // (path-finding) every row takes the arithmetic of the loss before masks existed, in its order.
  // The three means are summed with fusedMulAdd: the unmasked loop alone had them contracted
  // into FMAs by the compiler, the branches of the masks keep it from doing so, and an unfused
  // sum moves metrics.csv's policy_loss and entropy in their last bits (the weights, whose
  // gradient has no such sum, do not move). The bitwise checks (docs/design.md §9) hold it.
  if (N < 1 || A < 1 || A > kMaxActions)
    throw std::invalid_argument("policyLoss: need N >= 1 and 1 <= A <= 128 (N=" +
                                std::to_string(N) + ", A=" + std::to_string(A) + ")");
  PolicyLossStats<S> st;
  const S inv_n = inverseActiveCount<S>(N, active);
  S lp[kMaxActions];
  for (int j = 0; j < N; ++j) {
    const S* z = logits + size_t(j) * A;
    const int a = actions[j];
    if (a < 0 || a >= A)
      throw std::invalid_argument("policyLoss: action " + std::to_string(a) + " of sample " +
                                  std::to_string(j) + " out of range [0, " + std::to_string(A) +
                                  ")");
    const uint8_t* av = avail ? avail + size_t(j) * A : nullptr;
    if (av && !av[a])
      throw std::invalid_argument("policyLoss: action " + std::to_string(a) + " of sample " +
                                  std::to_string(j) + " is not available");
    if (active && !active[j]) {
      if (new_logp) new_logp[j] = old_logp[j];
      if (dlogits) std::fill(dlogits + size_t(j) * A, dlogits + size_t(j + 1) * A, S(0));
      continue;
    }
    S h = 0;
    if (av) {
      maskedLogSoftmax(z, av, A, lp);
      for (int k = 0; k < A; ++k)
        if (av[k]) h -= std::exp(lp[k]) * lp[k];
    } else {
      logSoftmax(z, A, lp);
      for (int k = 0; k < A; ++k) h -= std::exp(lp[k]) * lp[k];
    }
    const S log_ratio = lp[a] - old_logp[j];
    const S ratio = std::exp(log_ratio);
    const S A_j = adv[j];
    const S lo = S(1) - clip_ratio, hi = S(1) + clip_ratio;
    const S clipped = ratio < lo ? lo : (ratio > hi ? hi : ratio);
    const bool use_clipped = (A_j > 0 && ratio > hi) || (A_j < 0 && ratio < lo);
    const S surr = use_clipped ? clipped * A_j : ratio * A_j;
    st.policy_loss = fusedMulAdd(-surr, inv_n, st.policy_loss);
    st.entropy = fusedMulAdd(h, inv_n, st.entropy);
    st.approx_kl = fusedMulAdd((ratio - S(1)) - log_ratio, inv_n, st.approx_kl);
    if (std::fabs(ratio - S(1)) > clip_ratio) st.clip_fraction += inv_n;
    if (new_logp) new_logp[j] = lp[a];
    if (dlogits) {
      S* g = dlogits + size_t(j) * A;
      // d(-surr)/d log π = -A·ρ where unclipped; d log π / d z_k = 1[k=a] - p_k.
      const S dlogpi = use_clipped ? S(0) : -A_j * ratio * inv_n;
      for (int k = 0; k < A; ++k) {
        if (av && !av[k]) {
          g[k] = 0;
          continue;
        }
        const S p = std::exp(lp[k]);
        g[k] = dlogpi * ((k == a ? S(1) : S(0)) - p);
        // -c·∂H/∂z = c·p_k·(log p_k + H) / N
        g[k] += entropy_coef * inv_n * p * (lp[k] + h);
      }
    }
  }
  st.loss = st.policy_loss - entropy_coef * st.entropy;
  return st;
}

/// Clipped value loss and its gradient with respect to the values.
/// @param values, old_values, returns [N]; dvalues [N] overwritten (may be null).
/// With `active` [N] (0 = a dead agent's step; null: all active) the inactive samples are left
/// out as in policyLoss (their dvalues 0).
template <typename S>
ValueLossStats<S> valueLoss(int N, const S* values, const S* old_values, const S* returns,
                            S clip_value, S* dvalues, const uint8_t* active = nullptr) {
  if (N < 1) throw std::invalid_argument("valueLoss: need N >= 1");
  ValueLossStats<S> st;
  const S inv_n = inverseActiveCount<S>(N, active);
  for (int j = 0; j < N; ++j) {
    if (active && !active[j]) {
      if (dvalues) dvalues[j] = 0;
      continue;
    }
    const S v = values[j];
    const S e1 = v - returns[j];
    S l = e1 * e1;
    bool use_clipped = false;
    if (clip_value > 0) {
      S dv = v - old_values[j];
      dv = dv < -clip_value ? -clip_value : (dv > clip_value ? clip_value : dv);
      const S e2 = old_values[j] + dv - returns[j];
      if (e2 * e2 > l) {
        l = e2 * e2;
        use_clipped = true;
      }
    }
    st.loss += S(0.5) * l * inv_n;
    if (use_clipped) st.clip_fraction += inv_n;
    if (dvalues) dvalues[j] = use_clipped ? S(0) : e1 * inv_n;
  }
  return st;
}

template <typename S>
struct ImitationLossStats {
  S loss = 0;        ///< coef · (1/M) Σ_j -log π(t_j), over the M samples with a target
  S agreement = 0;   ///< fraction of those samples whose argmax is the target
  int labelled = 0;  ///< M
};

/// *(ours)* Teacher-imitation (cross-entropy) term:
///   L_T = coef · (1/M) Σ_{j: t_j >= 0} -log softmax(z_j)[t_j],
///   ∂L_T/∂z_jk = coef · (1/M) · (p_k - 1[k = t_j]),
/// over the M samples whose target t_j is >= 0 (a negative target means "no label").
/// The gradient is *added* to `dlogits` (which may be null: loss only), so it composes with
/// policyLoss. @throw std::invalid_argument for N < 1, A out of [1, kMaxActions] or a target >= A.
template <typename S>
ImitationLossStats<S> imitationLoss(int N, int A, const S* logits, const int32_t* targets, S coef,
                                    S* dlogits) {
  if (N < 1 || A < 1 || A > kMaxActions)
    throw std::invalid_argument("imitationLoss: need N >= 1 and 1 <= A <= 128 (N=" +
                                std::to_string(N) + ", A=" + std::to_string(A) + ")");
  ImitationLossStats<S> st;
  for (int j = 0; j < N; ++j) {
    if (targets[j] >= A)
      throw std::invalid_argument("imitationLoss: target " + std::to_string(targets[j]) +
                                  " of sample " + std::to_string(j) + " out of range [0, " +
                                  std::to_string(A) + ")");
    if (targets[j] >= 0) ++st.labelled;
  }
  if (st.labelled == 0) return st;
  const S inv_m = S(1) / S(st.labelled);
  S lp[kMaxActions];
  for (int j = 0; j < N; ++j) {
    const int t = targets[j];
    if (t < 0) continue;
    const S* z = logits + size_t(j) * A;
    logSoftmax(z, A, lp);
    int best = 0;
    for (int k = 1; k < A; ++k) best = z[k] > z[best] ? k : best;
    st.loss -= coef * inv_m * lp[t];
    if (best == t) st.agreement += inv_m;
    if (dlogits) {
      S* g = dlogits + size_t(j) * A;
      for (int k = 0; k < A; ++k) g[k] += coef * inv_m * (std::exp(lp[k]) - (k == t ? S(1) : S(0)));
    }
  }
  return st;
}

template <typename S>
struct GoalProbeStats {
  S mse = 0;        ///< (1/N) Σ_j |W f_j + b - g_j|² [m²]
  S worst_mse = 0;  ///< the same over the rows of the worst robot index (j mod n) alone
};

/// *(ours)* Goal probe (ppo.goal_aux_coef): a linear head that reads robot j's goal g_j (2
/// values) from the features f_j the actor's head sees (ForwardArgs::features, F values):
///   L_G = (1/N) Σ_j |W f_j + b - g_j|²,   W [2][F], b [2].
/// Writes ∂L_G/∂W and ∂L_G/∂b into dW, db (overwritten) and, when d_feat is not null, *adds*
/// coef · ∂L_G/∂f_j = coef · (2/N) Wᵀ e_j to d_feat [N][F] (e_j = W f_j + b - g_j). Rows are
/// robot-major within a sample (j mod n is the robot). goals: row j's goal at goals + j·stride.
/// @throw std::invalid_argument for N < 1, n < 1, N not a multiple of n or F < 1.
template <typename S>
GoalProbeStats<S> goalProbeLoss(int N, int n, int F, const S* W, const S* b, const S* feat,
                                const S* goals, int stride, S coef, S* dW, S* db, S* d_feat) {
  if (N < 1 || n < 1 || N % n != 0 || F < 1)
    throw std::invalid_argument(
        "goalProbeLoss: need N >= 1 a multiple of n >= 1 and F >= 1 (N=" + std::to_string(N) +
        ", n=" + std::to_string(n) + ", F=" + std::to_string(F) + ")");
  GoalProbeStats<S> st;
  std::fill(dW, dW + size_t(2) * F, S(0));
  db[0] = db[1] = S(0);
  std::vector<S> per_robot(size_t(n), S(0));
  const S inv = S(1) / S(N), two = S(2) * inv;
  for (int j = 0; j < N; ++j) {
    const S* f = feat + size_t(j) * F;
    S e[2];
    for (int d = 0; d < 2; ++d) {
      S y = b[d];
      const S* w = W + size_t(d) * F;
      for (int k = 0; k < F; ++k) y += w[k] * f[k];
      e[d] = y - goals[size_t(j) * stride + d];
    }
    const S sq = e[0] * e[0] + e[1] * e[1];
    st.mse += sq * inv;
    per_robot[size_t(j % n)] += sq;
    for (int d = 0; d < 2; ++d) {
      S* gw = dW + size_t(d) * F;
      for (int k = 0; k < F; ++k) gw[k] += two * e[d] * f[k];
      db[d] += two * e[d];
    }
    if (d_feat) {
      S* g = d_feat + size_t(j) * F;
      for (int k = 0; k < F; ++k) g[k] += coef * two * (W[k] * e[0] + W[size_t(F) + k] * e[1]);
    }
  }
  const S rows = S(N / n);
  for (S v : per_robot) st.worst_mse = std::max(st.worst_mse, v / rows);
  return st;
}

/// goalProbeLoss with its per-row work (the rows' errors e_j, d_feat) over `pf`'s threads in
/// ranges of rows and ∂L_G/∂W in ranges of W's columns. Every sum over rows (the means, ∂L_G/∂b
/// and each entry of ∂L_G/∂W) still runs in row order with goalProbeLoss's expressions: the
/// result is the serial one bit for bit, whatever pf's threads. `scratch` (resized to 2N) holds
/// the errors between the phases.
template <typename S>
GoalProbeStats<S> goalProbeLoss(int N, int n, int F, const S* W, const S* b, const S* feat,
                                const S* goals, int stride, S coef, S* dW, S* db, S* d_feat,
                                const ParallelFor& pf, std::vector<S>& scratch) {
  if (N < 1 || n < 1 || N % n != 0 || F < 1)
    throw std::invalid_argument(
        "goalProbeLoss: need N >= 1 a multiple of n >= 1 and F >= 1 (N=" + std::to_string(N) +
        ", n=" + std::to_string(n) + ", F=" + std::to_string(F) + ")");
  GoalProbeStats<S> st;
  scratch.resize(size_t(2) * N);
  S* err = scratch.data();
  const S inv = S(1) / S(N), two = S(2) * inv;
  // Rows: the probe's outputs, their errors and the rows' feature gradients.
  parallelRanges(pf, size_t(N), 8, 1, [&](size_t j0, size_t j1) {
    for (size_t j = j0; j < j1; ++j) {
      const S* f = feat + j * F;
      S e[2];
      for (int d = 0; d < 2; ++d) {
        S y = b[d];
        const S* w = W + size_t(d) * F;
        for (int k = 0; k < F; ++k) y += w[k] * f[k];
        e[d] = y - goals[j * stride + d];
      }
      err[2 * j] = e[0];
      err[2 * j + 1] = e[1];
      if (d_feat) {
        S* g = d_feat + j * F;
        for (int k = 0; k < F; ++k) g[k] += coef * two * (W[k] * e[0] + W[size_t(F) + k] * e[1]);
      }
    }
  });
  // The means and ∂L_G/∂b: sums over the rows in order.
  std::vector<S> per_robot(size_t(n), S(0));
  db[0] = db[1] = S(0);
  for (int j = 0; j < N; ++j) {
    const S* e = err + size_t(2) * j;
    const S sq = e[0] * e[0] + e[1] * e[1];
    st.mse += sq * inv;
    per_robot[size_t(j % n)] += sq;
    for (int d = 0; d < 2; ++d) {
      // goalProbeLoss shares the product 2e/N with its dW loop, so the compiler does not fuse
      // it into db's sum (no FMA); volatile keeps this sum unfused too.
      const volatile S t = two * e[d];
      db[d] += t;
    }
  }
  // ∂L_G/∂W: each entry a sum over the rows in order, the columns split over the threads.
  parallelRanges(pf, size_t(F), 8, 16, [&](size_t k0, size_t k1) {
    for (int d = 0; d < 2; ++d) std::fill(dW + size_t(d) * F + k0, dW + size_t(d) * F + k1, S(0));
    for (int j = 0; j < N; ++j) {
      const S* f = feat + size_t(j) * F;
      const S* e = err + size_t(2) * j;
      for (int d = 0; d < 2; ++d) {
        S* gw = dW + size_t(d) * F;
        for (size_t k = k0; k < k1; ++k) gw[k] += two * e[d] * f[k];
      }
    }
  });
  const S rows = S(N / n);
  for (S v : per_robot) st.worst_mse = std::max(st.worst_mse, v / rows);
  return st;
}

/// In-place (x - mean) / (std + eps) with the population std (NumPy's default, as the
/// reference). N < 2 leaves a single value at 0. With `active` [N] (0 = a dead agent's step;
/// null: all active) the mean and the std are those of the active values alone and the inactive
/// ones are set to 0 (they carry no loss: policyLoss leaves them out), so a dead row's value
/// cannot move the living rows'; no active value leaves all at 0. Without `active` the
/// arithmetic is the unmasked one in its order (the path-finding runs stay bit for bit).
template <typename S>
void normalizeAdvantages(S* adv, size_t N, const uint8_t* active = nullptr, double eps = 1e-8) {
  if (N == 0) return;
  size_t counted = N;
  if (active) {
    counted = 0;
    for (size_t j = 0; j < N; ++j) counted += active[j] ? 1 : 0;
    if (counted == 0) {
      std::fill(adv, adv + N, S(0));
      return;
    }
  }
  double mean = 0;
  for (size_t j = 0; j < N; ++j)
    if (!active || active[j]) mean += double(adv[j]);
  mean /= double(counted);
  double var = 0;
  for (size_t j = 0; j < N; ++j)
    if (!active || active[j]) var += (double(adv[j]) - mean) * (double(adv[j]) - mean);
  const double inv = 1.0 / (std::sqrt(var / double(counted)) + eps);
  for (size_t j = 0; j < N; ++j)
    adv[j] = (!active || active[j]) ? static_cast<S>((double(adv[j]) - mean) * inv) : S(0);
}

}  // namespace fcmnet::train
