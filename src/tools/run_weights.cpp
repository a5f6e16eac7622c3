#include "run_weights.h"

#include <cstring>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <vector>

#include "command.h"
#include "fcmnet/core/io.h"
#include "fcmnet/core/network.h"
#include "fcmnet/train/checkpoint.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/trainer.h"

namespace fcmnet::tools {
namespace {

// The checkpoint blob `key` into `p`, or an error naming both sizes.
void copyBlob(const train::CheckpointDir::Loaded& c, const std::string& key, Parameters<float>& p) {
  const std::string& blob = c.ckpt.get(key);
  if (blob.size() != p.size() * sizeof(float))
    throw std::runtime_error("--weights: checkpoint '" + c.path + "' holds " +
                             std::to_string(blob.size() / sizeof(float)) + " " + key +
                             " values, its options describe " + std::to_string(p.size()));
  std::memcpy(p.data(), blob.data(), blob.size());
}

}  // namespace

std::string writeWeightsReport(const std::string& out, WeightsFile w, bool actor_only,
                               const WeightsSecretKey* sign, uint32_t signed_version) {
  const bool had_critic = w.has_critic;
  if (actor_only) {
    w.has_critic = false;
    w.critic = Parameters<float>();
  }
  // Validated in full before the atomic write: OUT may be an input.
  const std::string bytes = sign ? signWeights(w, signed_version, *sign) : saveWeightsToBytes(w);
  writeFileAtomic(out, bytes);
  return w.config.describe() + ", " + std::to_string(w.actor.size()) + " actor parameters, " +
         (w.has_critic ? std::to_string(w.critic.size()) + " critic parameters"
                       : std::string(had_critic ? "critic removed (actor-only file)"
                                                : "no critic (actor-only file)")) +
         ", " + std::to_string(bytes.size()) + " bytes" +
         (sign ? ", signed as weights version " + std::to_string(signed_version) : std::string());
}

RunWeights loadWeightsOrRun(const std::string& path) {
  RunWeights r;
  if (!std::filesystem::is_directory(path)) {
    r.weights = loadWeights(path);
    r.source = path;
    // An older file (the shipped models): what its integrity check does not cover.
    if (!r.weights.integrity_note.empty())
      std::cerr << "note: " << path << ": " << r.weights.integrity_note << "\n";
    return r;
  }
  const std::string dir = path + "/checkpoints";
  if (!std::filesystem::is_directory(dir))
    throw std::runtime_error("--weights: '" + path +
                             "' is a directory without checkpoints/ (expected a weight file or a "
                             "run directory of fcmnet train)");
  train::CheckpointDir cd(dir, 1000000);
  std::vector<std::string> warnings;
  auto c = cd.loadLatest(&warnings);
  for (const auto& w : warnings) std::cerr << "warning: " << w << "\n";
  if (!c) throw std::runtime_error("--weights: no loadable checkpoint in '" + dir + "'");
  const train::TrainOptions o =
      train::parseTrainOptions(c->ckpt.get("options.yaml"), c->path + ":options.yaml");
  WeightsFile& w = r.weights;
  w.config = train::modelConfigFrom(o);
  w.actor = Parameters<float>(actorSpec(w.config).layout());
  copyBlob(*c, "actor_params", w.actor);
  if (o.ppo.critic_time_input || o.model.critic_variant != train::CriticVariant::kSame) {
    // that critic reads one more input than a weight file's critic, or is another network
    // (docs/design.md §2 layout)
    std::cerr << "note: " << c->path << ": critic left out (trained with "
              << (o.ppo.critic_time_input ? "ppo.critic_time_input" : "model.critic_variant")
              << ": not the weight file's critic layout)\n";
    w.has_critic = false;
  } else {
    w.critic = Parameters<float>(criticSpec(w.config).layout());
    copyBlob(*c, "critic_params", w.critic);
    w.has_critic = true;
  }
  r.source = c->path;
  return r;
}

void replaceBinarizer(ModelConfig& config, Binarizer binarizer, const std::string& source) {
  config.binarizer = binarizer;
  try {
    config.validate();
  } catch (const std::invalid_argument& e) {
    throw UsageError("--binarizer " + toString(binarizer) + " (" + source + "): " + e.what());
  }
}

}  // namespace fcmnet::tools
