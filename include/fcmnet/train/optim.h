#pragma once
/// @file optim.h
/// Adam with PyTorch's semantics, global-norm gradient clipping and a linear schedule, on flat
/// float arrays (one array per network: parameters, gradients and optimiser state are separate).

#include <cstddef>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "fcmnet/core/parallel_for.h"

namespace fcmnet::train {

struct AdamOptions {
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-5;  ///< docs/design.md §4 (PyTorch's default is 1e-8)
};

/// Adam (Kingma & Ba), as torch.optim.Adam (no weight decay, no amsgrad), state in float:
///   t ← t + 1;  m ← β1·m + (1-β1)·g;  v ← β2·v + (1-β2)·g²
///   θ ← θ - (lr / (1-β1^t)) · m / (sqrt(v) / sqrt(1-β2^t) + eps)
class Adam {
 public:
  Adam() = default;
  Adam(size_t num_params, const AdamOptions& opts = {});

  /// One update of `params` [size()] with `grads` [size()] at learning rate `lr`.
  void step(float* params, const float* grads, double lr);
  /// The same update with the parameters cut into ranges that `pf` runs (each entry is computed
  /// as step() computes it: the result does not depend on pf's threads). When `grad_scale` is
  /// not null, grads[i] is first multiplied by *grad_scale in place (global-norm clipping).
  void step(float* params, float* grads, double lr, const ParallelFor& pf,
            const float* grad_scale = nullptr);

  /// step() in two parts: beginStep advances t and returns the step's constants, applyStep
  /// updates entries [i0, i1) with them (exactly as step() does).
  struct StepConstants {
    float b1, b2, omb1, omb2, step_size, inv_bc2_sqrt, eps;
  };
  StepConstants beginStep(double lr);
  void applyStep(const StepConstants& k, float* params, const float* grads, size_t i0, size_t i1);

  size_t size() const { return m_.size(); }
  int64_t stepCount() const { return t_; }
  const AdamOptions& options() const { return opts_; }
  const std::vector<float>& firstMoment() const { return m_; }
  const std::vector<float>& secondMoment() const { return v_; }

  /// Serialised state (size, t, betas, eps, m, v) for checkpoints.
  std::string saveState() const;
  /// Restores saveState() output. @throw std::runtime_error when it is malformed or its size
  /// differs from this optimiser's (names both sizes).
  void loadState(const std::string& bytes);

 private:
  AdamOptions opts_;
  int64_t t_ = 0;
  std::vector<float> m_, v_;
};

/// sqrt(Σ g²) over all arrays, accumulated in double.
double globalNorm(const std::vector<std::pair<const float*, size_t>>& arrays);

/// Global-norm clipping as torch.nn.utils.clip_grad_norm_: when the norm exceeds `max_norm`,
/// every gradient is scaled by max_norm / (norm + 1e-6). Returns the norm before clipping.
/// A non-finite norm leaves the gradients untouched (the caller skips such an update);
/// max_norm <= 0 only measures.
double clipGradNorm(const std::vector<std::pair<float*, size_t>>& arrays, double max_norm);
inline double clipGradNorm(float* grads, size_t n, double max_norm) {
  return clipGradNorm({{grads, n}}, max_norm);
}
/// The factor clipGradNorm scales the gradients by for this pre-clip `norm`, or 1 when it leaves
/// them alone (norm not above max_norm, max_norm <= 0, or a non-finite norm); `clips` says which.
float clipScale(double norm, double max_norm, bool* clips);

/// Linear interpolation from `start` (step 0) to `end` (step >= total), clamped.
double linearSchedule(double start, double end, int64_t step, int64_t total);

}  // namespace fcmnet::train
