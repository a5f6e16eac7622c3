#pragma once
/// @file learner.h
/// The PPO update of a run (docs/design.md §4): GAE over one update's experience, then
/// `ppo.epochs` passes of `ppo.minibatches` shuffled minibatches, each an actor step and a critic
/// step (loss, backward, then per network: finite -> clip -> Adam, stepNetwork).
///
/// What it learns is passed in, in small types (TrainedNetwork: parameters, gradient, Adam; the
/// GoalProbe), as are the shuffling RNG and the value normaliser: the learner holds only its
/// batched runners and its scratch, so a checkpoint of the trainer's state is all it needs.

#include <memory>
#include <vector>

#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/parallel_for.h"
#include "fcmnet/core/parameters.h"
#include "fcmnet/core/random.h"
#include "fcmnet/train/optim.h"
#include "fcmnet/train/ppo_update.h"
#include "fcmnet/train/rollout.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/update_stats.h"
#include "fcmnet/train/value_norm.h"

namespace fcmnet::train {

/// One network's trainable state: its parameters, their gradient and Adam's moments.
struct TrainedNetwork {
  Parameters<float> params;
  std::vector<float> grad;
  Adam adam;

  TrainedNetwork() = default;
  /// Parameters of `spec`'s layout initialised from `init_seed` (initParameters), a zero
  /// gradient, a fresh Adam.
  TrainedNetwork(const NetworkSpec& spec, const AdamOptions& adam_options, uint64_t init_seed);
};

/// The goal probe (docs/training.md, "Goal probe"): a linear read-out of each robot's own goal
/// from the F features of its policy head, W [2][F] then b [2], with its gradient and its own
/// Adam. It starts at zero (no random draw, and no gradient into the actor at first).
struct GoalProbe {
  std::vector<float> params, grad;
  Adam adam;

  GoalProbe() = default;
  GoalProbe(int features, const AdamOptions& adam_options);
};

class PpoLearner {
 public:
  /// Runners for minibatches of up to `max_batch` team steps on `threads` threads.
  PpoLearner(const TrainOptions& opts, const NetworkSpec& actor_spec,
             const NetworkSpec& critic_spec, int max_batch, int threads);
  ~PpoLearner();
  PpoLearner(const PpoLearner&) = delete;
  PpoLearner& operator=(const PpoLearner&) = delete;

  /// GAE into `experience` (its advantages and returns), the value normaliser's update with the
  /// returns (ppo.value_normalization), then the epochs of minibatches with the coefficients of
  /// `sched`: the networks, their optimisers and the probe step; `rng` shuffles. The losses, norms
  /// and skips go into `st`.
  void learn(RolloutStorage& experience, const UpdateSchedule& sched, Rng& rng,
             ValueNormalizer& vnorm, TrainedNetwork& actor, TrainedNetwork& critic,
             GoalProbe& probe, UpdateStats& st);

 private:
  /// One minibatch's actor step (mb_); on the update's first minibatch it also records the
  /// largest |ratio - 1| before stepping (st.first_ratio_deviation).
  void actorStep(const UpdateSchedule& sched, bool first, TrainedNetwork& actor, GoalProbe& probe,
                 UpdateSums& sums, UpdateStats& st);
  /// One minibatch's critic step (mb_).
  void criticStep(const UpdateSchedule& sched, const ValueNormalizer& vnorm, TrainedNetwork& critic,
                  UpdateSums& sums, UpdateStats& st);

  TrainOptions opts_;
  NetworkSpec actor_spec_;
  int n_ = 0, A_ = 0, bits_ = 0, state_dim_ = 0;
  std::unique_ptr<BatchRunner<float>> actor_, critic_;
  /// The update's elementwise and per-row work (gather, fills, goal probe, Adam) over the threads
  /// of actor_ (BatchRunner::chunkRunner): no threads of its own.
  ParallelFor pfor_;
  Minibatch mb_;
  /// Scratch of one minibatch [B·n]...: logits and their gradient, values and theirs, advantages,
  /// returns, old values, new log-probs; the actor's features [B·n][F] and their gradient; the
  /// goal probe's errors.
  struct Scratch {
    std::vector<float> logits, dlogits, values, dvalues, adv, ret, old_values, new_logp;
    std::vector<float> features, dfeatures, goal_err;
  } s_;
};

}  // namespace fcmnet::train
