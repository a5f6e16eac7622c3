// The shipped models (models/): each weight file loads, matches the options it was
// trained with (models/<name>.yaml, written by scripts/train_models) and its record
// (models/<name>.json); and the FCMNet team beats the team that cannot talk (nocomm) on a fixed
// set of seeded greedy episodes by a statistically clear margin computed here.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fcmnet/core/weights_file.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/trainer.h"

namespace {

const std::vector<std::string> kShipped = {"fcmnet_fixed", "fcmnet_random", "fcmnet_bin64",
                                           "fcmnet_bin20", "fcmnet_loss3",  "nocomm",
                                           "commnet"};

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
    fcmnet::ModelConfig expected = fcmnet::train::modelConfigFrom(o);
    // A run with bit dropout trains more bits than it ships: scripts/train_models exports it with
    // `--keep-bits ppo.bit_dropout_keep`.
    if (o.ppo.bit_dropout_keep > 0) expected.bits = o.ppo.bit_dropout_keep;
    EXPECT_EQ(w.config, expected) << name;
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
    if (rec.contains("init_from")) {
      // Warm-started from another shipped run: the record names it as it was, and the totals
      // count both.
      const nlohmann::json& from = rec.at("init_from");
      std::ifstream fs("models/" + from.at("name").get<std::string>() + ".json");
      ASSERT_TRUE(fs) << name << ": init_from names a model without a record";
      const nlohmann::json base = nlohmann::json::parse(fs);
      EXPECT_EQ(from.at("env_steps"), base.at("env_steps")) << name;
      EXPECT_EQ(rec.at("total_env_steps").get<int64_t>(),
                base.at("env_steps").get<int64_t>() + steps)
          << name;
      EXPECT_NEAR(rec.at("total_wall_time_s").get<double>(),
                  base.at("wall_time_s").get<double>() + rec.at("wall_time_s").get<double>(), 1e-6)
          << name;
    }
    if (rec.contains("warm_start")) {
      // Warm-started from this name's earlier model (scripts/train_models INIT=...): the record
      // keeps that one's and the totals count both.
      const nlohmann::json& ws = rec.at("warm_start");
      EXPECT_EQ(ws.at("name").get<std::string>(), name);
      EXPECT_FALSE(rec.contains("init_from")) << name << ": two warm starts";
      EXPECT_FALSE(ws.at("command").get<std::string>().empty()) << name;
      const int64_t before = ws.value("total_env_steps", ws.at("env_steps").get<int64_t>());
      EXPECT_GT(before, 0) << name;
      EXPECT_EQ(rec.at("total_env_steps").get<int64_t>(), before + steps) << name;
      const double wall_before = ws.value("total_wall_time_s", ws.at("wall_time_s").get<double>());
      EXPECT_NEAR(rec.at("total_wall_time_s").get<double>(),
                  wall_before + rec.at("wall_time_s").get<double>(), 1e-6)
          << name;
    }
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

TEST(ShippedModels, ArrivalStepsEndTheSolvedEpisodes) {
  // evaluateGreedy's per-robot arrival steps: a solved episode ends on the step its last robot
  // enters its radius (the team is done when all are in), so the largest arrival is its length.
  const auto r = evalModel("fcmnet_fixed", 24, 777);
  const int n = 5;
  ASSERT_EQ(r.arrivals.size(), r.lengths.size() * n);
  int solved = 0, early = 0;
  for (size_t e = 0; e < r.lengths.size(); ++e) {
    const int* a = r.arrivals.data() + e * n;
    if (!r.success[e]) {
      for (int i = 0; i < n; ++i) EXPECT_EQ(a[i], -1) << "episode " << e;
      continue;
    }
    ++solved;
    for (int i = 0; i < n; ++i) {
      EXPECT_GE(a[i], 0) << "episode " << e;
      EXPECT_LE(a[i], r.lengths[e]) << "episode " << e;
    }
    EXPECT_EQ(*std::max_element(a, a + n), r.lengths[e]) << "episode " << e;
    early += r.lengths[e] * n - std::accumulate(a, a + n, 0);
  }
  EXPECT_GT(solved, 20);
  // Robots do not all arrive together: the measure tells them apart.
  EXPECT_GT(early, 0);
}

namespace {
// The expert-free models (scripts/train_noexpert): a learned privileged teacher and the students
// that learned from it; no scripted expert at any stage.
/// The shipped team sizes other than 5: models/fcmnet_n<N>_noexpert.safetensors, ascending.
std::vector<int> shippedSizes() {
  std::vector<int> sizes;
  for (int n = 2; n <= 16; ++n)
    if (std::filesystem::exists("models/fcmnet_n" + std::to_string(n) + "_noexpert.safetensors"))
      sizes.push_back(n);
  return sizes;
}

std::string sizeModel(int n) {
  return "fcmnet_n" + std::to_string(n) + "_noexpert";
}

/// Every expert-free model: the n = 5 rows and every shipped team size.
std::vector<std::string> expertFree() {
  std::vector<std::string> names = {
      "teacher_noexpert", "fcmnet_fixed_noexpert", "fcmnet_random_noexpert", "commnet_noexpert",
      "nocomm_noexpert",  "commnet_plain",         "fcmnet_fixed_plain"};
  for (int n : shippedSizes()) names.push_back(sizeModel(n));
  return names;
}

nlohmann::json record(const std::string& name) {
  std::ifstream js("models/" + name + ".json");
  if (!js) return nlohmann::json();
  return nlohmann::json::parse(js);
}
}  // namespace

TEST(ShippedModels, ExpertFreeRecordsCountEveryStage) {
  const nlohmann::json teacher = record("teacher_noexpert");
  ASSERT_FALSE(teacher.is_null()) << "models/teacher_noexpert.json is missing";
  for (const std::string& name : expertFree()) {
    SCOPED_TRACE(name);
    const std::string base = "models/" + name;
    ASSERT_TRUE(std::filesystem::exists(base + ".safetensors"));
    const fcmnet::WeightsFile w = fcmnet::loadWeights(base + ".safetensors");
    const fcmnet::train::TrainOptions o = fcmnet::train::loadTrainOptions(base + ".yaml");
    EXPECT_EQ(w.config, fcmnet::train::modelConfigFrom(o));
    EXPECT_FALSE(w.has_critic);  // actor-only
    const nlohmann::json rec = record(name);
    ASSERT_FALSE(rec.is_null()) << base << ".json is missing";
    EXPECT_EQ(rec.at("name").get<std::string>(), name);
    EXPECT_FALSE(rec.at("scripted_expert").get<bool>());
    EXPECT_FALSE(rec.at("commands").empty());
    // No oracle labels at any stage: the options name a learned teacher or none.
    EXPECT_NE(o.ppo.teacher, fcmnet::train::Teacher::kOracle);
    const int64_t steps = rec.at("env_steps").get<int64_t>();
    EXPECT_GE(steps, o.run.total_steps);
    EXPECT_LT(steps, o.run.total_steps + int64_t(o.ppo.num_arenas) * o.ppo.rollout_steps);
    int64_t total = steps;
    double wall = rec.at("wall_time_s").get<double>();
    if (name == "teacher_noexpert") {
      EXPECT_EQ(o.ppo.teacher, fcmnet::train::Teacher::kNone);
      EXPECT_TRUE(w.config.privileged());
      EXPECT_FALSE(rec.contains("teacher"));
    } else if (o.ppo.teacher == fcmnet::train::Teacher::kNone) {
      // Plain MAPPO: no teacher of any kind and no auxiliary that names a goal.
      EXPECT_EQ(o.ppo.teacher_coef, 0.0);
      EXPECT_EQ(o.ppo.goal_aux_coef, 0.0);
      EXPECT_FALSE(w.config.privileged());
      EXPECT_FALSE(rec.contains("teacher"));
    } else {
      // A student: it learned from the shipped teacher, whose budget its totals include, and it
      // is a robot policy (its actor reads observations).
      EXPECT_EQ(o.ppo.teacher, fcmnet::train::Teacher::kLearned);
      EXPECT_EQ(o.ppo.teacher_weights, "models/teacher_noexpert.safetensors");
      EXPECT_FALSE(w.config.privileged());
      EXPECT_EQ(rec.at("teacher").at("env_steps"), teacher.at("env_steps"));
      total += teacher.at("env_steps").get<int64_t>();
      wall += teacher.at("wall_time_s").get<double>();
    }
    EXPECT_EQ(rec.at("env_steps_total").get<int64_t>(), total);
    EXPECT_NEAR(rec.at("wall_minutes_total").get<double>(), wall / 60, 0.051);
  }
}

TEST(ShippedModels, ExpertFreeFcmnetSolvesEveryEpisodeAndNeedsItsMessages) {
  // 48 seeded greedy episodes (not those of training or the trainer's evaluation): the
  // expert-free team solves every one, within 1.5x the oracle-taught team's mean length, and the
  // team trained the same way without messages (nocomm) is far behind.
  const auto a = evalModel("fcmnet_fixed_noexpert", 48, 424242);
  const auto b = evalModel("fcmnet_fixed", 48, 424242);
  const auto c = evalModel("nocomm_noexpert", 48, 424242);
  const Stats sa = lengthStats(a), sb = lengthStats(b), sc = lengthStats(c);
  std::printf(
      "greedy mean episode length over 48 seeded episodes: expert-free %.2f, oracle-taught "
      "%.2f, expert-free nocomm %.2f\n",
      sa.mean, sb.mean, sc.mean);
  EXPECT_EQ(a.success_rate, 1.0);
  EXPECT_LT(sa.mean, 1.5 * sb.mean);
  EXPECT_LT(sa.mean, 0.5 * sc.mean);
  EXPECT_GT(a.success_rate, c.success_rate);
}

TEST(ShippedModels, EveryTeamSizeSolvesItsEpisodesNearTheOracle) {
  // Each shipped size's record holds its 500-episode greedy evaluation and the oracle's mean on
  // the same episodes: within the 1.15x target. On 32 other seeded episodes the team solves
  // every one, within 1.3x the oracle's recorded mean (a smaller sample: a wider bar).
  for (int n : shippedSizes()) {
    SCOPED_TRACE(sizeModel(n));
    const nlohmann::json rec = record(sizeModel(n));
    ASSERT_FALSE(rec.is_null());
    EXPECT_EQ(rec.at("num_agents").get<int>(), n);
    const double oracle = rec.at("oracle_mean_episode_length").get<double>();
    const double greedy = rec.at("greedy_eval").at("mean_episode_length").get<double>();
    EXPECT_LE(greedy, 1.15 * oracle);
    const auto r = evalModel(sizeModel(n), 32, 515151);
    EXPECT_EQ(r.success_rate, 1.0);
    EXPECT_LT(lengthStats(r).mean, 1.3 * oracle);
  }
}

namespace {

/// The value of `<arg name="NAME" value="...">` in a launch file; none when the file cannot be
/// read or has no such argument.
std::optional<std::string> launchArgValue(const std::string& file, const std::string& name) {
  std::ifstream in(file);
  if (!in) return std::nullopt;
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string key = "<arg name=\"" + name + "\" value=\"";
  const size_t at = text.find(key);
  if (at == std::string::npos) return std::nullopt;
  const size_t end = text.find('"', at + key.size());
  return text.substr(at + key.size(), end - at - key.size());
}

}  // namespace

TEST(ShippedModels, TheLaunchFilesKnowEveryShippedTeamSize) {
  // team.launch and deploy.launch pick models/fcmnet_n<N>_noexpert.safetensors for the sizes
  // they list in their `shipped_sizes` argument: the list must be the models present (and 5).
  std::string want = "5";
  for (int n : shippedSizes()) want += " " + std::to_string(n);
  for (const char* f : {"launch/team.launch", "launch/deploy.launch"}) {
    const std::optional<std::string> v = launchArgValue(f, "shipped_sizes");
    ASSERT_TRUE(v) << f << " cannot be read or has no shipped_sizes argument";
    EXPECT_EQ(*v, want) << f;
  }
}

TEST(ShippedModels, TheTeamLaunchKnowsEveryShippedSmacMap) {
  // team.launch task:=smac runs models/smac_<map>_fcmnet.safetensors for the maps it lists in
  // `shipped_smac_maps`: the list must be the SMAC models present, each with its options file.
  std::vector<std::string> maps;
  for (const auto& e : std::filesystem::directory_iterator("models")) {
    const std::string f = e.path().filename().string();
    const std::string head = "smac_", tail = "_fcmnet.safetensors";
    if (f.size() > head.size() + tail.size() && f.rfind(head, 0) == 0 &&
        f.compare(f.size() - tail.size(), tail.size(), tail) == 0) {
      const std::string map = f.substr(head.size(), f.size() - head.size() - tail.size());
      EXPECT_TRUE(std::filesystem::exists("models/smac_" + map + "_fcmnet.yaml")) << map;
      EXPECT_TRUE(std::filesystem::exists("config/smac/maps/" + map + ".json")) << map;
      maps.push_back(map);
    }
  }
  std::sort(maps.begin(), maps.end());
  std::string want;
  for (const auto& m : maps) want += (want.empty() ? "" : " ") + m;
  const std::optional<std::string> v = launchArgValue("launch/team.launch", "shipped_smac_maps");
  ASSERT_TRUE(v) << "team.launch cannot be read or has no shipped_smac_maps argument";
  EXPECT_EQ(*v, want);
  EXPECT_FALSE(maps.empty()) << "no SMAC team shipped";
}
