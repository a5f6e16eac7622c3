// `fcmnet eval --task smac` run as a subprocess (docs/smac.md): a few greedy episodes of a
// freshly initialised 3m model give a win rate and its 95% half-width in [0, 1] that agree with
// the episodes; the shipped 3m team wins, greedy and sampled (--actions sampled); an unknown map
// is a usage error naming --map, the value and the maps there are.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <set>
#include <string>

#include "fcmnet/core/init.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/train/run_config.h"
#include "fcmnet/train/train_options.h"
#include "test_tools_cli.h"

namespace fcmnet {
namespace {

/// A small fresh model of 3m's sizes (run from the repository root: config/smac), actor only.
void write3mModel(const std::string& out) {
  const train::TrainOptions o =
      train::loadTrainOptions("", {"task=smac", "smac.map=3m", "model.num_agents=3",
                                   "model.hidden=8", "model.actor_embed=8", "model.critic_embed=8",
                                   "ppo.teacher=none", "ppo.teacher_coef=0"});
  const ModelConfig c = train::modelConfigFrom(o);
  const NetworkSpec spec = actorSpec(c);
  Parameters<float> actor(spec.layout());
  initParameters(spec, actor, 3);
  saveWeights(out, c, actor);
}

TEST_F(ToolsCli, EvalSmacReportsAWinRate) {
  write3mModel(path("3m.st"));
  const Result r =
      run("eval --weights " + path("3m.st") + " --task smac --map 3m --episodes 3 --threads 1");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("task"), "smac");
  EXPECT_EQ(j.at("map"), "3m");
  ASSERT_TRUE(j.contains("win_rate")) << r.out;
  ASSERT_TRUE(j.contains("win_rate_ci95")) << r.out;
  const double win = j["win_rate"].get<double>(), ci = j["win_rate_ci95"].get<double>();
  EXPECT_GE(win, 0.0);
  EXPECT_LE(win, 1.0);
  EXPECT_GE(ci, 0.0);
  EXPECT_LE(ci, 1.0);
  // The win rate is the share of the listed episodes won, each within the map's limit.
  ASSERT_EQ(j.at("per_episode").size(), 3u);
  int won = 0;
  for (const auto& e : j["per_episode"]) {
    won += e.at("won").get<bool>() ? 1 : 0;
    EXPECT_GE(e.at("length").get<int>(), 1);
    EXPECT_LE(e.at("length").get<int>(), j.at("episode_limit").get<int>());
  }
  EXPECT_DOUBLE_EQ(win, won / 3.0);
  EXPECT_DOUBLE_EQ(win, j.at("success_rate").get<double>());
}

// The shipped 3m team (models/smac_3m_fcmnet, trained by scripts/train_smac 3m: plain MAPPO, no
// scripted expert) wins its greedy episodes on seeds no training run chose; a fresh model of the
// same sizes does not, so the check tells a trained team from an untrained one.
TEST_F(ToolsCli, ShippedSmac3mTeamWinsItsGreedyEpisodes) {
  const std::string cmd = " --task smac --map 3m --episodes 32 --seed 2000 --threads 1 --brief";
  const Result r = run("eval --weights models/smac_3m_fcmnet.safetensors" + cmd);
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("episodes").get<int>(), 32);
  EXPECT_GE(j.at("win_rate").get<double>(), 0.9) << r.out;
  write3mModel(path("fresh3m.st"));
  const Result f = run("eval --weights " + path("fresh3m.st") + cmd);
  ASSERT_EQ(f.status, 0) << f.err;
  EXPECT_LT(nlohmann::json::parse(f.out).at("win_rate").get<double>(), 0.5) << f.out;
}

// --actions sampled: the shipped 3m team's sampled episodes (the uniforms from the step keys)
// differ from one another where its greedy ones are one repeated trajectory, still win (its
// training episodes won 99 %), and the summary says which actions it ran; --actions names its
// choices when given another.
TEST_F(ToolsCli, EvalSmacSampledActions) {
  const std::string cmd = " --task smac --map 3m --episodes 16 --seed 2000 --threads 1";
  const Result g = run("eval --weights models/smac_3m_fcmnet.safetensors" + cmd);
  const Result s =
      run("eval --weights models/smac_3m_fcmnet.safetensors" + cmd + " --actions sampled");
  ASSERT_EQ(g.status, 0) << g.err;
  ASSERT_EQ(s.status, 0) << s.err;
  const auto jg = nlohmann::json::parse(g.out), js = nlohmann::json::parse(s.out);
  EXPECT_EQ(jg.at("actions"), "greedy");
  EXPECT_EQ(js.at("actions"), "sampled");
  // (Every won episode returns the same 20, the scaled maximum: its length tells them apart.)
  std::set<int> greedy_lengths, sampled_lengths;
  for (const auto& e : jg.at("per_episode")) greedy_lengths.insert(e.at("length").get<int>());
  for (const auto& e : js.at("per_episode")) sampled_lengths.insert(e.at("length").get<int>());
  EXPECT_EQ(greedy_lengths.size(), 1u) << g.out;
  EXPECT_GE(sampled_lengths.size(), 2u) << s.out;
  EXPECT_GE(js.at("win_rate").get<double>(), 0.75) << s.out;
  const Result bad =
      run("eval --weights models/smac_3m_fcmnet.safetensors" + cmd + " --actions best");
  EXPECT_NE(bad.status, 0);
  EXPECT_NE(bad.err.find("--actions"), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("sampled"), std::string::npos) << bad.err;
}

TEST_F(ToolsCli, EvalSmacNamesAnUnknownMap) {
  write3mModel(path("3m.st"));
  const Result r = run("eval --weights " + path("3m.st") +
                       " --task smac --map 4m_vs_nothing --episodes 1 --threads 1");
  EXPECT_NE(r.status, 0);
  EXPECT_TRUE(r.out.empty()) << r.out;
  EXPECT_NE(r.err.find("--map"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("4m_vs_nothing"), std::string::npos) << r.err;
  for (const char* m : {"2m_vs_1z", "3m", "3s_vs_3z", "5m_vs_6m"})  // the maps there are
    EXPECT_NE(r.err.find(m), std::string::npos) << m << ": " << r.err;
}

}  // namespace
}  // namespace fcmnet
