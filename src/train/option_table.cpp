// The training options' table: every key with its type, range and documentation
// (include/fcmnet/train/train_options.h documents each field).
#include "option_table.h"

#include <cstdio>
#include <cstdlib>

#include "fcmnet/core/batch_runner.h"

namespace fcmnet::train::option_table {

std::string formatReal(double v) {
  // Shortest representation that reads back to the same double.
  char buf[64];
  for (int prec = 1; prec <= 17; ++prec) {
    std::snprintf(buf, sizeof(buf), "%.*g", prec, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  std::string s = buf;
  // Make it look like a real (so a reader sees the type): 16 -> 16.0.
  if (s.find_first_of(".eEn") == std::string::npos) s += ".0";
  return s;
}

std::string formatRange(const Field& f) {
  auto num = [&](double x) {
    if (f.kind == Kind::kInt) return std::to_string(static_cast<int64_t>(x));
    return formatReal(x);
  };
  return std::string(f.min_open ? "(" : "[") + num(f.min) + ", " + num(f.max) + "]";
}

namespace {

constexpr double kInf = 1e300;

/// the network (ModelSection)
void addModel(std::vector<Field>& f) {
  f.push_back(enumField("model.variant", FCMNET_GET(model, variant), parseVariant,
                        {Variant::kFcmnet, Variant::kNocomm, Variant::kCommnet},
                        "network variant (docs/design.md §2)"));
  f.push_back(
      intField("model.num_agents", FCMNET_GET(model, num_agents), 2, 16, "robots per team, n"));
  f.push_back(intField("model.hidden", FCMNET_GET(model, hidden), 1, 1024, "LSTM size H"));
  f.push_back(enumField("model.order", FCMNET_GET(model, order), parseMessageOrder,
                        {MessageOrder::kFixed, MessageOrder::kRandom},
                        "channel order: fixed (ref) or a random permutation per step"));
  f.push_back(enumField("model.train_order", FCMNET_GET(model, train_order), parseTrainOrder,
                        {TrainOrder::kSame, TrainOrder::kRandom},
                        "channel order while training only: same (= model.order) or random; "
                        "evaluation and weights keep model.order"));
  f.push_back(enumField("model.critic_variant", FCMNET_GET(model, critic_variant),
                        parseCriticVariant, {CriticVariant::kSame, CriticVariant::kNocomm},
                        "the critic's network: same (= model.variant, ref) or nocomm (one LSTM "
                        "per robot on the centralized state; its cost grows as n, not n^2)"));
  f.push_back(realField("model.loss_prob", FCMNET_GET(model, loss_prob), 0.0, 0.999,
                        "probability that an actor message is dropped"));
  f.push_back(intField("model.bits", FCMNET_GET(model, bits), 0, 64,
                       "0: real messages; >0: binarized messages with this many bits"));
  f.push_back(enumField("model.train_binarizer", FCMNET_GET(model, train_binarizer), parseBinarizer,
                        {Binarizer::kStochastic, Binarizer::kSign},
                        "binarizer while training: stochastic (docs/design.md §2) or sign "
                        "(straight-through); acting greedily uses model.binarizer"));
  f.push_back(
      enumField("model.binarizer", FCMNET_GET(model, binarizer), parseBinarizer,
                {Binarizer::kSign, Binarizer::kStochastic},
                "binarizer the model acts with (evaluation, robots; stored in the "
                "weights): sign (docs/design.md §2) or stochastic (sampled from the step key)"));
  f.push_back(enumField("model.actor_input", FCMNET_GET(model, actor_input), parseActorInput,
                        {ActorInput::kObservation, ActorInput::kState, ActorInput::kOwnState},
                        "(ours) what the actor reads: observation (a robot policy), state or "
                        "own_state (privileged: a learned teacher, never a robot's)"));
  f.push_back(intField("model.input_fourier", FCMNET_GET(model, input_fourier), 0, 8,
                       "(ours) actor input: sin/cos(2^k pi o) of every observation value, "
                       "k < K (0 = the raw observation)"));
  f.push_back(intField("model.commnet_rounds", FCMNET_GET(model, commnet_rounds), 1, 16,
                       "commnet only: communication rounds per step"));
  f.push_back(intField("model.actor_embed", FCMNET_GET(model, actor_embed), 1, 4096,
                       "actor encoder width"));
  f.push_back(intField("model.critic_embed", FCMNET_GET(model, critic_embed), 1, 4096,
                       "critic encoder width"));
}

/// the path-finding arena (ArenaSection)
void addArena(std::vector<Field>& f) {
  f.push_back(choiceField("arena.preset", FCMNET_GET(arena, preset),
                          {"reference", "bullet_contacts"}, "arena preset (docs/design.md §3)"));
  f.push_back(intField("arena.max_steps", FCMNET_GET(arena, max_steps), 1, 1000000,
                       "episode time limit [steps]"));
  f.push_back(realField("arena.success_radius_m", FCMNET_GET(arena, success_radius_m), 0.0, 10.0,
                        "success radius [m]", true));
}

/// one MAPPO update (PpoSection)
void addPpo(std::vector<Field>& f) {
  f.push_back(
      intField("ppo.num_arenas", FCMNET_GET(ppo, num_arenas), 1, 4096, "arenas per update, E"));
  f.push_back(intField("ppo.rollout_steps", FCMNET_GET(ppo, rollout_steps), 1, 1000000,
                       "steps per arena per update, T"));
  f.push_back(intField("ppo.epochs", FCMNET_GET(ppo, epochs), 1, 1000, "epochs per update"));
  f.push_back(intField("ppo.minibatches", FCMNET_GET(ppo, minibatches), 1, 1000000,
                       "minibatches per epoch"));
  f.push_back(realField("ppo.actor_lr", FCMNET_GET(ppo, actor_lr), 0.0, 1.0,
                        "initial actor learning rate", true));
  f.push_back(realField("ppo.critic_lr", FCMNET_GET(ppo, critic_lr), 0.0, 1.0,
                        "initial critic learning rate", true));
  f.push_back(enumField("ppo.lr_schedule", FCMNET_GET(ppo, lr_schedule), parseSchedule,
                        {Schedule::kLinear, Schedule::kConstant},
                        "learning-rate schedule over total_steps"));
  f.push_back(realField("ppo.lr_final_fraction", FCMNET_GET(ppo, lr_final_fraction), 0.0, 1.0,
                        "final learning rate / initial (linear schedule)"));
  f.push_back(realField("ppo.adam_eps", FCMNET_GET(ppo, adam_eps), 0.0, 1.0, "Adam epsilon", true));
  f.push_back(
      realField("ppo.adam_beta1", FCMNET_GET(ppo, adam_beta1), 0.0, 0.999999, "Adam beta1"));
  f.push_back(
      realField("ppo.adam_beta2", FCMNET_GET(ppo, adam_beta2), 0.0, 0.99999999, "Adam beta2"));
  f.push_back(realField("ppo.clip_ratio", FCMNET_GET(ppo, clip_ratio), 0.0, 1.0,
                        "PPO ratio clip epsilon", true));
  f.push_back(
      realField("ppo.clip_value", FCMNET_GET(ppo, clip_value), 0.0, kInf, "value clip (0 = off)"));
  f.push_back(realField("ppo.max_grad_norm", FCMNET_GET(ppo, max_grad_norm), 0.0, kInf,
                        "global gradient-norm clip per network (0 = off)"));
  f.push_back(realField("ppo.entropy_coef", FCMNET_GET(ppo, entropy_coef), 0.0, 10.0,
                        "entropy bonus coefficient"));
  f.push_back(enumField("ppo.entropy_schedule", FCMNET_GET(ppo, entropy_schedule), parseSchedule,
                        {Schedule::kConstant, Schedule::kLinear}, "entropy coefficient schedule"));
  f.push_back(realField("ppo.entropy_coef_final", FCMNET_GET(ppo, entropy_coef_final), 0.0, 10.0,
                        "entropy coefficient at the end (linear schedule)"));
  f.push_back(realField("ppo.gamma", FCMNET_GET(ppo, gamma), 0.0, 1.0, "discount"));
  f.push_back(realField("ppo.gae_lambda", FCMNET_GET(ppo, gae_lambda), 0.0, 1.0, "GAE lambda"));
  f.push_back(boolField("ppo.normalize_advantages", FCMNET_GET(ppo, normalize_advantages),
                        "normalise advantages per minibatch"));
  f.push_back(boolField("ppo.value_normalization", FCMNET_GET(ppo, value_normalization),
                        "(ours) running normalisation of the critic's targets"));
  f.push_back(realField("ppo.value_norm_beta", FCMNET_GET(ppo, value_norm_beta), 0.0, 0.99999999,
                        "decay of the value normaliser's moments", true));
  f.push_back(realField("ppo.reward_scale", FCMNET_GET(ppo, reward_scale), 0.0, 1e6,
                        "(ours) reward multiplier", true));
  f.push_back(boolField("ppo.bootstrap_timeouts", FCMNET_GET(ppo, bootstrap_timeouts),
                        "(ours) bootstrap through time-limit ends"));
  f.push_back(boolField("ppo.critic_time_input", FCMNET_GET(ppo, critic_time_input),
                        "(ours) time remaining as a critic input"));
  f.push_back(enumField("ppo.teacher", FCMNET_GET(ppo, teacher), parseTeacher,
                        {Teacher::kOracle, Teacher::kLearned, Teacher::kNone},
                        "(ours) who labels the visited states for imitation: oracle (the "
                        "scripted expert), learned (ppo.teacher_weights) or none"));
  f.push_back(stringField("ppo.teacher_weights", FCMNET_GET(ppo, teacher_weights),
                          "(ours) ppo.teacher = learned: weight file of a privileged actor"));
  f.push_back(realField("ppo.teacher_coef", FCMNET_GET(ppo, teacher_coef), 0.0, 1e3,
                        "(ours) weight of the imitation loss on the actor (0 = off)"));
  f.push_back(intField("ppo.teacher_decay_steps", FCMNET_GET(ppo, teacher_decay_steps), 0,
                       int64_t(1) << 50,
                       "(ours) teacher_coef decays linearly to 0 at this many env steps "
                       "(0 = constant)"));
  f.push_back(realField("ppo.codec_recon_coef", FCMNET_GET(ppo, codec_recon_coef), 0.0, 1e3,
                        "(ours) binarized messages: weight of the codec reconstruction loss "
                        "(0 = off)"));
  f.push_back(intField("ppo.bit_dropout_keep", FCMNET_GET(ppo, bit_dropout_keep), 0, 64,
                       "(ours) binarized messages: bits from this index on are dropped with a "
                       "rising probability (0 = off)"));
  f.push_back(intField("ppo.bit_dropout_steps", FCMNET_GET(ppo, bit_dropout_steps), 0,
                       int64_t(1) << 50,
                       "(ours) env steps over which the bit-dropout probability rises 0 -> 1 "
                       "(0 = 1 at once)"));
  f.push_back(realField("ppo.goal_aux_coef", FCMNET_GET(ppo, goal_aux_coef), 0.0, 1e3,
                        "(ours) weight of the goal probe's loss back-propagated into the actor "
                        "(0 = the probe only measures)"));
  f.push_back(realField("ppo.bit_noise_coef", FCMNET_GET(ppo, bit_noise_coef), 0.0, 1e3,
                        "(ours) binarized messages: weight of the bit-noise penalty, the mean "
                        "variance of the sampled bits (0 = off)"));
  f.push_back(intField("ppo.bit_noise_start_steps", FCMNET_GET(ppo, bit_noise_start_steps), 0,
                       int64_t(1) << 50,
                       "(ours) env step at which the bit-noise penalty starts (0 before it)"));
  f.push_back(intField("ppo.bit_noise_ramp_steps", FCMNET_GET(ppo, bit_noise_ramp_steps), 0,
                       int64_t(1) << 50,
                       "(ours) env steps over which bit_noise_coef then rises from 0 (0 = at "
                       "once)"));
}

/// the success-radius curriculum (CurriculumSection)
void addCurriculum(std::vector<Field>& f) {
  f.push_back(boolField("curriculum.enabled", FCMNET_GET(curriculum, enabled),
                        "(ours) success-radius curriculum"));
  f.push_back(realField("curriculum.start_radius_m", FCMNET_GET(curriculum, start_radius_m), 0.0,
                        10.0, "initial success radius [m]", true));
  f.push_back(realField("curriculum.shrink_factor", FCMNET_GET(curriculum, shrink_factor), 0.0, 1.0,
                        "radius multiplier on promotion", true));
  f.push_back(realField("curriculum.success_threshold", FCMNET_GET(curriculum, success_threshold),
                        0.0, 1.0, "success fraction that promotes", true));
  f.push_back(intField("curriculum.window_episodes", FCMNET_GET(curriculum, window_episodes), 1,
                       1000000, "episodes in the success window"));
}

/// bookkeeping (RunSection)
void addRun(std::vector<Field>& f) {
  f.push_back(intField("run.seed", FCMNET_GET(run, seed), 0, INT64_MAX / 2, "master seed"));
  f.push_back(intField("run.threads", FCMNET_GET(run, threads), 1, 256, "worker threads"));
  f.push_back(intField("run.pool_spin_us", FCMNET_GET(run, pool_spin_us), 0,
                       kMaxPoolSpinMicroseconds,
                       "idle worker threads poll this long before sleeping [us] (0 = sleep)"));
  f.push_back(intField("run.total_steps", FCMNET_GET(run, total_steps), 1, int64_t(1) << 50,
                       "arena steps of the run"));
  f.push_back(intField("run.eval_interval_steps", FCMNET_GET(run, eval_interval_steps), 1,
                       int64_t(1) << 50, "evaluate every this many arena steps"));
  f.push_back(intField("run.eval_episodes", FCMNET_GET(run, eval_episodes), 0, 1000000,
                       "greedy episodes per evaluation (0 = no evaluation)"));
  f.push_back(intField("run.checkpoint_every_updates", FCMNET_GET(run, checkpoint_every_updates), 1,
                       1000000, "checkpoint every this many updates"));
  f.push_back(intField("run.keep_checkpoints", FCMNET_GET(run, keep_checkpoints), 1, 1000,
                       "checkpoints kept"));
  f.push_back(intField("run.plot_every_updates", FCMNET_GET(run, plot_every_updates), 1, 1000000,
                       "redraw the learning curve every this many updates"));
  f.push_back(intField("run.max_nonfinite_updates", FCMNET_GET(run, max_nonfinite_updates), 1,
                       1000000, "stop after this many consecutive NaN/Inf updates"));
  f.push_back(intField("run.stop_at_update", FCMNET_GET(run, stop_at_update), 0, int64_t(1) << 40,
                       "stop after this update although total_steps is not reached (0 = off)"));
  f.push_back(intField("run.snapshot_every_updates", FCMNET_GET(run, snapshot_every_updates), 0,
                       1000000, "write the actor to snapshots/ every this many updates (0 = off)"));
}

/// the task (TrainOptions::task), a key of the top level
void addTask(std::vector<Field>& f) {
  Field task = enumField(
      "task", [](TrainOptions & o) -> auto& { return o.task; }, parseTaskKind,
      {TaskKind::kPathfinding, TaskKind::kSmac},
      "the task: pathfinding (the arena, docs/design.md §3) or smac (docs/smac.md)");
  f.push_back(std::move(task));
}

/// the SMAC task's options (SmacSection)
void addSmac(std::vector<Field>& f) {
  f.push_back(stringField("smac.map", FCMNET_GET(smac, map),
                          "task smac: the map, one of config/smac/maps/<map>.json (docs/smac.md)"));
  f.push_back(stringField("smac.data_dir", FCMNET_GET(smac, data_dir),
                          "task smac: the folder of units.json and maps/ (relative: to the "
                          "working directory)"));
  f.push_back(boolField("smac.critic_own_obs", FCMNET_GET(smac, critic_own_obs),
                        "task smac: the critic reads the agent's observation before the global "
                        "state (the reference's)"));
}

}  // namespace

const std::vector<Field>& fields() {
  static const std::vector<Field> table = [] {
    std::vector<Field> f;
    addTask(f);
    addModel(f);
    addArena(f);
    addPpo(f);
    addCurriculum(f);
    addRun(f);
    addSmac(f);
    return f;
  }();
  return table;
}

#undef FCMNET_GET

}  // namespace fcmnet::train::option_table
