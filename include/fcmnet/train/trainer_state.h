#pragma once
/// @file trainer_state.h
/// What a training run learns and counts (TrainerState), how it goes into a checkpoint and comes
/// back (checkpointOf / restoreState), and the run directory's files (RunDirectory: options,
/// checkpoints, the newest weights, snapshots).

#include <cstdint>
#include <iosfwd>
#include <optional>
#include <string>

#include "fcmnet/core/model_config.h"
#include "fcmnet/core/parameters.h"
#include "fcmnet/core/random.h"
#include "fcmnet/train/checkpoint.h"
#include "fcmnet/train/curriculum.h"
#include "fcmnet/train/learner.h"
#include "fcmnet/train/numeric_guard.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/value_norm.h"

namespace fcmnet::train {

/// Everything a run learns and counts: with the options and the experience source's state, what
/// a checkpoint holds, so that a resumed run continues exactly.
struct TrainerState {
  TrainedNetwork actor, critic;
  GoalProbe goal_probe;
  Rng rng;  ///< shuffles the minibatches
  ValueNormalizer vnorm;
  NonFiniteGuard guard;
  RecentEpisodes recent;
  Curriculum curriculum;
  int64_t update = 0;            ///< updates done
  int64_t env_steps = 0;         ///< team steps done (E·T per update)
  int64_t last_eval_steps = -1;  ///< env steps at the last evaluation (-1: none yet)
  double last_eval_length = 0;   ///< its mean episode length [steps]
  double wall_offset_s = 0;      ///< wall time before this process (a resumed run's) [s]

  /// A fresh run of `opts`: networks of these specs initialised from run.seed, zero probe with
  /// `features` inputs, the RNG, normaliser, guard and curriculum from the options.
  TrainerState(const TrainOptions& opts, const NetworkSpec& actor_spec,
               const NetworkSpec& critic_spec);
};

/// The checkpoint of a run: its options, `s` (its wall time `elapsed_s`), and the experience
/// source's `source_state`.
Checkpoint checkpointOf(const TrainOptions& opts, const TrainerState& s, double elapsed_s,
                        const std::string& source_state);
/// Restores `s` from `c`. Returns the experience source's saved state ("" when `c` has none:
/// the source then starts fresh episodes).
/// @throw ConfigError when the checkpoint's model differs from `opts`' (the binarizer aside),
/// CheckpointError for blobs of the wrong size.
std::string restoreState(const Checkpoint& c, const TrainOptions& opts, TrainerState& s);

/// A run directory (docs/training.md, "The run directory"): options.yaml, checkpoints/ (the
/// newest run.keep_checkpoints), weights.safetensors, snapshots/. Every file is written
/// atomically.
class RunDirectory {
 public:
  /// Creates `dir` and checkpoints/ if needed and removes the temporaries a killed writer left
  /// there and in snapshots/, with a warning on `log` naming each.
  RunDirectory(const std::string& dir, int keep_checkpoints, std::ostream* log);

  const std::string& path() const { return dir_; }
  bool hasCheckpoints() const;
  /// The newest loadable checkpoint (older ones when it is corrupted, with warnings on `log`).
  std::optional<CheckpointDir::Loaded> loadLatest(std::ostream* log) const;
  /// Writes `c` as checkpoint `update`. Returns its path.
  std::string saveCheckpoint(const Checkpoint& c, int64_t update);
  void writeOptions(const TrainOptions& opts);
  /// weights.safetensors: the actor and, when given, the critic.
  void writeWeights(const ModelConfig& cfg, const Parameters<float>& actor,
                    const Parameters<float>* critic);
  /// snapshots/update_NNNNNN.safetensors: the actor. Returns its path.
  std::string writeSnapshot(const ModelConfig& cfg, const Parameters<float>& actor, int64_t update);

 private:
  std::string dir_;
  CheckpointDir checkpoints_;
};

}  // namespace fcmnet::train
