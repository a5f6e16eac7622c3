#pragma once
/// @file run_weights.h
/// A weight file, or the newest loadable checkpoint of an `fcmnet train` run directory, as a
/// WeightsFile (shared by `fcmnet eval` and `fcmnet export`).
#include <string>

#include "fcmnet/core/weights_file.h"
#include "fcmnet/core/weights_signing.h"

namespace fcmnet::tools {

struct RunWeights {
  WeightsFile weights;
  std::string source;  ///< the file the parameters came from
};

/// `path`: a weight file (loaded with every check) or a run directory (its checkpoints/: the
/// newest loadable one, actor and critic as trained, the model config from its options; the
/// critic is left out, with a note, when trained with ppo.critic_time_input, whose layout a
/// weight file cannot hold).
/// Warnings about skipped checkpoints, and a weight file's integrity note (an older format), go to
/// std::cerr. @throw std::runtime_error naming what
/// is wrong.
RunWeights loadWeightsOrRun(const std::string& path);

/// `--actor-only` of `fcmnet export` / `fcmnet average`: leaves the critic out (when `actor_only`),
/// writes `w` to `out` atomically and returns what was written, for the command's summary line:
/// "<config>, N actor parameters, <critic>, B bytes" (the critic "removed" when `w` held one).
/// With `sign`: the file is signed (signWeights) with weights version `signed_version`.
std::string writeWeightsReport(const std::string& out, WeightsFile w, bool actor_only,
                               const WeightsSecretKey* sign = nullptr, uint32_t signed_version = 0);

/// The `--binarizer` option of `fcmnet eval` / `fcmnet export`: `config` acts with `binarizer`
/// from now on. Checked by ModelConfig::validate (a real-valued model has nothing to binarize).
/// @throw UsageError naming the option, its value, `source` and what is wrong.
void replaceBinarizer(ModelConfig& config, Binarizer binarizer, const std::string& source);

}  // namespace fcmnet::tools
