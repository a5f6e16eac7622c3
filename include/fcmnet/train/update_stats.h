#pragma once
/// @file update_stats.h
/// What one training update measured: one row of a run's metrics.csv. The column names are the
/// member names, in this order (metricsColumns), so the header and the values come from one list.

#include <cstdint>
#include <string>
#include <vector>

namespace fcmnet::train {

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

}  // namespace fcmnet::train
