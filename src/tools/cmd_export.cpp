// `fcmnet export --weights IN --out OUT [--actor-only]`: rewrites a weight file after full
// validation, optionally without its critic (an actor-only file, what robots need).
#include <iostream>

#include "command.h"
#include "fcmnet/core/io.h"
#include "fcmnet/core/weights_file.h"

namespace fcmnet::tools {
namespace {

int runExport(Args& args) {
  const std::string in = args.requiredStr("weights");
  const std::string out = args.requiredStr("out");
  const bool actor_only = args.flag("actor-only");
  args.finish();
  if (!args.positional().empty())
    throw UsageError("unexpected argument '" + args.positional()[0] + "'");
  WeightsFile w = loadWeights(in);
  const bool had_critic = w.has_critic;
  if (actor_only) {
    w.has_critic = false;
    w.critic = Parameters<float>();
  }
  // Read and validated in full before the atomic write: OUT may be IN.
  const std::string bytes = saveWeightsToBytes(w);
  writeFileAtomic(out, bytes);
  std::cout << "wrote " << out << ": " << w.config.describe() << ", " << w.actor.size()
            << " actor parameters, "
            << (w.has_critic ? std::to_string(w.critic.size()) + " critic parameters"
                             : std::string(had_critic ? "critic removed (actor-only file)"
                                                      : "no critic (actor-only file)"))
            << ", " << bytes.size() << " bytes\n";
  return 0;
}

FCMNET_COMMAND({"export",
                "validate and rewrite a weight file, optionally actor-only",
                "--weights IN --out OUT [--actor-only]\n"
                "  Loads IN with every check, writes OUT atomically (OUT may be IN).\n"
                "  --actor-only: leave the critic out (robots run only the actor).",
                &runExport,
                {"actor-only"}});

}  // namespace
}  // namespace fcmnet::tools
