#pragma once
/// @file model_config.h
/// The configuration of an FCMNet model (docs/design.md §2): variant, sizes and communication
/// settings. Stored in the weight file's metadata.

#include <string>
#include <string_view>
#include <vector>

namespace fcmnet {

/// The choices of a model are enums in code; files, parameters, the CLI and messages spell them
/// as the words below (toString), and parseX is the one way back: it throws
/// std::invalid_argument "<field> = '<value>': must be one of <a|b|c>".

/// The network variant (docs/design.md §2): fcmnet | nocomm | commnet.
enum class Variant { kFcmnet, kNocomm, kCommnet };
/// The robot order of the message chains: fixed | random (a permutation per step).
enum class MessageOrder { kFixed, kRandom };
/// How an encoder's outputs become message bits: sign | stochastic.
enum class Binarizer { kSign, kStochastic };
/// What the actor reads: observation | state | own_state.
enum class ActorInput { kObservation, kState, kOwnState };

std::string toString(Variant v);
std::string toString(MessageOrder o);
std::string toString(Binarizer b);
std::string toString(ActorInput a);
/// The value spelled `s`; `field` names the setting in the error ("ModelConfig.variant", "~order").
Variant parseVariant(std::string_view field, const std::string& s);
MessageOrder parseMessageOrder(std::string_view field, const std::string& s);
Binarizer parseBinarizer(std::string_view field, const std::string& s);
ActorInput parseActorInput(std::string_view field, const std::string& s);

/// Model configuration. Defaults are the reference settings for n = 5.
struct ModelConfig {
  Variant variant = Variant::kFcmnet;
  int num_agents = 5;                         ///< n, [1, 64]
  int hidden = 64;                            ///< H of every LSTM cell, [1, 1024]
  int actor_embed = 128;                      ///< actor encoder width, [1, 4096]
  int critic_embed = 256;                     ///< critic encoder width, [1, 4096]
  int num_actions = 5;                        ///< categorical actions, [2, 128]
  MessageOrder order = MessageOrder::kFixed;  ///< random: one permutation per (seed, episode, step)
  double loss_prob = 0.0;                     ///< probability that an actor message is lost, [0, 1)
  int bits = 0;            ///< 0: real-valued messages; 1..64: binarized actor messages
  int commnet_rounds = 1;  ///< commnet only: communication rounds per step, [1, 16]
  /// Binarized models: how a robot turns its encoder's outputs into bits when it acts (evaluation,
  /// the ROS team): `sign` (docs/design.md §2) or `stochastic` (*ours*: it samples them as the
  /// training binarizer does, from the step key; every sender draws its own bits, nothing extra is
  /// sent). Real-valued models: `sign`.
  Binarizer binarizer = Binarizer::kSign;
  /// *(ours)* Fourier input features of the actor, [0, 8]: with K > 0 the actor's encoder also
  /// sees sin(2^k·π·o_j) and cos(2^k·π·o_j) of every observation value o_j for k < K, through
  /// its own weight `actor.encoder_fourier.weight` [actor_embed][2K·obsDim()] (zero-initialised:
  /// a fresh one adds nothing, so a warm start from a model without it starts as that model).
  /// Sharp functions of the goals (a fine code in few message bits) are then easy to learn.
  /// 0 = the raw observation alone (docs/design.md §2).
  int input_fourier = 0;
  /// *(ours)* What the actor reads: `observation` (the robot's own observation, obsDim();
  /// docs/design.md §2), `state` (the centralized critic state of the robot, stateDim(), which
  /// holds its own goal) or `own_state` (its first kOwnStateDim values: own position, goal and
  /// velocity; a network of the same shape for every n). `state` and `own_state` make a
  /// *privileged* actor: a learned teacher for training (ppo.teacher = learned), never a robot's
  /// policy: RobotStep and the ROS nodes refuse it.
  ActorInput actor_input = ActorInput::kObservation;
  /// Another task's observation and critic-state sizes per agent (train/task.h: e.g. a SMAC
  /// map's), [0, 65536]; 0 (the default) = the path-finding arena's, the formulas below. Written
  /// to the weight file's obs_dim / state_dim as before, read back when they differ from the
  /// formulas.
  int task_obs_dim = 0;
  int task_state_dim = 0;

  /// Observation size of one robot: own position (2), velocity (2), other robots' goals 2(n-1)
  /// (or task_obs_dim).
  int obsDim() const { return task_obs_dim > 0 ? task_obs_dim : 4 + 2 * (num_agents - 1); }
  /// Critic state size of one robot: own position, goal, velocity (6), all positions, goals,
  /// velocities (6n) (or task_state_dim).
  int stateDim() const { return task_state_dim > 0 ? task_state_dim : 6 + 6 * num_agents; }
  /// Size of one robot's actor input: obsDim() or, for a privileged actor, stateDim().
  int actorInDim() const {
    return actor_input == ActorInput::kState      ? stateDim()
           : actor_input == ActorInput::kOwnState ? kOwnStateDim
                                                  : obsDim();
  }
  /// Whether the actor's layout is the same for every team size (a nocomm actor that reads its own
  /// state alone), so that one trained on n robots acts for any other number (num_agents set).
  bool actorServesAnyTeamSize() const {
    return variant == Variant::kNocomm && actor_input == ActorInput::kOwnState;
  }
  /// Whether the actor reads (part of) the centralized state (actor_input = state | own_state).
  bool privileged() const { return actor_input != ActorInput::kObservation; }
  /// The actor's input for `rows` robots, [rows][actorInDim()], given their observations
  /// [rows][obsDim()] and raw critic states [rows][stateDim()]: `obs`, `states` or, for
  /// own_state, the states' first kOwnStateDim columns copied into `scratch`.
  const float* actorInput(int rows, const float* obs, const float* states,
                          std::vector<float>& scratch) const;

  /// Values of a critic state that are the robot's own: position (2), goal (2), velocity (2).
  static constexpr int kOwnStateDim = 6;
  bool randomOrder() const { return order == MessageOrder::kRandom; }
  /// Whether acting samples the message bits (binarized model with binarizer `stochastic`).
  bool stochasticBits() const { return bits > 0 && binarizer == Binarizer::kStochastic; }

  /// @throw std::invalid_argument naming the field, its value and what is allowed.
  void validate() const;
  /// Human-readable one-line description.
  std::string describe() const;
  bool operator==(const ModelConfig& o) const;
  bool operator!=(const ModelConfig& o) const { return !(*this == o); }
};

}  // namespace fcmnet
