#pragma once
/// @file numeric_guard.h
/// NaN/Inf checks for flat arrays, and a counter of consecutive bad updates: the trainer skips an
/// update whose loss or gradients are not finite and stops after K such updates in a row.

#include <cmath>
#include <cstddef>
#include <string>

namespace fcmnet::train {

/// Number of NaN or ±Inf entries of x[0..n).
template <typename S>
size_t countNonFinite(const S* x, size_t n) {
  size_t bad = 0;
  for (size_t i = 0; i < n; ++i) bad += !std::isfinite(x[i]);
  return bad;
}

/// True when every entry of x[0..n) is finite.
template <typename S>
bool allFinite(const S* x, size_t n) {
  for (size_t i = 0; i < n; ++i)
    if (!std::isfinite(x[i])) return false;
  return true;
}

/// Counts consecutive non-finite updates.
class NonFiniteGuard {
 public:
  /// @param max_consecutive K: shouldStop() becomes true after K bad updates in a row (K >= 1).
  explicit NonFiniteGuard(int max_consecutive) : max_(max_consecutive < 1 ? 1 : max_consecutive) {}

  /// Records one update; returns `ok` (true: apply the update, false: skip it).
  bool record(bool ok) {
    if (ok) {
      consecutive_ = 0;
    } else {
      ++consecutive_;
      ++total_;
    }
    return ok;
  }
  bool shouldStop() const { return consecutive_ >= max_; }
  int consecutive() const { return consecutive_; }
  long total() const { return total_; }
  std::string describe() const {
    return std::to_string(consecutive_) + " consecutive non-finite updates (limit " +
           std::to_string(max_) + ", " + std::to_string(total_) + " in all)";
  }

 private:
  int max_;
  int consecutive_ = 0;
  long total_ = 0;
};

}  // namespace fcmnet::train
