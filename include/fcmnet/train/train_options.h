#pragma once
/// @file train_options.h
/// Every hyper-parameter of a training run (docs/design.md §4), typed, documented and loaded from
/// YAML.
///
/// Scheme: the YAML file has the top-level key `task:` and the sections `model:`, `arena:`, `ppo:`,
/// `curriculum:`, `run:` and `smac:`, each a map of scalar keys (see config/reference.yaml).
/// Command-line overrides name a key by its dotted path, `section.key=value`, e.g.
/// `ppo.clip_ratio=0.1`. Keys a file leaves out keep the defaults below, which are the reference
/// recipe *(ref)*; every *(ours)* improvement is off by default. Unknown sections or keys are
/// errors (they are typos), as are values of the wrong type or outside the allowed range; the
/// message names the key, the value and what is allowed.
///
/// Value syntax (files and overrides alike): integers as `16`, `100000` or an exactly integral
/// `1e8`; reals as any finite decimal (`4e-4`); booleans `true` / `false`; choices as one of the
/// listed words.

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "fcmnet/core/model_config.h"

namespace fcmnet::train {

/// Channel order while training (ModelSection::train_order): same (= order) | random.
enum class TrainOrder { kSame, kRandom };
/// Who labels the visited states for imitation (PpoSection::teacher): oracle | learned | none.
enum class Teacher { kOracle, kLearned, kNone };
/// The critic's network (ModelSection::critic_variant): same (= model.variant) | nocomm.
enum class CriticVariant { kSame, kNocomm };
/// The task a run trains on (TrainOptions::task, train/task.h): pathfinding | smac.
enum class TaskKind { kPathfinding, kSmac };

/// The words of these choices in files and messages, and back (as in core/model_config.h: the
/// parse functions throw std::invalid_argument naming `field`, the value and what is allowed).
std::string toString(TrainOrder o);
std::string toString(Teacher t);
std::string toString(CriticVariant v);
std::string toString(TaskKind t);
TrainOrder parseTrainOrder(std::string_view field, const std::string& s);
Teacher parseTeacher(std::string_view field, const std::string& s);
CriticVariant parseCriticVariant(std::string_view field, const std::string& s);
TaskKind parseTaskKind(std::string_view field, const std::string& s);

/// Thrown for a bad configuration; the message names the source, the key and the value.
struct ConfigError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// The network (docs/design.md §2).
struct ModelSection {
  Variant variant = Variant::kFcmnet;         ///< fcmnet | nocomm | commnet
  int num_agents = 5;                         ///< robots per team, n (2..16)
  int hidden = 64;                            ///< LSTM size H of every channel and self-memory cell
  MessageOrder order = MessageOrder::kFixed;  ///< channel order: fixed (ref, §2) | random
  /// *(ours)* Channel order while training only (rollouts and updates): `same` (= order) or
  /// `random` (a permutation per step, as order = random). Evaluation, the weight file and the
  /// deployed robots keep `order`, so a fixed-order model can be trained on permuted chains.
  TrainOrder train_order = TrainOrder::kSame;
  /// *(ours)* The centralized critic's network: `same` (ref: the actor's variant, an FCMNet of
  /// n channels through n robots on the critic states) or `nocomm` (one LSTM per robot on its
  /// critic state, which already holds every robot's position, goal and velocity: its cost grows
  /// as n, not n², the lever that makes large teams affordable). Training only: robots run the
  /// actor alone; a run with it keeps its critic in the checkpoints (weights.safetensors is then
  /// actor-only).
  CriticVariant critic_variant = CriticVariant::kSame;
  double loss_prob = 0.0;  ///< probability that an actor message is dropped [0, 1)
  int bits = 0;            ///< 0: real-valued messages; >0: binarized, that many bits (20)
  /// *(ours)* The binarizer while training (rollouts and updates): `stochastic` (docs/design.md §2,
  /// b(x) = ±1 with probability (1±x)/2) or `sign` (sign(x), the evaluation binarizer, with the
  /// same straight-through gradient). Acting greedily (evaluation, the robots) uses `binarizer`.
  Binarizer train_binarizer = Binarizer::kStochastic;
  /// *(ours)* The binarizer the model acts with, stored in its weight file
  /// (ModelConfig::binarizer): `sign` (docs/design.md §2) or `stochastic` (sampled from the step
  /// key, as in training).
  Binarizer binarizer = Binarizer::kSign;
  /// *(ours)* Fourier input features of the actor, K octaves (ModelConfig::input_fourier; 0 =
  /// off, docs/design.md §2).
  int input_fourier = 0;
  /// *(ours)* What the actor reads (ModelConfig::actor_input): `observation` (ref), `state` (the
  /// centralized critic state without the time input) or `own_state` (its own position, goal and
  /// velocity alone, the same network for every n): a privileged actor, trained by MAPPO as a
  /// learned teacher (ppo.teacher = learned) and never deployed on robots.
  ActorInput actor_input = ActorInput::kObservation;
  int commnet_rounds = 1;  ///< commnet only: communication rounds per step
  int actor_embed = 128;   ///< actor encoder width (ref 128)
  int critic_embed = 256;  ///< critic encoder width (ref 256)
};

/// The arena (docs/design.md §3).
struct ArenaSection {
  std::string preset = "reference";  ///< reference | bullet_contacts
  int max_steps = 1024;              ///< time limit of an episode [steps]
  double success_radius_m = 0.1;     ///< all robots within this distance of their goals -> done [m]
};

/// How a coefficient moves over the run (PpoSection::lr_schedule, entropy_schedule): constant |
/// linear (from its initial to its final value at run.total_steps).
enum class Schedule { kConstant, kLinear };
std::string toString(Schedule s);
Schedule parseSchedule(std::string_view field, const std::string& s);

/// One MAPPO update and its optimisers (docs/design.md §4).
struct PpoSection {
  int num_arenas = 16;       ///< arenas stepped together, E
  int rollout_steps = 2048;  ///< steps per arena per update, T (batch = E·T team steps)
  int epochs = 8;            ///< passes over the batch per update
  int minibatches = 8;       ///< minibatches per epoch (batch / minibatches team steps each)
  double actor_lr = 4e-4;    ///< initial Adam learning rate of the actor
  double critic_lr = 4e-4;   ///< initial Adam learning rate of the critic
  Schedule lr_schedule = Schedule::kLinear;  ///< linear (to lr·lr_final_fraction) | constant
  double lr_final_fraction = 0.0;  ///< learning rate at the end, as a fraction of the initial one
  double adam_eps = 1e-5;          ///< Adam epsilon (PyTorch placement: outside the sqrt)
  double adam_beta1 = 0.9;         ///< Adam first-moment decay
  double adam_beta2 = 0.999;       ///< Adam second-moment decay
  double clip_ratio = 0.2;         ///< PPO ratio clip, ε: ratio kept in [1-ε, 1+ε]
  double clip_value = 0.2;         ///< value clip: |V - V_old| <= clip_value in the loss (0 = off)
  double max_grad_norm = 15.0;     ///< global-norm gradient clipping per network (0 = off)
  double entropy_coef = 0.01;      ///< entropy bonus coefficient (at the start, when annealed)
  Schedule entropy_schedule = Schedule::kConstant;  ///< constant (ref) | linear (to ..._final)
  double entropy_coef_final = 0.01;  ///< entropy coefficient at total_steps (linear only)
  double gamma = 0.99;               ///< discount per step
  double gae_lambda = 0.95;          ///< GAE λ
  bool normalize_advantages = true;  ///< (A - mean) / (std + 1e-8) per minibatch (ref: on)
  /// *(ours)* Critic learns normalised returns (running mean / variance, MAPPO's ValueNorm).
  bool value_normalization = false;
  double value_norm_beta = 0.99999;  ///< decay of the value normaliser's running moments
  double reward_scale = 1.0;         ///< *(ours)* rewards multiplied by this before GAE
  /// *(ours)* At a time-limit end, bootstrap from V(last state) instead of treating it as terminal.
  bool bootstrap_timeouts = false;
  /// *(ours)* Append the fraction of the episode's time remaining to the critic's state.
  bool critic_time_input = false;
  /// *(ours)* Privileged-teacher imitation: the scripted oracle (which knows every robot's goal,
  /// sim/oracle.h) labels every state the team visits, and the actor loss gains
  /// `teacher_coef · mean(-log π(a_oracle | o))` (DAgger-style: the states come from the team's
  /// own sampled rollouts, so the PPO data stays on-policy). The robots still see only their
  /// observations and messages: to imitate the oracle they must learn to tell each other their
  /// goals. 0 = off (ref).
  double teacher_coef = 0.0;
  /// *(ours)* Who gives the imitation labels: `oracle` (the scripted expert above), `learned` (the
  /// greedy action of a privileged actor, a learned network read from teacher_weights: run on
  /// the centralized state of every visited step with its own memory) or `none` (no labels;
  /// the oracle is never called, teacher_agreement is NaN). A recipe with `learned` or `none`
  /// uses no scripted expert at any stage.
  Teacher teacher = Teacher::kOracle;
  /// Weight file of the learned teacher (ppo.teacher = learned): a model of the run's num_agents
  /// with actor_input = state. Resolved against the working directory.
  std::string teacher_weights;
  /// The coefficient decays linearly to 0 at this many env steps (0 = it never decays).
  int64_t teacher_decay_steps = 0;
  /// *(ours)* Binarized messages (model.bits > 0): weight of the codec's reconstruction loss on
  /// the actor, the mean squared error between each message (h, c) and what the receiver decodes
  /// from its bits (BackwardArgs::codec_recon_coef); pushes the codec, and the senders, towards
  /// bits that keep what the message carries. 0 = off.
  double codec_recon_coef = 0.0;
  /// *(ours)* Bit dropout (model.bits > 0), a curriculum towards fewer bits: bits
  /// bit_dropout_keep.. of every actor message are dropped (ForwardArgs::bit_drop_prob) with a
  /// probability rising linearly from 0 at env step 0 to 1 at bit_dropout_steps (0: 1 from the
  /// start), in acting and in training alike. Once it is 1 the model is its first
  /// bit_dropout_keep bits: `fcmnet export --keep-bits K` writes it as a K-bit model. Meant for a
  /// warm start (--init-weights) from a model with more bits. 0 = off.
  int bit_dropout_keep = 0;
  int64_t bit_dropout_steps = 0;
  /// *(ours)* Goal probe: a linear head beside the actor reads each robot's own (hidden) goal
  /// from the features its policy head sees (goalProbeLoss in ppo_loss.h). The probe always
  /// trains, on its own, and metrics.csv reports how well it reads the goals (goal_rmse_m,
  /// goal_rmse_worst_m): a measure of what the messages tell each robot. With a weight > 0 its
  /// loss, times this weight, is also back-propagated into the actor: through the channels and
  /// the codec to the robots that send, an auxiliary target of "tell the receiver its goal".
  /// 0 = off (the probe then only measures).
  double goal_aux_coef = 0.0;
  /// *(ours)* Binarized messages (model.bits > 0) with the stochastic binarizer: weight of the
  /// bit-noise penalty on the actor, the mean variance 1 - x² of the sampled bits around the
  /// codec's output x (BackwardArgs::codec_noise_coef). It pushes the senders towards bits they
  /// choose (|x| -> 1) rather than draw, so that every message carries its 20 bits and a team
  /// trained with sampled bits can act with sign bits. 0 = off; metrics.csv reports the
  /// variance (bit_noise) either way.
  double bit_noise_coef = 0.0;
  /// The weight is 0 before env step bit_noise_start_steps, then rises linearly to
  /// bit_noise_coef over bit_noise_ramp_steps env steps (0 = at once). A start beyond 0 lets a
  /// run resumed to a longer total (--resume) begin its penalty where it was resumed.
  int64_t bit_noise_start_steps = 0;
  int64_t bit_noise_ramp_steps = 0;
};

/// *(ours)* Success-radius curriculum: start wide, shrink towards arena.success_radius_m each time
/// the team succeeds often enough.
struct CurriculumSection {
  bool enabled = false;
  double start_radius_m = 0.5;     ///< initial success radius [m] (>= arena.success_radius_m)
  double shrink_factor = 0.8;      ///< radius <- max(final, radius · shrink_factor) on promotion
  double success_threshold = 0.5;  ///< fraction of training episodes solved that promotes
  int window_episodes = 64;        ///< episodes over which the success fraction is measured
};

/// Bookkeeping of a run.
struct RunSection {
  int64_t seed = 0;                 ///< master seed: arenas, initial weights, shuffling
  int threads = 2;                  ///< worker threads for rollouts and the model
  int64_t total_steps = 100000000;  ///< arena steps of the whole run (E·T per update) (ref 1e8)
  int64_t eval_interval_steps = 100000;  ///< evaluate every this many arena steps
  int eval_episodes = 16;                ///< greedy episodes per evaluation
  int checkpoint_every_updates = 10;     ///< write a checkpoint every this many updates
  int keep_checkpoints = 3;              ///< how many checkpoints to keep (the newest ones)
  int plot_every_updates = 10;           ///< redraw the learning-curve PNG every this many updates
  int max_nonfinite_updates = 5;         ///< stop after this many consecutive NaN/Inf updates
  /// Stop after this update (checkpoint and weights written) although total_steps is not reached
  /// (0 = run to total_steps). The schedules still run over total_steps: a branch point. A later
  /// --resume with 0 continues the run as if it had not stopped (with another total_steps, a
  /// new stage from there).
  int64_t stop_at_update = 0;
  /// Every this many updates, write the actor to snapshots/update_NNNNNN.safetensors (actor-only,
  /// kept; 0 = off): the inputs of weight averaging (`fcmnet average`).
  int snapshot_every_updates = 0;
  /// With threads > 1: how long an idle worker thread (and the trainer's thread waiting for one)
  /// polls for its next piece of work before it sleeps [us]; 0 = sleep at once. A wake-up from
  /// sleep took 40-75 us on the 2-core VM it was measured on, and a rollout step hands work over
  /// once per step (docs/performance.md). Speed only: the results do not depend on it.
  int pool_spin_us = 100;
};

/// The StarCraft-style micromanagement task (task: smac; docs/smac.md). model.num_agents must be
/// the map's number of agents; the episode limit is the map's (arena.* is not read).
struct SmacSection {
  /// The map: config/smac/maps/<map>.json under data_dir (2m_vs_1z, 3m, 2c_vs_64zg, 3s_vs_3z,
  /// 3s_vs_4z, 10m_vs_11m, 5m_vs_6m).
  std::string map = "3m";
  /// The folder holding units.json and maps/; a relative path is taken from the working
  /// directory.
  std::string data_dir = "config/smac";
  /// The critic state of an agent: its own observation, then the global state (the reference
  /// FCMNet's, runner.py: concatenate(obs, state)); false: the global state alone (the same for
  /// every agent).
  bool critic_own_obs = true;
};

/// All options of a training run. Defaults: the reference recipe (config/reference.yaml).
struct TrainOptions {
  /// The task (a key of the top level, `task: smac`): pathfinding (the arena) | smac.
  TaskKind task = TaskKind::kPathfinding;
  ModelSection model;
  ArenaSection arena;
  PpoSection ppo;
  CurriculumSection curriculum;
  RunSection run;
  SmacSection smac;  ///< read with task = smac
};

/// Loads `yaml_path` (empty: start from the defaults) and then applies `overrides`, each
/// `section.key=value`, in order. Validates every value and the cross-field constraints. A file
/// without a single key (empty, or comments only) and a section or key given twice are errors.
/// @throw ConfigError naming the file or override, the key, the value and what is allowed.
TrainOptions loadTrainOptions(const std::string& yaml_path,
                              const std::vector<std::string>& overrides = {});

/// Parses YAML text (`source` names it in errors), then applies `overrides` as above; text
/// without a key is an error, as is a repeated section or key (yaml-cpp itself keeps the last).
TrainOptions parseTrainOptions(const std::string& yaml_text, const std::string& source,
                               const std::vector<std::string>& overrides = {});

/// Applies one `section.key=value` override. @throw ConfigError.
void applyOverride(TrainOptions& opts, const std::string& assignment);

/// Checks ranges and cross-field constraints (minibatches <= batch, curriculum radius, ...).
/// @throw ConfigError.
void validate(const TrainOptions& opts);

/// The effective configuration as YAML, every key present, in the file layout above; reals are
/// written with the fewest digits that read back to the same double, so
/// parseTrainOptions(toYaml(o)) reproduces `o` exactly.
std::string toYaml(const TrainOptions& opts);

/// All dotted keys, in file order (for help texts and tests).
std::vector<std::string> trainOptionKeys();

}  // namespace fcmnet::train
