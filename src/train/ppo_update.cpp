// One PPO update of the trainer (docs/design.md §4): GAE, then epochs x minibatches of an actor
// step and a critic step. The collector's acting arguments and the update's training arguments
// come from the same function (trainingActorArgs), so the first epoch's ratio is 1.
#include "fcmnet/train/ppo_update.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "fcmnet/core/policy.h"
#include "fcmnet/train/numeric_guard.h"
#include "fcmnet/train/rollout.h"
#include "fcmnet/train/trainer.h"

namespace fcmnet::train {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
/// The goal probe's learning rate (constant: it measures through every schedule).
constexpr double kGoalProbeLr = 1e-3;

/// x[0..n) = 0 in ranges over pf's threads.
void fillZero(const ParallelFor& pf, float* x, size_t n) {
  parallelRanges(pf, n, 8, 16, [x](size_t i0, size_t i1) { std::fill(x + i0, x + i1, 0.0f); });
}
}  // namespace

UpdateSchedule updateSchedule(const TrainOptions& o, int64_t env_steps, double bit_drop_prob) {
  const PpoSection& p = o.ppo;
  const int64_t total = int64_t(double(o.run.total_steps));
  const bool lin = p.lr_schedule == "linear";
  const double fin = p.lr_final_fraction;
  UpdateSchedule s;
  s.actor_lr = lin ? linearSchedule(p.actor_lr, p.actor_lr * fin, env_steps, total) : p.actor_lr;
  s.critic_lr =
      lin ? linearSchedule(p.critic_lr, p.critic_lr * fin, env_steps, total) : p.critic_lr;
  s.entropy_coef = p.entropy_schedule == "linear"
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

void Trainer::learn(UpdateStats& st) {
  storage_.computeAdvantages(
      GaeParams{opts_.ppo.gamma, opts_.ppo.gae_lambda, opts_.ppo.bootstrap_timeouts});
  if (opts_.ppo.value_normalization)
    vnorm_.update(storage_.returns.data(), storage_.returns.size());
  const UpdateSchedule sched = updateSchedule(opts_, env_steps_, bitDropProb());
  sched.writeTo(st);
  UpdateSums sums;
  bool first = true;
  for (int epoch = 0; epoch < opts_.ppo.epochs; ++epoch) {
    for (const auto& idx :
         shuffledMinibatches(storage_.numSamples(), opts_.ppo.minibatches, rng_)) {
      gatherMinibatch(storage_, idx.data(), int(idx.size()), &mb_, pfor_);
      actorStep(sched, first, sums, st);
      criticStep(sched, sums, st);
      first = false;
    }
  }
  sums.writeTo(st, opts_.ppo.teacher != Teacher::kNone, cfg_.bits > 0);
}

void Trainer::actorStep(const UpdateSchedule& sched, bool first, UpdateSums& sums,
                        UpdateStats& st) {
  const int B = mb_.size;
  const int R = B * n_;
  const int F = actor_spec_.headIn();
  const float goal_coef = float(opts_.ppo.goal_aux_coef);
  ForwardArgs<float> fa = trainingActorArgs(opts_, opts_.ppo.bit_dropout_keep, sched.bit_drop_prob);
  fa.batch = B;
  fa.input = mb_.obs.data();
  fa.mem_h = mb_.actor_h.data();
  fa.mem_c = mb_.actor_c.data();
  fa.keys = mb_.keys.data();
  fa.head = t_logits_.data();
  fa.features = t_feat_.data();
  train_actor_->forward(actor_.data(), fa);
  std::copy(mb_.advantages.begin(), mb_.advantages.end(), t_adv_.begin());
  if (opts_.ppo.normalize_advantages) normalizeAdvantages(t_adv_.data(), size_t(R));
  const auto ps = policyLoss<float>(
      R, A_, t_logits_.data(), mb_.actions.data(), mb_.logp.data(), t_adv_.data(),
      float(opts_.ppo.clip_ratio), float(sched.entropy_coef), t_dlogits_.data(), t_newlogp_.data());
  // The imitation term: measured always (cross-entropy, agreement), and its gradient
  // teach·∂CE/∂z added to the policy gradient when the teacher is on.
  const auto is =
      imitationLoss<float>(R, A_, t_logits_.data(), mb_.teacher_actions.data(), 1.0f, nullptr);
  if (sched.teacher_coef > 0)
    imitationLoss<float>(R, A_, t_logits_.data(), mb_.teacher_actions.data(),
                         float(sched.teacher_coef), t_dlogits_.data());
  if (first) {  // how far the ratio is from 1 (the first minibatch of an update must give 1)
    double dev = 0;
    for (int r = 0; r < R; ++r)
      dev = std::max(dev, std::fabs(std::exp(double(t_newlogp_[r]) - double(mb_.logp[r])) - 1));
    st.first_ratio_deviation = dev;
  }
  // The goal probe: each robot's own goal (criticState's values 2, 3) read from its features.
  if (goal_coef > 0) fillZero(pfor_, t_dfeat_.data(), size_t(R) * F);
  const float* W = goal_probe_.data();
  const auto gs = goalProbeLoss<float>(
      R, n_, F, W, W + size_t(2) * F, t_feat_.data(), mb_.states.data() + 2, state_dim_, goal_coef,
      goal_probe_grad_.data(), goal_probe_grad_.data() + size_t(2) * F,
      goal_coef > 0 ? t_dfeat_.data() : nullptr, pfor_, t_goal_err_);
  fillZero(pfor_, actor_grad_.data(), actor_grad_.size());
  BackwardArgs<float> ba;
  ba.d_head = t_dlogits_.data();
  if (goal_coef > 0) ba.d_features = t_dfeat_.data();
  ba.grad = actor_grad_.data();
  float codec_sum = 0, noise_sum = 0;
  if (cfg_.bits > 0) {
    ba.codec_recon_coef = float(opts_.ppo.codec_recon_coef);
    ba.codec_recon_sum = &codec_sum;
    ba.codec_noise_coef = float(sched.bit_noise_coef);
    ba.codec_noise_sum = &noise_sum;
  }
  train_actor_->backward(actor_.data(), ba);
  const double norm = stepNetwork(ps.loss, actor_grad_, actor_, adam_actor_, sched.actor_lr,
                                  opts_.ppo.max_grad_norm, pfor_);
  if (std::isnan(norm)) {
    ++st.skipped_minibatches;
  } else {
    sums.addActor(ps, is, gs, codec_sum, noise_sum, B, norm);
    adam_goal_probe_.step(goal_probe_.data(), goal_probe_grad_.data(), kGoalProbeLr);
  }
}

void Trainer::criticStep(const UpdateSchedule& sched, UpdateSums& sums, UpdateStats& st) {
  const int R = mb_.size * n_;
  ForwardArgs<float> fc;
  fc.batch = mb_.size;
  fc.input = mb_.states.data();
  fc.mem_h = mb_.critic_h.data();
  fc.mem_c = mb_.critic_c.data();
  fc.keys = mb_.keys.data();
  fc.head = t_values_.data();
  train_critic_->forward(critic_.data(), fc);
  std::copy(mb_.returns.begin(), mb_.returns.end(), t_ret_.begin());
  std::copy(mb_.values.begin(), mb_.values.end(), t_old_.begin());
  if (opts_.ppo.value_normalization) {
    vnorm_.normalize(t_ret_.data(), size_t(R));
    vnorm_.normalize(t_old_.data(), size_t(R));
  }
  const auto vs = valueLoss<float>(R, t_values_.data(), t_old_.data(), t_ret_.data(),
                                   float(opts_.ppo.clip_value), t_dvalues_.data());
  fillZero(pfor_, critic_grad_.data(), critic_grad_.size());
  BackwardArgs<float> bc;
  bc.d_head = t_dvalues_.data();
  bc.grad = critic_grad_.data();
  train_critic_->backward(critic_.data(), bc);
  const double norm = stepNetwork(vs.loss, critic_grad_, critic_, adam_critic_, sched.critic_lr,
                                  opts_.ppo.max_grad_norm, pfor_);
  if (std::isnan(norm))
    ++st.skipped_minibatches;
  else
    sums.addCritic(vs, norm);
}

}  // namespace fcmnet::train
