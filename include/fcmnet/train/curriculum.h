#pragma once
/// @file curriculum.h
/// The training episodes' bookkeeping: the window of recent episodes that metrics.csv reports,
/// and the success-radius curriculum (curriculum.*, docs/training.md) that widens the radius at
/// first and shrinks it each time the team succeeds often enough.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <string>
#include <utility>

#include "fcmnet/train/train_options.h"

namespace fcmnet::train {

/// The last `capacity` finished training episodes (length, success) and how many ever finished.
class RecentEpisodes {
 public:
  explicit RecentEpisodes(size_t capacity = 100) : capacity_(capacity) {}
  void record(int length, bool success);
  /// Training episodes finished so far (across a resume).
  int64_t total() const { return total_; }
  bool empty() const { return window_.empty(); }
  /// Mean length [steps] and success rate over the window (NaN when it is empty).
  double meanLength() const;
  double successRate() const;
  /// The window's bytes (two int32 per episode) and the total, for a checkpoint.
  std::string saveWindow() const;
  /// @throw std::invalid_argument for bytes that are not whole episodes.
  void restore(const std::string& window, int64_t total);

 private:
  size_t capacity_;
  std::deque<std::pair<int, bool>> window_;
  int64_t total_ = 0;
};

/// The success-radius curriculum. Off (curriculum.enabled = false): the radius is the arena's
/// success radius throughout. On: it starts at curriculum.start_radius_m and, once the last
/// curriculum.window_episodes episodes succeeded at least curriculum.success_threshold of the
/// time, shrinks by curriculum.shrink_factor (never below the arena's radius) and the window
/// starts afresh.
class Curriculum {
 public:
  Curriculum(const CurriculumSection& c, double final_radius_m);
  /// The success radius training episodes are judged by now [m].
  double radius() const { return radius_; }
  void record(bool success);
  /// Shrinks the radius when the window says so; true when it did (the arenas must then be
  /// rebuilt with the new radius).
  bool maybeShrink();
  /// The window's bytes (one per episode), for a checkpoint.
  std::string saveWindow() const;
  void restore(double radius_m, const std::string& window);

 private:
  CurriculumSection c_;
  double final_radius_ = 0, radius_ = 0;
  std::deque<bool> window_;
};

}  // namespace fcmnet::train
