// The PPO update (docs/design.md §4): GAE, then epochs x minibatches of an actor step and a critic
// step. The collector's acting arguments and the update's training arguments come from the same
// function (trainingActorArgs), so the first epoch's ratio is 1.
#include "fcmnet/train/learner.h"

#include <algorithm>
#include <cmath>

#include "fcmnet/core/init.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/train/ppo_loss.h"
#include "fcmnet/train/rollout_collector.h"

namespace fcmnet::train {

namespace {
/// The goal probe's learning rate (constant: it measures through every schedule).
constexpr double kGoalProbeLr = 1e-3;

/// x[0..n) = 0 in ranges over pf's threads.
void fillZero(const ParallelFor& pf, float* x, size_t n) {
  parallelRanges(pf, n, 8, 16, [x](size_t i0, size_t i1) { std::fill(x + i0, x + i1, 0.0f); });
}
}  // namespace

TrainedNetwork::TrainedNetwork(const NetworkSpec& spec, const AdamOptions& adam_options,
                               uint64_t init_seed)
    : params(spec.layout()) {
  initParameters(spec, params, init_seed);
  grad.assign(params.size(), 0.0f);
  adam = Adam(params.size(), adam_options);
}

GoalProbe::GoalProbe(int features, const AdamOptions& adam_options)
    : params(size_t(2) * features + 2, 0.0f), grad(params.size(), 0.0f) {
  adam = Adam(params.size(), adam_options);
}

PpoLearner::PpoLearner(const TrainOptions& opts, const NetworkSpec& actor_spec,
                       const NetworkSpec& critic_spec, int max_batch, int threads)
    : opts_(opts),
      actor_spec_(actor_spec),
      n_(opts.model.num_agents),
      A_(actor_spec.out),
      bits_(opts.model.bits),
      state_dim_(critic_spec.in_dim) {
  actor_ =
      std::make_unique<BatchRunner<float>>(actor_spec, max_batch, std::min(threads, max_batch));
  critic_ =
      std::make_unique<BatchRunner<float>>(critic_spec, max_batch, std::min(threads, max_batch));
  pfor_ = actor_->chunkRunner();
  const size_t rows = size_t(max_batch) * n_;
  const int F = actor_spec.headIn();
  s_.logits.assign(rows * A_, 0.0f);
  s_.dlogits.assign(rows * A_, 0.0f);
  s_.values.assign(rows, 0.0f);
  s_.dvalues.assign(rows, 0.0f);
  s_.adv.assign(rows, 0.0f);
  s_.ret.assign(rows, 0.0f);
  s_.old_values.assign(rows, 0.0f);
  s_.new_logp.assign(rows, 0.0f);
  s_.features.assign(rows * F, 0.0f);
  s_.dfeatures.assign(rows * F, 0.0f);
}

PpoLearner::~PpoLearner() = default;

void PpoLearner::learn(RolloutStorage& experience, const UpdateSchedule& sched, Rng& rng,
                       ValueNormalizer& vnorm, TrainedNetwork& actor, TrainedNetwork& critic,
                       GoalProbe& probe, UpdateStats& st) {
  experience.computeAdvantages(
      GaeParams{opts_.ppo.gamma, opts_.ppo.gae_lambda, opts_.ppo.bootstrap_timeouts});
  if (opts_.ppo.value_normalization)  // the dead agents' rows (active 0) are left out
    vnorm.update(experience.returns.data(), experience.returns.size(),
                 experience.active.empty() ? nullptr : experience.active.data());
  UpdateSums sums;
  bool first = true;
  for (int epoch = 0; epoch < opts_.ppo.epochs; ++epoch) {
    for (const auto& idx :
         shuffledMinibatches(experience.numSamples(), opts_.ppo.minibatches, rng)) {
      gatherMinibatch(experience, idx.data(), int(idx.size()), &mb_, pfor_);
      actorStep(sched, first, actor, probe, sums, st);
      criticStep(sched, vnorm, critic, sums, st);
      first = false;
    }
  }
  sums.writeTo(st, opts_.ppo.teacher != Teacher::kNone, bits_ > 0);
}

void PpoLearner::actorStep(const UpdateSchedule& sched, bool first, TrainedNetwork& actor,
                           GoalProbe& probe, UpdateSums& sums, UpdateStats& st) {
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
  fa.head = s_.logits.data();
  fa.features = s_.features.data();
  actor_->forward(actor.params.data(), fa);
  std::copy(mb_.advantages.begin(), mb_.advantages.end(), s_.adv.begin());
  const uint8_t* active = mb_.active.empty() ? nullptr : mb_.active.data();
  if (opts_.ppo.normalize_advantages) normalizeAdvantages(s_.adv.data(), size_t(R), active);
  const auto ps =
      policyLoss<float>(R, A_, s_.logits.data(), mb_.actions.data(), mb_.logp.data(), s_.adv.data(),
                        float(opts_.ppo.clip_ratio), float(sched.entropy_coef), s_.dlogits.data(),
                        s_.new_logp.data(), mb_.avail.empty() ? nullptr : mb_.avail.data(), active);
  // The imitation term: measured always (cross-entropy, agreement), and its gradient
  // teach·∂CE/∂z added to the policy gradient when the teacher is on.
  const auto is =
      imitationLoss<float>(R, A_, s_.logits.data(), mb_.teacher_actions.data(), 1.0f, nullptr);
  if (sched.teacher_coef > 0)
    imitationLoss<float>(R, A_, s_.logits.data(), mb_.teacher_actions.data(),
                         float(sched.teacher_coef), s_.dlogits.data());
  if (first) {  // how far the ratio is from 1 (the first minibatch of an update must give 1)
    double dev = 0;
    for (int r = 0; r < R; ++r)
      dev = std::max(dev, std::fabs(std::exp(double(s_.new_logp[r]) - double(mb_.logp[r])) - 1));
    st.first_ratio_deviation = dev;
  }
  // The goal probe: each robot's own goal (criticState's values 2, 3) read from its features.
  if (goal_coef > 0) fillZero(pfor_, s_.dfeatures.data(), size_t(R) * F);
  const float* W = probe.params.data();
  const auto gs = goalProbeLoss<float>(
      R, n_, F, W, W + size_t(2) * F, s_.features.data(), mb_.states.data() + 2, state_dim_,
      goal_coef, probe.grad.data(), probe.grad.data() + size_t(2) * F,
      goal_coef > 0 ? s_.dfeatures.data() : nullptr, pfor_, s_.goal_err);
  fillZero(pfor_, actor.grad.data(), actor.grad.size());
  BackwardArgs<float> ba;
  ba.d_head = s_.dlogits.data();
  if (goal_coef > 0) ba.d_features = s_.dfeatures.data();
  ba.grad = actor.grad.data();
  float codec_sum = 0, noise_sum = 0;
  if (bits_ > 0) {
    ba.codec_recon_coef = float(opts_.ppo.codec_recon_coef);
    ba.codec_recon_sum = &codec_sum;
    ba.codec_noise_coef = float(sched.bit_noise_coef);
    ba.codec_noise_sum = &noise_sum;
  }
  actor_->backward(actor.params.data(), ba);
  const double norm = stepNetwork(ps.loss, actor.grad, actor.params, actor.adam, sched.actor_lr,
                                  opts_.ppo.max_grad_norm, pfor_);
  if (std::isnan(norm)) {
    ++st.skipped_minibatches;
  } else {
    sums.addActor(ps, is, gs, codec_sum, noise_sum, B, norm);
    probe.adam.step(probe.params.data(), probe.grad.data(), kGoalProbeLr);
  }
}

void PpoLearner::criticStep(const UpdateSchedule& sched, const ValueNormalizer& vnorm,
                            TrainedNetwork& critic, UpdateSums& sums, UpdateStats& st) {
  const int R = mb_.size * n_;
  ForwardArgs<float> fc;
  fc.batch = mb_.size;
  fc.input = mb_.states.data();
  fc.mem_h = mb_.critic_h.data();
  fc.mem_c = mb_.critic_c.data();
  fc.keys = mb_.keys.data();
  fc.head = s_.values.data();
  critic_->forward(critic.params.data(), fc);
  std::copy(mb_.returns.begin(), mb_.returns.end(), s_.ret.begin());
  std::copy(mb_.values.begin(), mb_.values.end(), s_.old_values.begin());
  if (opts_.ppo.value_normalization) {
    vnorm.normalize(s_.ret.data(), size_t(R));
    vnorm.normalize(s_.old_values.data(), size_t(R));
  }
  const auto vs = valueLoss<float>(R, s_.values.data(), s_.old_values.data(), s_.ret.data(),
                                   float(opts_.ppo.clip_value), s_.dvalues.data(),
                                   mb_.active.empty() ? nullptr : mb_.active.data());
  fillZero(pfor_, critic.grad.data(), critic.grad.size());
  BackwardArgs<float> bc;
  bc.d_head = s_.dvalues.data();
  bc.grad = critic.grad.data();
  critic_->backward(critic.params.data(), bc);
  const double norm = stepNetwork(vs.loss, critic.grad, critic.params, critic.adam, sched.critic_lr,
                                  opts_.ppo.max_grad_norm, pfor_);
  if (std::isnan(norm))
    ++st.skipped_minibatches;
  else
    sums.addCritic(vs, norm);
}

}  // namespace fcmnet::train
