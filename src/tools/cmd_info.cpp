// `fcmnet info W`: describes a weight file (config, whether it holds a critic, parameter counts
// per network and tensor, and a note for an older format whose check covers less).
#include <iostream>
#include <nlohmann/json.hpp>

#include "command.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/weights_file.h"

namespace fcmnet::tools {
namespace {

int runInfo(Args& args) {
  const bool as_json = args.flag("json");
  const bool tensors = args.flag("tensors");
  std::string path = args.str("weights", "");
  args.finish();
  if (path.empty()) {
    if (args.positional().size() != 1) throw UsageError("expected one weight file");
    path = args.positional()[0];
  } else if (!args.positional().empty()) {
    throw UsageError("give the weight file either as --weights or as an argument, not both");
  }
  const WeightsFile w = loadWeights(path);
  const ModelConfig& c = w.config;
  if (as_json) {
    nlohmann::json j;
    j["path"] = path;
    j["config"] = {{"variant", toString(c.variant)},
                   {"num_agents", c.num_agents},
                   {"obs_dim", c.obsDim()},
                   {"state_dim", c.stateDim()},
                   {"hidden", c.hidden},
                   {"actor_embed", c.actor_embed},
                   {"critic_embed", c.critic_embed},
                   {"num_actions", c.num_actions},
                   {"order", toString(c.order)},
                   {"loss_prob", c.loss_prob},
                   {"bits", c.bits},
                   {"binarizer", toString(c.binarizer)},
                   {"input_fourier", c.input_fourier},
                   {"actor_input", toString(c.actor_input)},
                   {"commnet_rounds", c.commnet_rounds}};
    j["critic"] = w.has_critic ? kWeightsCriticIncluded : kWeightsCriticNone;
    j["format_version"] = w.format_version;
    j["integrity_note"] = w.integrity_note;  // "" for a current file
    // Signed files (weights_signing.h): the version signed with, not verified here (no key).
    if (w.is_signed) j["signed_version"] = w.signed_version;
    j["actor_parameters"] = w.actor.size();
    j["critic_parameters"] = w.critic.size();  // 0 in an actor-only file
    if (tensors) {
      for (const Parameters<float>* p : {&w.actor, &w.critic})
        for (const TensorInfo& t : p->tensors()) j["tensors"][t.name] = t.shape;
    }
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::cout << path << "\n  " << c.describe() << "\n  actor:  " << w.actor.size() << " parameters ("
            << w.actor.tensors().size() << " tensors)\n  critic: ";
  if (w.has_critic)
    std::cout << w.critic.size() << " parameters (" << w.critic.tensors().size() << " tensors)\n";
  else
    std::cout << "none (actor-only file)\n";
  if (!w.integrity_note.empty()) std::cout << "  note: " << w.integrity_note << "\n";
  if (w.is_signed)
    std::cout << "  signed as weights version " << w.signed_version
              << " (not verified here: robots check it with ~weights_public_key)\n";
  if (tensors)
    for (const Parameters<float>* p : {&w.actor, &w.critic})
      for (const TensorInfo& t : p->tensors()) {
        std::cout << "  " << t.name << " [";
        for (size_t i = 0; i < t.shape.size(); ++i) std::cout << (i ? ", " : "") << t.shape[i];
        std::cout << "]\n";
      }
  return 0;
}

FCMNET_COMMAND({"info",
                "describe a weight file",
                "W [--json] [--tensors]   (or --weights W)",
                &runInfo,
                {"json", "tensors"}});

}  // namespace
}  // namespace fcmnet::tools
