#pragma once
/// @file ppo_update.h
/// The pieces of one PPO update (docs/design.md §4) that `PpoLearner::learn`
/// (src/train/learner.cpp) reads as the algorithm: the coefficients of this update from the
/// schedules, one network's optimiser step (finite -> clip -> Adam), and the means over the
/// minibatches that the metrics report.

#include <cstdint>
#include <vector>

#include "fcmnet/core/parameters.h"
#include "fcmnet/train/optim.h"
#include "fcmnet/train/ppo_loss.h"
#include "fcmnet/train/train_options.h"

namespace fcmnet::train {

struct UpdateStats;

/// The coefficients one update runs with: the schedules (ppo.lr_schedule, entropy_schedule,
/// teacher_decay_steps, bit_noise_start_steps / ramp) evaluated at the env steps done so far.
struct UpdateSchedule {
  double actor_lr = 0, critic_lr = 0, entropy_coef = 0, teacher_coef = 0;
  double bit_drop_prob = 0;   ///< given by the caller (the bit-dropout schedule)
  double bit_noise_coef = 0;  ///< 0 before ppo.bit_noise_start_steps, then ramped
  /// Writes the coefficients into the update's metrics row.
  void writeTo(UpdateStats& st) const;
};
UpdateSchedule updateSchedule(const TrainOptions& o, int64_t env_steps, double bit_drop_prob);

/// One network's optimiser step after a minibatch: skipped when the loss or a gradient is not
/// finite (NaN returned: the caller counts the skip), else the gradient's global norm is clipped
/// to `max_norm` (0 = off) and Adam steps with learning rate `lr`. Returns the pre-clip norm.
/// The clipping and Adam run over `pf`'s threads (elementwise: the same result on any number);
/// the norm's sum stays one sequential sum.
double stepNetwork(double loss, std::vector<float>& grad, Parameters<float>& params, Adam& adam,
                   double lr, double max_norm, const ParallelFor& pf = {});

/// Sums over an update's minibatches (only those whose step was taken) and their means.
struct UpdateSums {
  double policy_loss = 0, entropy = 0, approx_kl = 0, clip_fraction = 0, teacher_loss = 0,
         teacher_agreement = 0, codec_mse = 0, bit_noise = 0, goal_mse = 0, goal_worst_mse = 0,
         actor_grad_norm = 0;
  double value_loss = 0, critic_grad_norm = 0;
  int actor_steps = 0, critic_steps = 0;

  /// One actor minibatch of B samples whose step was taken (`grad_norm` finite).
  void addActor(const PolicyLossStats<float>& ps, const ImitationLossStats<float>& is,
                const GoalProbeStats<float>& gs, float codec_sum, float noise_sum, int B,
                double grad_norm);
  void addCritic(const ValueLossStats<float>& vs, double grad_norm);
  /// The means into the metrics row (NaN where nothing was measured: no step taken, no teacher,
  /// no binarized messages).
  void writeTo(UpdateStats& st, bool teacher, bool binarized) const;
};

}  // namespace fcmnet::train
