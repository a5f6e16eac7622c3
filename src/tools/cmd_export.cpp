// `fcmnet export --weights IN --out OUT [--actor-only] [--keep-bits K]`: rewrites a weight file
// after full validation, optionally without its critic (an actor-only file, what robots need) or
// with its binarized messages cut to their first K bits.
#include <iostream>
#include <stdexcept>
#include <string>

#include "command.h"
#include "fcmnet/core/io.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/weights_file.h"
#include "run_weights.h"

namespace fcmnet::tools {
namespace {

int runExport(Args& args) {
  const std::string in = args.requiredStr("weights");
  const std::string out = args.requiredStr("out");
  const bool actor_only = args.flag("actor-only");
  const int keep = int(args.integer("keep-bits", 0, 0, 64));
  const bool has_binarizer = args.has("binarizer");
  const Binarizer binarizer =
      parseBinarizer("--binarizer", args.choice("binarizer", "sign", {"sign", "stochastic"}));
  args.finish();
  if (!args.positional().empty())
    throw UsageError("unexpected argument '" + args.positional()[0] + "'");
  WeightsFile w = loadWeightsOrRun(in).weights;
  if (keep != 0) {
    try {
      w.actor = keepMessageBits(w.config, w.actor, keep);
    } catch (const std::invalid_argument& e) {
      throw UsageError("--keep-bits " + std::to_string(keep) + " (" + in + "): " + e.what());
    }
    w.config.bits = keep;
  }
  if (has_binarizer) replaceBinarizer(w.config, binarizer, in);
  std::cout << "wrote " << out << ": " << writeWeightsReport(out, w, actor_only) << "\n";
  return 0;
}

FCMNET_COMMAND({"export",
                "validate and rewrite a weight file, optionally actor-only",
                "--weights IN|RUN_DIR --out OUT [--actor-only] [--keep-bits K]\n"
                "  [--binarizer sign|stochastic]\n"
                "  Loads IN with every check, writes OUT atomically (OUT may be IN).\n"
                "  RUN_DIR: the newest checkpoint of an `fcmnet train` run (actor and critic).\n"
                "  --actor-only: leave the critic out (robots run only the actor).\n"
                "  --keep-bits K: a binarized model's messages cut to their first K bits\n"
                "  (the codecs' last encoder and first decoder layers sliced): the model\n"
                "  with bits K.. of every message at 0, as a K-bit model.\n"
                "  --binarizer: how the binarized model acts (evaluation, robots): sign(x) or\n"
                "  bits sampled from the step key as in training; stored in the file.",
                &runExport,
                {"actor-only"}});

}  // namespace
}  // namespace fcmnet::tools
