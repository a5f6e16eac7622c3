// The pieces of one PPO update (docs/design.md §4) that PpoLearner (src/train/learner.cpp) reads
// as the algorithm: the schedules' coefficients, one network's optimiser step, the minibatch sums.
#include "fcmnet/train/ppo_update.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "fcmnet/train/update_stats.h"

namespace fcmnet::train {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}  // namespace

UpdateSchedule updateSchedule(const TrainOptions& o, int64_t env_steps, double bit_drop_prob) {
  const PpoSection& p = o.ppo;
  const int64_t total = int64_t(double(o.run.total_steps));
  const bool lin = p.lr_schedule == Schedule::kLinear;
  const double fin = p.lr_final_fraction;
  UpdateSchedule s;
  s.actor_lr = lin ? linearSchedule(p.actor_lr, p.actor_lr * fin, env_steps, total) : p.actor_lr;
  s.critic_lr =
      lin ? linearSchedule(p.critic_lr, p.critic_lr * fin, env_steps, total) : p.critic_lr;
  s.entropy_coef = p.entropy_schedule == Schedule::kLinear
                       ? linearSchedule(p.entropy_coef, p.entropy_coef_final, env_steps, total)
                       : p.entropy_coef;
  const int64_t tdecay = p.teacher_decay_steps;
  s.teacher_coef =
      tdecay > 0
          ? (env_steps >= tdecay ? 0.0 : linearSchedule(p.teacher_coef, 0.0, env_steps, tdecay))
          : p.teacher_coef;
  s.bit_drop_prob = bit_drop_prob;
  // (linearSchedule gives the end value at or past the ramp, and for a ramp of 0.)
  const int64_t nstart = p.bit_noise_start_steps;
  s.bit_noise_coef = env_steps < nstart ? 0.0
                                        : linearSchedule(0.0, p.bit_noise_coef, env_steps - nstart,
                                                         p.bit_noise_ramp_steps);
  return s;
}

void UpdateSchedule::writeTo(UpdateStats& st) const {
  st.actor_lr = actor_lr;
  st.critic_lr = critic_lr;
  st.entropy_coef = entropy_coef;
  st.teacher_coef = teacher_coef;
  st.bit_drop_prob = bit_drop_prob;
  st.bit_noise_coef = bit_noise_coef;
}

double stepNetwork(double loss, std::vector<float>& grad, Parameters<float>& params, Adam& adam,
                   double lr, double max_norm, const ParallelFor& pf) {
  if (!std::isfinite(loss)) return kNaN;
  // A finite norm <=> every gradient is finite (the squares of floats, summed in double, do not
  // overflow): one pass over the gradient instead of allFinite's and the norm's.
  const double norm = globalNorm({{grad.data(), grad.size()}});
  if (!std::isfinite(norm)) return kNaN;
  bool clips = false;
  const float scale = clipScale(norm, max_norm, &clips);
  adam.step(params.data(), grad.data(), lr, pf, clips ? &scale : nullptr);
  return norm;
}

void UpdateSums::addActor(const PolicyLossStats<float>& ps, const ImitationLossStats<float>& is,
                          const GoalProbeStats<float>& gs, float codec_sum, float noise_sum, int B,
                          double grad_norm) {
  actor_grad_norm += grad_norm;
  policy_loss += ps.policy_loss;
  entropy += ps.entropy;
  approx_kl += ps.approx_kl;
  clip_fraction += ps.clip_fraction;
  teacher_loss += is.loss;
  teacher_agreement += is.agreement;
  codec_mse += double(codec_sum) / B;
  bit_noise += double(noise_sum) / B;
  goal_mse += gs.mse;
  goal_worst_mse += gs.worst_mse;
  ++actor_steps;
}

void UpdateSums::addCritic(const ValueLossStats<float>& vs, double grad_norm) {
  critic_grad_norm += grad_norm;
  value_loss += vs.loss;
  ++critic_steps;
}

void UpdateSums::writeTo(UpdateStats& st, bool teacher, bool binarized) const {
  const double ia = actor_steps ? 1.0 / actor_steps : kNaN;
  const double ic = critic_steps ? 1.0 / critic_steps : kNaN;
  st.policy_loss = policy_loss * ia;
  st.entropy = entropy * ia;
  st.approx_kl = approx_kl * ia;
  st.clip_fraction = clip_fraction * ia;
  st.teacher_loss = teacher_loss * ia;
  st.teacher_agreement = teacher ? teacher_agreement * ia : kNaN;
  st.codec_mse = binarized ? codec_mse * ia : kNaN;
  st.bit_noise = binarized ? bit_noise * ia : kNaN;
  st.goal_rmse_m = std::sqrt(goal_mse * ia);
  st.goal_rmse_worst_m = std::sqrt(goal_worst_mse * ia);
  st.actor_grad_norm = actor_grad_norm * ia;
  st.value_loss = value_loss * ic;
  st.critic_grad_norm = critic_grad_norm * ic;
}

}  // namespace fcmnet::train
