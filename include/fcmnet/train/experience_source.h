#pragma once
/// @file experience_source.h
/// Where a Trainer's experience comes from: the narrow interface between the training loop and an
/// environment. The loop asks it for fresh episodes, for one update's rollout with the current
/// networks, and for its state (so a resumed run continues exactly); it never sees the arenas.
/// Its implementation is RolloutCollector over the run's task (arenaExperience: train/task.h,
/// the path-finding arenas or a SMAC map, as `task:` says).

#include <cstdint>
#include <memory>
#include <string>

#include "fcmnet/core/parameters.h"
#include "fcmnet/train/rollout.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/value_norm.h"

namespace fcmnet::train {

class ExperienceSource {
 public:
  virtual ~ExperienceSource() = default;
  /// Starts fresh episodes everywhere, seeded `seed`, judged by success radius
  /// `success_radius_m` [m] (the curriculum's); zeroes the acting memory.
  virtual void restart(double success_radius_m, uint64_t seed) = 0;
  /// Bit dropout of the actor's messages while acting (ppo.bit_dropout_keep): bits `from`..
  /// dropped with probability `prob`.
  virtual void setBitDrop(int from, double prob) = 0;
  /// One update's experience, acting with `actor` and valuing with `critic` (raw values through
  /// `vnorm`), into `out` (rolloutShapeFor's shape); what else it measured into `info`.
  virtual void collect(const Parameters<float>& actor, const Parameters<float>& critic,
                       const ValueNormalizer& vnorm, RolloutStorage* out, CollectInfo* info) = 0;
  /// The complete state (episodes in progress, acting memory), and its restoration into a source
  /// of the same options: the next collect() continues bit-exactly.
  virtual std::string saveState() const = 0;
  virtual void restoreState(const std::string& bytes) = 0;
};

/// `arenas` copies of the run's task (makeTask) on `threads` threads (RolloutCollector), keys
/// seeded run.seed.
std::unique_ptr<ExperienceSource> arenaExperience(const TrainOptions& opts, int arenas,
                                                  int threads);

}  // namespace fcmnet::train
