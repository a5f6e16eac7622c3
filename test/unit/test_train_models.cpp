// The shipped models (models/, issue 7): each weight file loads, matches the options it was
// trained with (models/<name>.yaml, written by scripts/train_models) and its record
// (models/<name>.json); and the FCMNet team beats the team that cannot talk (nocomm) on a fixed
// set of seeded greedy episodes by a statistically clear margin computed here.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fcmnet/core/weights_file.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/trainer.h"

namespace {

const std::vector<std::string> kShipped = {"fcmnet_fixed", "fcmnet_random", "fcmnet_bin20",
                                           "fcmnet_loss3", "nocomm",        "commnet"};

struct Stats {
  double mean = 0, var = 0;
  int n = 0;
};

Stats lengthStats(const fcmnet::train::EvalResult& r) {
  Stats s;
  s.n = int(r.lengths.size());
  for (int l : r.lengths) s.mean += l;
  s.mean /= s.n;
  for (int l : r.lengths) s.var += (l - s.mean) * (l - s.mean);
  s.var /= (s.n - 1);
  return s;
}

fcmnet::train::EvalResult evalModel(const std::string& name, int episodes, uint64_t seed) {
  const fcmnet::WeightsFile w = fcmnet::loadWeights("models/" + name + ".safetensors");
  fcmnet::sim::ArenaOptions arena;
  arena.num_agents = w.config.num_agents;
  arena.validate();
  return fcmnet::train::evaluateGreedy(w.config, w.actor, arena, episodes, seed, 1);
}

}  // namespace

TEST(ShippedModels, EachMatchesItsRecordedConfig) {
  int found = 0;
  for (const std::string& name : kShipped) {
    const std::string base = "models/" + name;
    if (!std::filesystem::exists(base + ".safetensors")) {
      ADD_FAILURE() << base << ".safetensors is missing (scripts/train_models " << name << ")";
      continue;
    }
    ++found;
    const fcmnet::WeightsFile w = fcmnet::loadWeights(base + ".safetensors");
    const fcmnet::train::TrainOptions o = fcmnet::train::loadTrainOptions(base + ".yaml");
    EXPECT_EQ(w.config, fcmnet::train::modelConfigFrom(o)) << name;
    std::ifstream js(base + ".json");
    ASSERT_TRUE(js) << base << ".json is missing";
    const nlohmann::json rec = nlohmann::json::parse(js);
    EXPECT_EQ(rec.at("name").get<std::string>(), name);
    // Trained for the whole budget of its options (not a partial run): the last update is the
    // first to reach run.total_steps.
    const int64_t steps = rec.at("env_steps").get<int64_t>();
    EXPECT_GE(steps, o.run.total_steps) << name;
    EXPECT_LT(steps, o.run.total_steps + int64_t(o.ppo.num_arenas) * o.ppo.rollout_steps) << name;
    EXPECT_GT(rec.at("wall_time_s").get<double>(), 0.0);
  }
  EXPECT_EQ(found, int(kShipped.size()));
}

TEST(ShippedModels, FcmnetBeatsNoCommunication) {
  // 48 episodes each on the same seeds (not those of training or of the trainer's evaluation).
  const auto a = evalModel("fcmnet_fixed", 48, 424242);
  const auto b = evalModel("nocomm", 48, 424242);
  const Stats sa = lengthStats(a), sb = lengthStats(b);
  const double se = std::sqrt(sa.var / sa.n + sb.var / sb.n);
  const double t = (sb.mean - sa.mean) / std::max(se, 1e-9);
  std::printf(
      "greedy mean episode length over 48 seeded episodes: fcmnet %.2f (sd %.2f), "
      "nocomm %.2f (sd %.2f); Welch t = %.1f\n",
      sa.mean, std::sqrt(sa.var), sb.mean, std::sqrt(sb.var), t);
  // Shorter by at least 4 standard errors of the difference (two-sided p < 1e-4) ...
  EXPECT_GT(t, 4.0);
  // ... and by a real margin: at most half the length, with more episodes solved.
  EXPECT_LT(sa.mean, 0.5 * sb.mean);
  EXPECT_GT(a.success_rate, b.success_rate);
}
