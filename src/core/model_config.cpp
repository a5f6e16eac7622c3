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

void ModelConfig::validate() const {
  if (variant != "fcmnet" && variant != "nocomm" && variant != "commnet")
    throw std::invalid_argument("ModelConfig.variant = '" + variant +
                                "': must be one of fcmnet|nocomm|commnet");
  checkRange("num_agents", num_agents, 1, 64);
  checkRange("hidden", hidden, 1, 1024);
  checkRange("actor_embed", actor_embed, 1, 4096);
  checkRange("critic_embed", critic_embed, 1, 4096);
  checkRange("num_actions", num_actions, 2, 64);
  checkRange("bits", bits, 0, 64);
  checkRange("commnet_rounds", commnet_rounds, 1, 16);
  checkRange("input_fourier", input_fourier, 0, 8);
  if (actor_input != "observation" && actor_input != "state" && actor_input != "own_state")
    throw std::invalid_argument("ModelConfig.actor_input = '" + actor_input +
                                "': must be observation|state|own_state");
  if (order != "fixed" && order != "random")
    throw std::invalid_argument("ModelConfig.order = '" + order + "': must be fixed|random");
  if (!(loss_prob >= 0.0 && loss_prob < 1.0))
    throw std::invalid_argument("ModelConfig.loss_prob = " + std::to_string(loss_prob) +
                                ": must be in [0, 1)");
  if (variant != "fcmnet" && bits != 0)
    throw std::invalid_argument("ModelConfig.bits = " + std::to_string(bits) + ": variant '" +
                                variant + "' has no messages to binarize (bits must be 0)");
  if (binarizer != "sign" && binarizer != "stochastic")
    throw std::invalid_argument("ModelConfig.binarizer = '" + binarizer +
                                "': must be sign|stochastic");
  if (bits == 0 && binarizer != "sign")
    throw std::invalid_argument("ModelConfig.binarizer = '" + binarizer +
                                "': real-valued messages (bits = 0) have nothing to binarize "
                                "(must be sign)");
  if (variant != "fcmnet" && loss_prob != 0.0)
    throw std::invalid_argument("ModelConfig.loss_prob = " + std::to_string(loss_prob) +
                                ": variant '" + variant + "' has no messages to lose (must be 0)");
}

std::string ModelConfig::describe() const {
  std::ostringstream os;
  os << "variant=" << variant << " num_agents=" << num_agents << " obs_dim=" << obsDim()
     << " state_dim=" << stateDim() << " hidden=" << hidden << " actor_embed=" << actor_embed
     << " critic_embed=" << critic_embed << " num_actions=" << num_actions << " order=" << order
     << " loss_prob=" << loss_prob << " bits=" << bits;
  if (bits > 0) os << " binarizer=" << binarizer;
  if (variant == "commnet") os << " commnet_rounds=" << commnet_rounds;
  if (input_fourier > 0) os << " input_fourier=" << input_fourier;
  if (privileged()) os << " actor_input=" << actor_input;
  return os.str();
}

const float* ModelConfig::actorInput(int rows, const float* obs, const float* states,
                                     std::vector<float>& scratch) const {
  if (actor_input == "observation") return obs;
  if (actor_input == "state") return states;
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
         input_fourier == o.input_fourier && actor_input == o.actor_input;
}

}  // namespace fcmnet
