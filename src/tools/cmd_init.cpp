// `fcmnet init`: writes freshly initialised weights (docs/design.md §2 init) for a model config.
#include <iostream>

#include "command.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/weights_file.h"

namespace fcmnet::tools {
namespace {

int runInit(Args& args) {
  ModelConfig c;
  c.variant =
      parseVariant("--variant", args.choice("variant", "fcmnet", {"fcmnet", "nocomm", "commnet"}));
  const uint64_t seed = static_cast<uint64_t>(args.integer("seed", 0, 0, INT64_MAX));
  const std::string out = args.requiredStr("out");
  c.num_agents = static_cast<int>(args.integer("agents", 5, 1, 64));
  c.hidden = static_cast<int>(args.integer("hidden", 64, 1, 1024));
  c.actor_embed = static_cast<int>(args.integer("actor-embed", 128, 1, 4096));
  c.critic_embed = static_cast<int>(args.integer("critic-embed", 256, 1, 4096));
  c.order = parseMessageOrder("--order", args.choice("order", "fixed", {"fixed", "random"}));
  c.loss_prob = args.real("loss-prob", 0.0, 0.0, 0.999999);
  c.bits = static_cast<int>(args.integer("bits", 0, 0, 64));
  c.commnet_rounds = static_cast<int>(args.integer("commnet-rounds", 1, 1, 16));
  c.binarizer =
      parseBinarizer("--binarizer", args.choice("binarizer", "sign", {"sign", "stochastic"}));
  const bool actor_only = args.flag("actor-only");
  args.finish();
  try {
    c.validate();
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  const NetworkSpec as = actorSpec(c), cs = criticSpec(c);
  Parameters<float> actor(as.layout()), critic(cs.layout());
  initParameters(as, actor, seed);
  initParameters(cs, critic, seed ^ 0x5bd1e995ULL);
  if (actor_only) {
    saveWeights(out, c, actor);
    std::cout << "wrote " << out << ": " << c.describe() << ", " << actor.size()
              << " actor parameters (actor-only file)\n";
  } else {
    saveWeights(out, c, actor, critic);
    std::cout << "wrote " << out << ": " << c.describe() << ", " << actor.size() << " actor + "
              << critic.size() << " critic parameters\n";
  }
  return 0;
}

FCMNET_COMMAND({"init",
                "write freshly initialised weights",
                "--out W [--variant fcmnet|nocomm|commnet] [--seed S] [--agents N] [--hidden H]\n"
                "  [--actor-embed E] [--critic-embed E] [--order fixed|random] [--loss-prob P]\n"
                "  [--bits 0|B] [--binarizer sign|stochastic] [--commnet-rounds R] [--actor-only]\n"
                "  --actor-only: no critic in the file (what robots need; the actor is the same\n"
                "  as without the flag for the same seed)",
                &runInit,
                {"actor-only"}});

}  // namespace
}  // namespace fcmnet::tools
