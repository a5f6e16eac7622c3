#include "fcmnet/core/model_config.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace fcmnet {

namespace {
void checkRange(const char* field, int v, int lo, int hi) {
  if (v < lo || v > hi)
    throw std::invalid_argument(std::string("ModelConfig.") + field + " = " + std::to_string(v) +
                                ": must be in [" + std::to_string(lo) + ", " + std::to_string(hi) +
                                "]");
}
}  // namespace

namespace {
/// Every value of an enum, in the order its error message lists them.
template <typename E>
struct Values;
template <>
struct Values<Variant> {
  static constexpr Variant all[] = {Variant::kFcmnet, Variant::kNocomm, Variant::kCommnet};
};
template <>
struct Values<MessageOrder> {
  static constexpr MessageOrder all[] = {MessageOrder::kFixed, MessageOrder::kRandom};
};
template <>
struct Values<Binarizer> {
  static constexpr Binarizer all[] = {Binarizer::kSign, Binarizer::kStochastic};
};
template <>
struct Values<ActorInput> {
  static constexpr ActorInput all[] = {ActorInput::kObservation, ActorInput::kState,
                                       ActorInput::kOwnState};
};

template <typename E>
E parseEnum(std::string_view field, const std::string& s) {
  std::string allowed;
  for (const E e : Values<E>::all) {
    if (toString(e) == s) return e;
    allowed += (allowed.empty() ? "" : "|") + toString(e);
  }
  throw std::invalid_argument(std::string(field) + " = '" + s + "': must be one of " + allowed);
}

[[noreturn]] void badValue(const char* type, int v) {
  throw std::invalid_argument(std::string("not a ") + type + " value: " + std::to_string(v));
}
}  // namespace

std::string toString(Variant v) {
  switch (v) {
    case Variant::kFcmnet:
      return "fcmnet";
    case Variant::kNocomm:
      return "nocomm";
    case Variant::kCommnet:
      return "commnet";
  }
  badValue("Variant", static_cast<int>(v));
}

std::string toString(MessageOrder o) {
  switch (o) {
    case MessageOrder::kFixed:
      return "fixed";
    case MessageOrder::kRandom:
      return "random";
  }
  badValue("MessageOrder", static_cast<int>(o));
}

std::string toString(Binarizer b) {
  switch (b) {
    case Binarizer::kSign:
      return "sign";
    case Binarizer::kStochastic:
      return "stochastic";
  }
  badValue("Binarizer", static_cast<int>(b));
}

std::string toString(ActorInput a) {
  switch (a) {
    case ActorInput::kObservation:
      return "observation";
    case ActorInput::kState:
      return "state";
    case ActorInput::kOwnState:
      return "own_state";
  }
  badValue("ActorInput", static_cast<int>(a));
}

Variant parseVariant(std::string_view field, const std::string& s) {
  return parseEnum<Variant>(field, s);
}
MessageOrder parseMessageOrder(std::string_view field, const std::string& s) {
  return parseEnum<MessageOrder>(field, s);
}
Binarizer parseBinarizer(std::string_view field, const std::string& s) {
  return parseEnum<Binarizer>(field, s);
}
ActorInput parseActorInput(std::string_view field, const std::string& s) {
  return parseEnum<ActorInput>(field, s);
}

void ModelConfig::validate() const {
  checkRange("num_agents", num_agents, 1, 64);
  checkRange("hidden", hidden, 1, 1024);
  checkRange("actor_embed", actor_embed, 1, 4096);
  checkRange("critic_embed", critic_embed, 1, 4096);
  checkRange("num_actions", num_actions, 2, 128);
  checkRange("bits", bits, 0, 64);
  checkRange("commnet_rounds", commnet_rounds, 1, 16);
  checkRange("input_fourier", input_fourier, 0, 8);
  checkRange("task_obs_dim", task_obs_dim, 0, 65536);
  checkRange("task_state_dim", task_state_dim, 0, 65536);
  if (!(loss_prob >= 0.0 && loss_prob < 1.0))
    throw std::invalid_argument("ModelConfig.loss_prob = " + std::to_string(loss_prob) +
                                ": must be in [0, 1)");
  if (variant != Variant::kFcmnet && bits != 0)
    throw std::invalid_argument("ModelConfig.bits = " + std::to_string(bits) + ": variant '" +
                                toString(variant) +
                                "' has no messages to binarize (bits must be 0)");
  if (bits == 0 && binarizer != Binarizer::kSign)
    throw std::invalid_argument("ModelConfig.binarizer = '" + toString(binarizer) +
                                "': real-valued messages (bits = 0) have nothing to binarize "
                                "(must be sign)");
  if (variant != Variant::kFcmnet && loss_prob != 0.0)
    throw std::invalid_argument("ModelConfig.loss_prob = " + std::to_string(loss_prob) +
                                ": variant '" + toString(variant) +
                                "' has no messages to lose (must be 0)");
}

std::string ModelConfig::describe() const {
  std::ostringstream os;
  os << "variant=" << toString(variant) << " num_agents=" << num_agents << " obs_dim=" << obsDim()
     << " state_dim=" << stateDim() << " hidden=" << hidden << " actor_embed=" << actor_embed
     << " critic_embed=" << critic_embed << " num_actions=" << num_actions
     << " order=" << toString(order) << " loss_prob=" << loss_prob << " bits=" << bits;
  if (bits > 0) os << " binarizer=" << toString(binarizer);
  if (variant == Variant::kCommnet) os << " commnet_rounds=" << commnet_rounds;
  if (input_fourier > 0) os << " input_fourier=" << input_fourier;
  if (privileged()) os << " actor_input=" << toString(actor_input);
  return os.str();
}

const float* ModelConfig::actorInput(int rows, const float* obs, const float* states,
                                     std::vector<float>& scratch) const {
  if (actor_input == ActorInput::kObservation) return obs;
  if (actor_input == ActorInput::kState) return states;
  const int sd = stateDim();
  scratch.resize(size_t(rows) * kOwnStateDim);
  for (int r = 0; r < rows; ++r)
    std::copy_n(states + size_t(r) * sd, kOwnStateDim, scratch.data() + size_t(r) * kOwnStateDim);
  return scratch.data();
}

bool ModelConfig::operator==(const ModelConfig& o) const {
  return variant == o.variant && num_agents == o.num_agents && hidden == o.hidden &&
         actor_embed == o.actor_embed && critic_embed == o.critic_embed &&
         num_actions == o.num_actions && order == o.order && loss_prob == o.loss_prob &&
         bits == o.bits && commnet_rounds == o.commnet_rounds && binarizer == o.binarizer &&
         input_fourier == o.input_fourier && actor_input == o.actor_input &&
         obsDim() == o.obsDim() && stateDim() == o.stateDim();
}

}  // namespace fcmnet
