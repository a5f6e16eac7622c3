// `fcmnet export --weights IN --out OUT [--actor-only] [--keep-bits K] [--sign KEY
// --signed-version N]`: rewrites a weight file after full validation, optionally without its critic
// (an actor-only file, what robots need), with its binarized messages cut to their first K bits,
// or signed for robots that check signatures (docs/security.md).
#include <iostream>
#include <memory>
#include <stdexcept>
#include <string>

#include "command.h"
#include "fcmnet/core/io.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/core/weights_signing.h"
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
  const std::string sign = args.str("sign", "");
  const bool has_version = args.has("signed-version");
  const int64_t signed_version = args.integer("signed-version", 1, 0, 4294967295LL);
  args.finish();
  if (sign.empty() && has_version)
    throw UsageError("--signed-version " + std::to_string(signed_version) +
                     " is the version of a signed file: give --sign SECRET_KEY_FILE too");
  if (!sign.empty() && !has_version)
    throw UsageError("--sign " + sign +
                     ": give --signed-version N, the weights version robots compare (a robot "
                     "takes a signed file only when N is newer than the version it runs)");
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
  std::unique_ptr<WeightsSecretKey> key;
  if (!sign.empty()) {
    try {
      key = std::make_unique<WeightsSecretKey>(loadWeightsSecretKey(sign));
    } catch (const WeightsKeyError& e) {
      throw UsageError(std::string("--sign: ") + e.what());
    }
  }
  std::cout << "wrote " << out << ": "
            << writeWeightsReport(out, w, actor_only, key.get(), uint32_t(signed_version)) << "\n";
  return 0;
}

FCMNET_COMMAND({"export",
                "validate and rewrite a weight file, optionally actor-only",
                "--weights IN|RUN_DIR --out OUT [--actor-only] [--keep-bits K]\n"
                "  [--binarizer sign|stochastic] [--sign SECRET_KEY --signed-version N]\n"
                "  Loads IN with every check, writes OUT atomically (OUT may be IN).\n"
                "  RUN_DIR: the newest checkpoint of an `fcmnet train` run (actor and critic).\n"
                "  --actor-only: leave the critic out (robots run only the actor).\n"
                "  --keep-bits K: a binarized model's messages cut to their first K bits\n"
                "  (the codecs' last encoder and first decoder layers sliced): the model\n"
                "  with bits K.. of every message at 0, as a K-bit model.\n"
                "  --binarizer: how the binarized model acts (evaluation, robots): sign(x) or\n"
                "  bits sampled from the step key as in training; stored in the file.\n"
                "  --sign: sign OUT with this secret key file (fcmnet signkey) as weights\n"
                "  version N (--signed-version), for robots with ~weights_public_key.",
                &runExport,
                {"actor-only"}});

}  // namespace
}  // namespace fcmnet::tools
