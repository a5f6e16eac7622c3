#pragma once
/// @file trainer.h
/// MAPPO training of FCMNet on vectorized arenas (docs/design.md §4), and greedy evaluation.
///
/// One update: collect T steps in each of E arenas with the batched actor and critic (actions
/// sampled with the counter-based uniform of (seed, episode, step, robot); everything random inside
/// the actor keyed by the same StepKey, so the training forward of a sample repeats the acting
/// forward exactly), GAE per robot, then `epochs` passes of `minibatches` shuffled minibatches of
/// single team steps, each fed the self-memory recorded while acting (no BPTT); per network:
/// loss, backward, NaN/Inf guard, global-norm clipping, Adam. Evaluation, metrics, progress,
/// checkpoints as configured.
///
/// Run directory: options.yaml (effective options), metrics.csv, learning_curve.png,
/// checkpoints/ckpt_NNNNNN.bin + checkpoints/latest, weights.safetensors (the newest weights),
/// snapshots/update_NNNNNN.safetensors (the actor, with run.snapshot_every_updates).
///
/// Resume restores the learner exactly (weights, both Adam states, shuffling RNG, value
/// normaliser, counters, curriculum radius); the arenas start fresh episodes, seeded from
/// (seed, update), since their Bullet state is not saved.

#include <atomic>
#include <cstdint>
#include <deque>
#include <functional>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/model_config.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/parameters.h"
#include "fcmnet/sim/arena.h"
#include "fcmnet/train/checkpoint.h"
#include "fcmnet/train/metrics.h"
#include "fcmnet/train/numeric_guard.h"
#include "fcmnet/train/optim.h"
#include "fcmnet/train/ppo_update.h"
#include "fcmnet/train/rollout.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/value_norm.h"

namespace fcmnet {
struct WeightsFile;
}

namespace fcmnet::train {

/// The model configuration of a run.
ModelConfig modelConfigFrom(const TrainOptions& o);
/// The arena options of a run, with the given success radius (curriculum) [m].
sim::ArenaOptions arenaOptionsFrom(const TrainOptions& o, double success_radius_m);

struct EvalResult {
  double mean_length = 0;    ///< mean episode length [steps] (time-outs count max_steps)
  double success_rate = 0;   ///< fraction of episodes solved
  double mean_return = 0;    ///< mean over episodes of the summed mean-over-robots reward
  std::vector<int> lengths;  ///< per episode
  std::vector<bool> success;
  std::vector<double> returns;
  /// Per episode and robot (row-major, episodes x n): the step at which the robot entered its
  /// success radius for the last time (0 if it never left it); -1 in episodes not solved. The
  /// largest entry of a solved episode is its length; the robots holding it arrived last.
  std::vector<int> arrivals;
};

/// Greedy evaluation: `episodes` episodes, one per arena of a VecArena seeded `seed`; actions are
/// the argmax of the logits; binarized messages take the model's own binarizer
/// (config.binarizer: sign, or bits sampled from the StepKeys as in training), and message loss
/// (config.loss_prob) is applied as in execution, drawn from the StepKeys (seed, episode id, step).
/// @throw std::invalid_argument when `actor` does not match the config's actor layout.
EvalResult evaluateGreedy(const ModelConfig& config, const Parameters<float>& actor,
                          const sim::ArenaOptions& arena, int episodes, uint64_t seed, int threads);

/// What one update measured (one metrics.csv row).
struct UpdateStats {
  int64_t update = 0;
  int64_t env_steps = 0;            ///< team steps so far (E·T per update)
  double wall_time_s = 0;           ///< including the time before a resume
  double steps_per_s = 0;           ///< of this update (collection + learning)
  double train_episode_length = 0;  ///< mean of the last 100 finished training episodes (NaN: none)
  double train_success_rate = 0;    ///< over the same episodes
  int64_t episodes = 0;             ///< training episodes finished so far
  double eval_episode_length = 0;   ///< NaN when no evaluation ran this update
  double eval_success_rate = 0;     ///< NaN when no evaluation ran this update
  double mean_sq_dist = 0;          ///< mean over steps and robots of d_i = |p_i - g_i|² [m²]
  double policy_loss = 0, value_loss = 0, entropy = 0, approx_kl = 0, clip_fraction = 0;
  double actor_grad_norm = 0, critic_grad_norm = 0;  ///< mean pre-clip norms
  /// max |ρ - 1| over the first minibatch of the first epoch (before any step): should be ~1e-6,
  /// because the training forward repeats the acting forward (same keys, same memory).
  double first_ratio_deviation = 0;
  double actor_lr = 0, critic_lr = 0, entropy_coef = 0;
  double success_radius_m = 0;
  int skipped_minibatches = 0;  ///< minibatches skipped for NaN/Inf (per network, summed)
  double update_seconds = 0;
  double collect_seconds = 0;  ///< rollout collection (acting + arenas)
  double learn_seconds = 0;    ///< GAE + PPO epochs
  double eval_seconds = 0;     ///< greedy evaluation (0 when none ran)
  double arena_seconds = 0;    ///< part of collect_seconds spent stepping the arenas (physics)
  double teacher_coef = 0;     ///< weight of the oracle-imitation term this update (0 = off)
  double teacher_loss = 0;     ///< mean cross-entropy -log π(a_oracle) (without the weight)
  /// fraction of training samples whose greedy (argmax) action is the oracle's: a diagnostic of
  /// how close the team is to the privileged controller, measured with or without the teacher
  double teacher_agreement = 0;
  double codec_mse = 0;      ///< binarized: the codec reconstruction loss (without the weight)
  double bit_drop_prob = 0;  ///< ppo.bit_dropout_keep: this update's bit-dropout probability
  /// The goal probe (ppo.goal_aux_coef): root mean squared error [m] of the robots' own goals as
  /// read from their policy features, over all robots and over the worst robot index.
  double goal_rmse_m = 0;
  double goal_rmse_worst_m = 0;
  double bit_noise_coef = 0;  ///< ppo.bit_noise_coef: this update's weight (after the ramp)
  /// binarized: mean variance 1 - x² of the actor's sampled message bits (1: pure coin flips,
  /// 0: every bit chosen); NaN for real-valued messages
  double bit_noise = 0;
};

/// The metrics.csv columns, in UpdateStats order.
std::vector<std::string> metricsColumns();
std::vector<double> metricsRow(const UpdateStats& s);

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
  const Parameters<float>& actorParams() const { return actor_; }
  const Parameters<float>& criticParams() const { return critic_; }
  const Adam& actorAdam() const { return adam_actor_; }
  const UpdateStats& lastStats() const { return last_; }
  int64_t updates() const { return update_; }
  int64_t envSteps() const { return env_steps_; }
  double successRadius() const { return radius_; }
  /// The value normaliser (used only with ppo.value_normalization).
  const ValueNormalizer& valueNormalizer() const { return vnorm_; }
  /// The shape of one update's experience (T = ppo.rollout_steps, E = ppo.num_arenas).
  const RolloutShape& rolloutShape() const { return storage_.shape(); }
  /// The experience of the last update (its advantages and returns as computed by it).
  const RolloutStorage& lastRollout() const { return storage_; }

 private:
  /// This update's bit-dropout probability (ppo.bit_dropout_keep / _steps; 0 when off).
  double bitDropProb() const;
  void buildArenas(uint64_t seed);
  bool update(const CollectInfo& info, double t0, double collect_seconds);
  /// GAE and the PPO epochs over this update's experience (src/train/ppo_update.cpp).
  void learn(UpdateStats& st);
  /// One minibatch's actor step (mb_); on the update's first minibatch it also records the
  /// largest |ratio - 1| before stepping (st.first_ratio_deviation).
  void actorStep(const UpdateSchedule& sched, bool first, UpdateSums& sums, UpdateStats& st);
  /// One minibatch's critic step (mb_).
  void criticStep(const UpdateSchedule& sched, UpdateSums& sums, UpdateStats& st);
  void restore(const Checkpoint& c);
  void maybeCurriculum();
  double elapsed() const;
  PlotOptions plotOptions() const;

  TrainOptions opts_;
  std::string run_dir_;
  std::ostream* log_;
  ModelConfig cfg_;
  NetworkSpec actor_spec_, critic_spec_;
  int n_ = 0, E_ = 0, T_ = 0, A_ = 0, H_ = 0, obs_dim_ = 0, state_dim_ = 0, raw_state_dim_ = 0;
  int mb_max_ = 0;

  Parameters<float> actor_, critic_;
  std::vector<float> actor_grad_, critic_grad_;
  Adam adam_actor_, adam_critic_;
  std::unique_ptr<BatchRunner<float>> train_actor_, train_critic_;
  std::unique_ptr<RolloutCollector> collector_;  // the embedded mode's arenas
  RolloutStorage storage_;
  Minibatch mb_;
  // Learning scratch [B·n]...
  std::vector<float> t_logits_, t_dlogits_, t_values_, t_dvalues_, t_adv_, t_ret_, t_old_,
      t_newlogp_;
  // The goal probe (ppo.goal_aux_coef): W [2][F] then b [2], its gradient and optimiser, and the
  // actor's features [B·n][F] with their gradient.
  std::vector<float> goal_probe_, goal_probe_grad_, t_feat_, t_dfeat_, t_goal_err_;
  Adam adam_goal_probe_;
  // The update's elementwise and per-row work (gather, fills, goal probe, Adam) over the threads
  // of train_actor_ (BatchRunner::chunkRunner): no threads of its own.
  ParallelFor pfor_;

  Rng rng_;
  ValueNormalizer vnorm_;
  NonFiniteGuard guard_;
  std::deque<std::pair<int, bool>> recent_;  // last finished training episodes (length, success)
  std::deque<bool> curriculum_window_;
  std::string resume_collector_state_;  // from the checkpoint, restored after the arenas are built
  int64_t update_ = 0, env_steps_ = 0, episodes_ = 0, last_eval_steps_ = -1;
  double wall_offset_ = 0, radius_ = 0, last_eval_length_ = 0;
  double start_time_ = 0;
  UpdateStats last_;
  std::unique_ptr<MetricsCsv> csv_;
  std::unique_ptr<CheckpointDir> ckpt_dir_;
  std::atomic<bool> stop_{false};
};

}  // namespace fcmnet::train
