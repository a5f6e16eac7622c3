#pragma once
/// @file trainer.h
/// MAPPO training of FCMNet (docs/design.md §4): the loop of the algorithm over its parts.
///
/// One update: the experience source collects T steps in each of E arenas with the batched actor
/// and critic (actions sampled with the counter-based uniform of (seed, episode, step, robot);
/// everything random inside the actor keyed by the same StepKey, so the training forward of a
/// sample repeats the acting forward exactly); the learner runs GAE per robot, then `epochs`
/// passes of `minibatches` shuffled minibatches of single team steps, each fed the self-memory
/// recorded while acting (no BPTT), per network: loss, backward, NaN/Inf guard, global-norm
/// clipping, Adam. Then, as configured: greedy evaluation, the curriculum, the metrics row and
/// progress line, checkpoints, snapshots and the plot.
///
/// The parts: ExperienceSource (experience_source.h: the arenas, behind a narrow interface),
/// PpoLearner (learner.h), evaluateGreedy (evaluator.h), RunLog (run_log.h: metrics.csv,
/// progress, the plot), TrainerState and RunDirectory (trainer_state.h: what a checkpoint holds,
/// the run directory's files), Curriculum and RecentEpisodes (curriculum.h).
///
/// Run directory: options.yaml (effective options), metrics.csv, learning_curve.png,
/// checkpoints/ckpt_NNNNNN.bin + checkpoints/latest, weights.safetensors (the newest weights),
/// snapshots/update_NNNNNN.safetensors (the actor, with run.snapshot_every_updates).
///
/// Resume restores the learner exactly (weights, both Adam states, shuffling RNG, value
/// normaliser, counters, curriculum radius) and the arenas and acting memory where the checkpoint
/// left them, so a resumed run on one thread equals the uninterrupted one.

#include <atomic>
#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "fcmnet/core/model_config.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/parameters.h"
#include "fcmnet/train/evaluator.h"
#include "fcmnet/train/experience_source.h"
#include "fcmnet/train/learner.h"
#include "fcmnet/train/rollout.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/run_config.h"
#include "fcmnet/train/run_log.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/trainer_state.h"
#include "fcmnet/train/update_stats.h"
#include "fcmnet/train/value_norm.h"

namespace fcmnet {
struct WeightsFile;
}

namespace fcmnet::train {

class Trainer {
 public:
  /// Sets up a run in `run_dir` (created if needed). With `resume`, restores the newest loadable
  /// checkpoint of run_dir/checkpoints (falling back to older ones, with warnings on `log`); its
  /// model section must equal `opts.model`.
  /// @throw ConfigError, CheckpointError or std::runtime_error.
  Trainer(const TrainOptions& opts, const std::string& run_dir, bool resume,
          std::ostream* log = nullptr);
  ~Trainer();
  Trainer(const Trainer&) = delete;
  Trainer& operator=(const Trainer&) = delete;

  /// The options stored in the newest checkpoint of `run_dir`, with `overrides` applied.
  /// @throw CheckpointError when there is none.
  static TrainOptions resumeOptions(const std::string& run_dir,
                                    const std::vector<std::string>& overrides);

  /// Warm start *(ours)*: copies every tensor of `w` whose name and shape this run's actor (and,
  /// when the file holds one, critic) also has over the fresh initialisation; the others (e.g. a
  /// binarized model's codecs when `w` is real-valued) keep their initial values. Only before the
  /// first update. Returns one line saying what was copied and what was not.
  /// @throw std::logic_error after the first update; std::invalid_argument when no actor tensor
  /// matches.
  std::string initFrom(const WeightsFile& w);

  /// Updates until run.total_steps or requestStop(); then a final checkpoint, weights and plot.
  /// @throw std::runtime_error after run.max_nonfinite_updates bad updates in a row.
  void run();
  /// One update (collect, learn, evaluate when due, log, checkpoint when due).
  /// Returns false when total_steps is reached.
  bool step();
  /// One update like step(), from experience collected elsewhere (rollout workers, aggregate
  /// mode) instead of the trainer's own arenas: `experience` must have rolloutShape(); its
  /// values, terminal and last values are the behaviour critic's raw values and its log-probs
  /// the behaviour policy's (the PPO ratio is taken against them). `info` carries the finished
  /// episodes, distances and collection time (info.seconds counts as collection time). Given
  /// the experience step() would collect, the update is bitwise the same as step()'s.
  /// Returns false when total_steps is reached (then nothing is learnt).
  /// @throw std::invalid_argument for experience of another shape.
  bool stepWith(const RolloutStorage& experience, const CollectInfo& info);
  /// What run() does when it ends: the final checkpoint, weights and learning-curve plot (for a
  /// caller that drives step() / stepWith() itself).
  void finish();
  /// Thread-safe; run() returns after the current update.
  void requestStop() { stop_ = true; }
  /// Writes the actor to snapshots/update_NNNNNN.safetensors (actor-only, atomically) now: what
  /// run.snapshot_every_updates writes. Returns the file's path.
  std::string saveSnapshot();
  /// Writes a checkpoint (and weights.safetensors) now. Returns the checkpoint's path.
  std::string saveCheckpoint();
  /// Runs an evaluation with the run's options (eval seed fixed per run).
  EvalResult evaluate(int episodes);

  /// Called after every update with its statistics (e.g. to publish weights).
  std::function<void(const UpdateStats&)> on_update;

  const TrainOptions& options() const { return opts_; }
  const ModelConfig& modelConfig() const { return cfg_; }
  const Parameters<float>& actorParams() const { return state_.actor.params; }
  const Parameters<float>& criticParams() const { return state_.critic.params; }
  const Adam& actorAdam() const { return state_.actor.adam; }
  const UpdateStats& lastStats() const { return last_; }
  int64_t updates() const { return state_.update; }
  int64_t envSteps() const { return state_.env_steps; }
  double successRadius() const { return state_.curriculum.radius(); }
  /// The value normaliser (used only with ppo.value_normalization).
  const ValueNormalizer& valueNormalizer() const { return state_.vnorm; }
  /// The shape of one update's experience (T = ppo.rollout_steps, E = ppo.num_arenas).
  const RolloutShape& rolloutShape() const { return storage_.shape(); }
  /// The experience of the last update (its advantages and returns as computed by it).
  const RolloutStorage& lastRollout() const { return storage_; }

 private:
  /// The update after its experience is in storage_: bookkeeping, learning, evaluation, the
  /// curriculum, the metrics row, checkpoints, snapshots and the plot when due.
  bool update(const CollectInfo& info, double t0, double collect_seconds);
  /// This update's bit-dropout probability (ppo.bit_dropout_keep / _steps; 0 when off).
  double bitDropProb() const;
  /// The training episodes that ended during the collection, into the window and the curriculum.
  void recordEpisodes(const CollectInfo& info);
  /// The greedy evaluation, at the first update and then every run.eval_interval_steps.
  void evaluateWhenDue(UpdateStats& st);
  /// The curriculum's next radius when the team is ready for it; then fresh arenas.
  void shrinkRadiusWhenDue();
  /// The update's counters, training-episode means and timings into `st`.
  void completeStats(UpdateStats& st, double t0) const;
  /// Checkpoint, snapshot and plot, each when its interval says.
  void saveWhenDue();
  double elapsed() const;

  TrainOptions opts_;
  ModelConfig cfg_;
  NetworkSpec actor_spec_, critic_spec_;
  TrainerState state_;
  std::unique_ptr<ExperienceSource> source_;  // the embedded mode's arenas
  std::unique_ptr<PpoLearner> learner_;
  RolloutStorage storage_;
  std::unique_ptr<RunDirectory> dir_;
  std::unique_ptr<RunLog> log_;
  double start_time_ = 0;
  UpdateStats last_;
  std::atomic<bool> stop_{false};
};

}  // namespace fcmnet::train
