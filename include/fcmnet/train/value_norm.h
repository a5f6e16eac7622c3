#pragma once
/// @file value_norm.h
/// *(ours)* Running normalisation of the critic's targets (MAPPO's ValueNorm): the critic learns
/// (R - μ) / σ; GAE uses σ·V + μ. Debiased exponential moments with decay β:
///   m1 ← β·m1 + (1-β)·mean(x);  m2 ← β·m2 + (1-β)·mean(x²);  d ← β·d + (1-β)
///   μ = m1 / max(d, 1e-5);  σ² = max(m2 / max(d, 1e-5) - μ², 1e-2)

#include <cstddef>
#include <cstdint>
#include <string>

namespace fcmnet::train {

class ValueNormalizer {
 public:
  explicit ValueNormalizer(double beta = 0.99999) : beta_(beta) {}

  /// Folds a batch of raw targets into the running moments. With `active` (n flags, or null
  /// for all), only the targets whose flag is nonzero count: the batch's means are over those
  /// alone (SMAC's dead agents' rows are left out, as from the advantage statistics); a batch
  /// with none leaves the moments as they were. An all-ones `active` is no mask, bit for bit.
  void update(const float* x, size_t n, const uint8_t* active = nullptr);
  double mean() const;
  double stddev() const;
  /// In place: x ← (x - μ) / σ.
  void normalize(float* x, size_t n) const;
  /// In place: x ← σ·x + μ.
  void denormalize(float* x, size_t n) const;

  std::string saveState() const;
  /// @throw std::runtime_error when `bytes` is not a saveState() output.
  void loadState(const std::string& bytes);

 private:
  double beta_;
  double m1_ = 0, m2_ = 0, debias_ = 0;
};

}  // namespace fcmnet::train
