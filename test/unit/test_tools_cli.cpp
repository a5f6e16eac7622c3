// The `fcmnet` command-line tool with actor-only weight files, run as a subprocess: `init
// --actor-only`, `info` (text and JSON say whether there is a critic), `export --actor-only`,
// `forward` (no values without a critic), `eval` (needs only the actor); `keygen` (a team key
// file that loadTeamKey reads, never overwritten); `signkey` and `export --sign` (signed weights);
// `eval` and `oracle` print the same episode summary keys.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "fcmnet/core/io.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/team_auth.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/core/weights_signing.h"
#include "test_tools_cli.h"

namespace fcmnet {
namespace {

const char* kSmall = "--agents 2 --hidden 8 --actor-embed 16 --critic-embed 16 --seed 4";

TEST_F(ToolsCli, KeygenWritesATeamKey) {
  Result r = run("keygen --out " + path("team.key"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find(path("team.key")), std::string::npos) << r.out;
  EXPECT_EQ(std::filesystem::status(path("team.key")).permissions(),
            std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  const TeamKey a = loadTeamKey(path("team.key"));
  ASSERT_EQ(run("keygen --out " + path("other.key")).status, 0);
  EXPECT_NE(std::memcmp(a.data(), loadTeamKey(path("other.key")).data(), kTeamKeyBytes), 0);
  // An existing file is never overwritten.
  r = run("keygen --out " + path("team.key"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("exists"), std::string::npos) << r.err;
  EXPECT_EQ(std::memcmp(a.data(), loadTeamKey(path("team.key")).data(), kTeamKeyBytes), 0);
  EXPECT_EQ(run("keygen").status, 2);  // --out is required
}

// `signkey` writes a key pair (secret 0600, public 0644, never overwritten); `export --sign`
// writes a file signed as the given version under it; `info` says so.
TEST_F(ToolsCli, SignkeyAndExportSign) {
  Result r = run("signkey --secret " + path("w.sign") + " --public " + path("w.pub"));
  ASSERT_EQ(r.status, 0) << r.err;
  using std::filesystem::perms;
  EXPECT_EQ(std::filesystem::status(path("w.sign")).permissions(),
            perms::owner_read | perms::owner_write);
  EXPECT_EQ(std::filesystem::status(path("w.pub")).permissions(),
            perms::owner_read | perms::owner_write | perms::group_read | perms::others_read);
  const WeightsPublicKey pub = loadWeightsPublicKey(path("w.pub"));
  EXPECT_EQ(publicKeyOf(loadWeightsSecretKey(path("w.sign"))), pub);
  r = run("signkey --secret " + path("w.sign") + " --public " + path("w2.pub"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("exists"), std::string::npos) << r.err;
  EXPECT_EQ(run("signkey --secret " + path("x.sign")).status, 2);  // --public is required

  ASSERT_EQ(run(std::string("init ") + kSmall + " --out " + path("full.st")).status, 0);
  r = run("export --weights " + path("full.st") + " --out " + path("s.st") + " --sign " +
          path("w.sign") + " --signed-version 12");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("signed as weights version 12"), std::string::npos) << r.out;
  const std::string signed_bytes = readFile(path("s.st"));
  EXPECT_EQ(verifyWeightsSignature(signed_bytes, pub), 12u);
  const WeightsFile a = loadWeights(path("full.st")), b = loadWeights(path("s.st"));
  ASSERT_EQ(a.actor.size(), b.actor.size());
  EXPECT_EQ(0, std::memcmp(a.actor.data(), b.actor.data(), a.actor.size() * 4));
  EXPECT_NE(run("info " + path("s.st")).out.find("signed as weights version 12"),
            std::string::npos);
  EXPECT_EQ(nlohmann::json::parse(run("info --json " + path("s.st")).out)["signed_version"], 12);
  EXPECT_EQ(run("info " + path("full.st")).out.find("signed"), std::string::npos);
  // --sign and --signed-version go together; a bad key file is a usage error naming it.
  r = run("export --weights " + path("full.st") + " --out " + path("t.st") + " --sign " +
          path("w.sign"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--signed-version"), std::string::npos) << r.err;
  EXPECT_EQ(
      run("export --weights " + path("full.st") + " --out " + path("t.st") + " --signed-version 3")
          .status,
      2);
  std::filesystem::permissions(path("w.pub"), perms::owner_read | perms::owner_write);
  r = run("export --weights " + path("full.st") + " --out " + path("t.st") + " --sign " +
          path("w.pub") + " --signed-version 3");  // the public key by mistake
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("32 bytes, expected exactly 64"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(path("t.st")));
}

TEST_F(ToolsCli, InitActorOnlyHasTheSameActor) {
  ASSERT_EQ(run(std::string("init ") + kSmall + " --out " + path("full.st")).status, 0);
  const Result r = run(std::string("init ") + kSmall + " --actor-only --out " + path("a.st"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("actor-only"), std::string::npos) << r.out;
  const WeightsFile full = loadWeights(path("full.st")), a = loadWeights(path("a.st"));
  EXPECT_TRUE(full.has_critic);
  EXPECT_FALSE(a.has_critic);
  EXPECT_EQ(a.config, full.config);
  ASSERT_EQ(a.actor.size(), full.actor.size());
  EXPECT_EQ(0, std::memcmp(a.actor.data(), full.actor.data(), a.actor.size() * 4));
  EXPECT_LT(std::filesystem::file_size(path("a.st")), std::filesystem::file_size(path("full.st")));
}

TEST_F(ToolsCli, InfoSaysWhetherThereIsACritic) {
  ASSERT_EQ(run(std::string("init ") + kSmall + " --out " + path("full.st")).status, 0);
  ASSERT_EQ(run(std::string("init ") + kSmall + " --actor-only --out " + path("a.st")).status, 0);
  Result r = run("info " + path("a.st"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("critic: none (actor-only file)"), std::string::npos) << r.out;
  r = run("info " + path("full.st"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.out.find("actor-only"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("critic: "), std::string::npos) << r.out;
  r = run("info --json --tensors " + path("a.st"));
  ASSERT_EQ(r.status, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["critic"], "none");
  EXPECT_EQ(j["critic_parameters"], 0);
  for (auto it = j["tensors"].begin(); it != j["tensors"].end(); ++it)
    EXPECT_NE(it.key().rfind("critic.", 0), 0u) << it.key();
  r = run("info --json " + path("full.st"));
  EXPECT_EQ(nlohmann::json::parse(r.out)["critic"], "included");
  EXPECT_EQ(nlohmann::json::parse(r.out)["integrity_note"], "");
  EXPECT_EQ(run("info " + path("full.st")).out.find("note:"), std::string::npos);
}

// A version 1 file (the shipped models: their CRC covers the data only) loads, and info says so;
// export re-saves it as a current file, which has no note.
TEST_F(ToolsCli, InfoNotesAnOlderFormat) {
  Result r = run("info models/fcmnet_fixed.safetensors");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("note: format version 1: its CRC-32 covers the tensor data only"),
            std::string::npos)
      << r.out;
  r = run("info --json models/fcmnet_fixed.safetensors");
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["format_version"], 1);
  EXPECT_NE(j["integrity_note"].get<std::string>().find("data only"), std::string::npos);
  // Commands that read a weight file (export, eval, average) say so on stderr.
  r = run("export --weights models/fcmnet_fixed.safetensors --out " + path("v2.st"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.err.find("note: models/fcmnet_fixed.safetensors: format version 1"),
            std::string::npos)
      << r.err;
  EXPECT_EQ(run("export --weights " + path("v2.st") + " --out " + path("v2b.st")).err, "");
  r = run("info --json " + path("v2.st"));
  EXPECT_EQ(nlohmann::json::parse(r.out)["format_version"], 2);
  EXPECT_EQ(nlohmann::json::parse(r.out)["integrity_note"], "");
}

TEST_F(ToolsCli, ExportStripsTheCritic) {
  ASSERT_EQ(run(std::string("init ") + kSmall + " --out " + path("full.st")).status, 0);
  Result r =
      run("export --weights " + path("full.st") + " --out " + path("a.st") + " --actor-only");
  ASSERT_EQ(r.status, 0) << r.err;
  const WeightsFile full = loadWeights(path("full.st"));
  EXPECT_EQ(readFile(path("a.st")), saveWeightsToBytes(full.config, full.actor));
  // Without --actor-only: a validated copy, which keeps what it had.
  r = run("export --weights " + path("full.st") + " --out " + path("copy.st"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(readFile(path("copy.st")), readFile(path("full.st")));
  r = run("export --weights " + path("a.st") + " --out " + path("a2.st"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(readFile(path("a2.st")), readFile(path("a.st")));
  // In place.
  r = run("export --weights " + path("copy.st") + " --out " + path("copy.st") + " --actor-only");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(readFile(path("copy.st")), readFile(path("a.st")));
  // A corrupted input is refused and nothing is written.
  std::string bad = readFile(path("full.st"));
  bad[bad.size() - 3] ^= 0x01;
  writeFileAtomic(path("bad.st"), bad);
  r = run("export --weights " + path("bad.st") + " --out " + path("never.st") + " --actor-only");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("CRC-32 mismatch"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(path("never.st")));
}

TEST_F(ToolsCli, AverageWritesTheMeanOfTheFiles) {
  ASSERT_EQ(run(std::string("init ") + kSmall + " --out " + path("a.st")).status, 0);
  ASSERT_EQ(run(std::string("init ") + kSmall + " --seed 5 --out " + path("b.st")).status, 0);
  Result r = run("average --out " + path("m.st") + " " + path("a.st") + " " + path("b.st"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("the mean of 2 weight files"), std::string::npos) << r.out;
  const WeightsFile a = loadWeights(path("a.st")), b = loadWeights(path("b.st"));
  EXPECT_EQ(readFile(path("m.st")), saveWeightsToBytes(averageWeights({a, b})));
  const WeightsFile m = loadWeights(path("m.st"));
  EXPECT_TRUE(m.has_critic);
  EXPECT_EQ(m.actor.data()[0], float((double(a.actor.data()[0]) + b.actor.data()[0]) / 2));
  r = run("average --actor-only --out " + path("m1.st") + " " + path("a.st"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(readFile(path("m1.st")), saveWeightsToBytes(a.config, a.actor));
  // Another model, no input, a missing file: refused, nothing written.
  ASSERT_EQ(run(std::string("init ") + kSmall + " --bits 8 --out " + path("b8.st")).status, 0);
  r = run("average --out " + path("never.st") + " " + path("a.st") + " " + path("b8.st"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.err.find("b8.st is "), std::string::npos) << r.err;
  r = run("average --out " + path("never.st"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.err.find("no weight file to average"), std::string::npos) << r.err;
  r = run("average --out " + path("never.st") + " " + path("a.st") + " " + path("nope.st"));
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.err.find("nope.st"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(path("never.st")));
}

TEST_F(ToolsCli, ExportKeepBitsCutsTheMessages) {
  ASSERT_EQ(run(std::string("init ") + kSmall + " --bits 8 --out " + path("b8.st")).status, 0);
  Result r =
      run("export --weights " + path("b8.st") + " --out " + path("b3.st") + " --keep-bits 3");
  ASSERT_EQ(r.status, 0) << r.err;
  const WeightsFile b8 = loadWeights(path("b8.st")), b3 = loadWeights(path("b3.st"));
  EXPECT_EQ(b3.config.bits, 3);
  ModelConfig c = b8.config;
  c.bits = 3;
  EXPECT_EQ(b3.config, c);
  const Parameters<float> cut = keepMessageBits(b8.config, b8.actor, 3);
  ASSERT_EQ(b3.actor.size(), cut.size());
  EXPECT_EQ(0, std::memcmp(b3.actor.data(), cut.data(), cut.size() * 4));
  EXPECT_TRUE(b3.has_critic);  // the critic has no codec: copied as it is
  // out of range, and on a real-valued model: refused, nothing written
  r = run("export --weights " + path("b8.st") + " --out " + path("never.st") + " --keep-bits 9");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.err.find("--keep-bits 9"), std::string::npos) << r.err;
  ASSERT_EQ(run(std::string("init ") + kSmall + " --out " + path("real.st")).status, 0);
  r = run("export --weights " + path("real.st") + " --out " + path("never.st") + " --keep-bits 2");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.err.find("real-valued"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(path("never.st")));
}

// The binarizer a model acts with is stored in its file (export --binarizer), shown by info and
// used by eval; eval --binarizer replaces it for one evaluation. Real-valued models refuse it.
TEST_F(ToolsCli, BinarizerIsStoredAndUsedByEval) {
  ASSERT_EQ(run(std::string("init ") + kSmall + " --bits 8 --out " + path("b8.st")).status, 0);
  Result r = run("export --weights " + path("b8.st") + " --out " + path("b8s.st") +
                 " --binarizer stochastic");
  ASSERT_EQ(r.status, 0) << r.err;
  const WeightsFile sign = loadWeights(path("b8.st")), sto = loadWeights(path("b8s.st"));
  EXPECT_EQ(sign.config.binarizer, Binarizer::kSign);
  EXPECT_EQ(sto.config.binarizer, Binarizer::kStochastic);
  ASSERT_EQ(sto.actor.size(), sign.actor.size());
  EXPECT_EQ(0, std::memcmp(sto.actor.data(), sign.actor.data(), sign.actor.size() * 4));
  r = run("info --weights " + path("b8s.st") + " --json");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["config"]["binarizer"], "stochastic");
  auto eval = [&](const std::string& file, const std::string& extra) {
    const Result e = run("eval --weights " + path(file) + " --episodes 4 --max-steps 40 --brief " +
                         "--threads 1" + extra);
    EXPECT_EQ(e.status, 0) << e.err;
    return nlohmann::json::parse(e.out);
  };
  const nlohmann::json es = eval("b8.st", ""), et = eval("b8s.st", ""),
                       eo = eval("b8.st", " --binarizer stochastic"),
                       eb = eval("b8s.st", " --binarizer sign");
  EXPECT_EQ(es["binarizer"], "sign");
  EXPECT_EQ(et["binarizer"], "stochastic");
  EXPECT_EQ(et["mean_return"], eo["mean_return"]);  // the file's binarizer = the override
  EXPECT_EQ(es["mean_return"], eb["mean_return"]);
  EXPECT_NE(es["mean_return"], et["mean_return"]);  // sampled bits change the episodes
  ASSERT_EQ(run(std::string("init ") + kSmall + " --out " + path("real.st")).status, 0);
  for (const std::string& cmd : std::vector<std::string>{
           "export --out " + path("never.st") + " --binarizer stochastic --weights ",
           "eval --binarizer stochastic --weights "}) {
    r = run(cmd + path("real.st"));
    EXPECT_NE(r.status, 0) << cmd;
    EXPECT_NE(r.err.find("real-valued"), std::string::npos) << r.err;
  }
  EXPECT_FALSE(std::filesystem::exists(path("never.st")));
}

TEST_F(ToolsCli, ForwardOmitsValuesWithoutACritic) {
  ASSERT_EQ(run(std::string("init ") + kSmall + " --out " + path("full.st")).status, 0);
  ASSERT_EQ(run(std::string("init ") + kSmall + " --actor-only --out " + path("a.st")).status, 0);
  const WeightsFile w = loadWeights(path("full.st"));
  const int n = w.config.num_agents;
  nlohmann::json in;
  in["observations"] = nlohmann::json::array();
  in["states"] = nlohmann::json::array();
  for (int i = 0; i < n; ++i) {
    in["observations"].push_back(std::vector<float>(size_t(w.config.obsDim()), 0.1f * float(i)));
    in["states"].push_back(std::vector<float>(size_t(w.config.stateDim()), -0.2f * float(i)));
  }
  const Result full = run("forward --weights " + path("full.st"), in.dump());
  ASSERT_EQ(full.status, 0) << full.err;
  const nlohmann::json jf = nlohmann::json::parse(full.out);
  EXPECT_EQ(jf["values"].size(), size_t(n));
  const Result a = run("forward --weights " + path("a.st"), in.dump());
  ASSERT_EQ(a.status, 0) << a.err;
  const nlohmann::json ja = nlohmann::json::parse(a.out);
  EXPECT_FALSE(ja.contains("values"));
  EXPECT_FALSE(ja.contains("critic_memory"));
  EXPECT_NE(a.err.find("actor-only"), std::string::npos) << a.err;
  // Same actor: the same logits, actions and memory.
  EXPECT_EQ(ja["logits"], jf["logits"]);
  EXPECT_EQ(ja["actions"], jf["actions"]);
  EXPECT_EQ(ja["actor_memory"], jf["actor_memory"]);
  // Malformed states are still rejected.
  in["states"][0].push_back(1.0);
  EXPECT_EQ(run("forward --weights " + path("a.st"), in.dump()).status, 1);
}

TEST_F(ToolsCli, EvalRunsOnAnActorOnlyFile) {
  ASSERT_EQ(run(std::string("init ") + kSmall + " --out " + path("full.st")).status, 0);
  ASSERT_EQ(run(std::string("init ") + kSmall + " --actor-only --out " + path("a.st")).status, 0);
  const std::string opts = " --episodes 2 --max-steps 16 --threads 1 --seed 5";
  const Result a = run("eval --weights " + path("a.st") + opts);
  ASSERT_EQ(a.status, 0) << a.err;
  const Result full = run("eval --weights " + path("full.st") + opts);
  ASSERT_EQ(full.status, 0) << full.err;
  nlohmann::json ja = nlohmann::json::parse(a.out), jf = nlohmann::json::parse(full.out);
  EXPECT_EQ(ja["per_episode"], jf["per_episode"]);
  EXPECT_EQ(ja["per_episode"].size(), 2u);
}

TEST_F(ToolsCli, EvalReportsPerRobotArrivals) {
  // An untrained team solves nothing: no arrival to average.
  ASSERT_EQ(run(std::string("init ") + kSmall + " --actor-only --out " + path("a.st")).status, 0);
  const Result u = run("eval --weights " + path("a.st") + " --episodes 2 --max-steps 16 --brief");
  ASSERT_EQ(u.status, 0) << u.err;
  const nlohmann::json ju = nlohmann::json::parse(u.out);
  ASSERT_EQ(ju["per_robot"].size(), 2u);
  EXPECT_TRUE(ju["per_robot"][0]["mean_arrival_step"].is_null());
  // The shipped team solves its episodes: the summary is the mean of the episodes' arrivals, and
  // the shares of arriving last add up to 1.
  const Result t = run("eval --weights models/fcmnet_fixed.safetensors --episodes 12 --seed 9");
  ASSERT_EQ(t.status, 0) << t.err;
  const nlohmann::json jt = nlohmann::json::parse(t.out);
  const int n = 5;
  ASSERT_EQ(jt["per_robot"].size(), size_t(n));
  std::vector<double> sum(n, 0.0);
  int solved = 0;
  for (const auto& e : jt["per_episode"]) {
    if (!e["success"].get<bool>()) continue;
    ++solved;
    for (int i = 0; i < n; ++i) sum[i] += e["arrivals"][i].get<int>();
  }
  ASSERT_GT(solved, 0);
  double shares = 0;
  for (int i = 0; i < n; ++i) {
    EXPECT_NEAR(jt["per_robot"][i]["mean_arrival_step"].get<double>(), sum[i] / solved, 1e-9);
    shares += jt["per_robot"][i]["last_to_arrive_share"].get<double>();
  }
  EXPECT_NEAR(shares, 1.0, 1e-9);
}

// eval --teleport-prob: the same episodes (starts and goals), with goals that stay put (0, as
// base_sim_node's goal sets) or jump every step (1: the team cannot settle on them).
TEST_F(ToolsCli, EvalTeleportProbability) {
  auto eval = [&](const std::string& extra) {
    const Result r =
        run("eval --weights models/fcmnet_fixed.safetensors --episodes 4 --seed 3 --max-steps 60 "
            "--threads 1" +
            extra);
    EXPECT_EQ(r.status, 0) << r.err;
    return nlohmann::json::parse(r.out);
  };
  const nlohmann::json still = eval(" --teleport-prob 0"), jumping = eval(" --teleport-prob 1");
  EXPECT_EQ(still["goal_teleport_prob"].get<double>(), 0.0);
  EXPECT_EQ(jumping["goal_teleport_prob"].get<double>(), 1.0);
  EXPECT_EQ(eval("")["goal_teleport_prob"].get<double>(), 0.005);
  EXPECT_GT(still["success_rate"].get<double>(), jumping["success_rate"].get<double>());
  EXPECT_NE(run("eval --weights models/fcmnet_fixed.safetensors --teleport-prob 1.5").status, 0);
}

// `fcmnet eval` and `fcmnet oracle` print their episode statistics under the same keys, of the
// same kinds and in the same order (docs/training.md, "Episode summaries"), and the statistics
// are those of the episodes they list; none of the oracle's old names is left.
TEST_F(ToolsCli, EvalAndOracleSummariesShareTheirKeys) {
  const std::string arena = " --episodes 6 --seed 3 --max-steps 40";
  const Result e = run("eval --weights models/fcmnet_fixed.safetensors --threads 1" + arena);
  ASSERT_EQ(e.status, 0) << e.err;
  const Result o = run("oracle --lengths" + arena);
  ASSERT_EQ(o.status, 0) << o.err;
  const nlohmann::ordered_json je = nlohmann::ordered_json::parse(e.out);
  const nlohmann::ordered_json jo = nlohmann::ordered_json::parse(o.out);
  std::vector<std::string> schema;  // the keys of both, in the order both print them
  std::istringstream words(
      "command robots seed preset max_steps success_radius_m goal_teleport_prob episodes "
      "mean_episode_length episode_length_ci95 episode_length_std min_episode_length "
      "max_episode_length success_rate success_rate_ci95 timeouts mean_return total_steps");
  for (std::string w; words >> w;) schema.push_back(w);
  auto order = [&](const nlohmann::ordered_json& j) {
    std::vector<std::string> keys;  // the schema's keys as they appear in j
    for (const auto& item : j.items())
      if (std::find(schema.begin(), schema.end(), item.key()) != schema.end())
        keys.push_back(item.key());
    return keys;
  };
  EXPECT_EQ(order(je), schema);
  EXPECT_EQ(order(jo), schema);
  for (const std::string& k : schema) {
    ASSERT_TRUE(je.contains(k) && jo.contains(k)) << k;
    EXPECT_EQ(je[k].type(), jo[k].type()) << k << ": " << je[k] << " and " << jo[k];
  }
  for (const char* old : {"mean_length", "ci95_half_width", "std_length", "min_length",
                          "max_length", "steps", "ci95"}) {
    EXPECT_FALSE(je.contains(old)) << old;
    EXPECT_FALSE(jo.contains(old)) << old;
  }
  EXPECT_EQ(je["command"], "eval");
  EXPECT_EQ(jo["command"], "oracle");
  for (const auto* j : {&je, &jo}) {
    EXPECT_EQ((*j)["episodes"], 6);
    EXPECT_EQ((*j)["robots"], 5);
    EXPECT_EQ((*j)["seed"], 3);
    EXPECT_EQ((*j)["max_steps"], 40);
  }
  // The statistics are the listed episodes': eval's per_episode, the oracle's lengths.
  auto check = [](const nlohmann::ordered_json& j, const std::vector<int>& lengths) {
    ASSERT_EQ(lengths.size(), 6u);
    double sum = 0;
    for (int l : lengths) sum += l;
    const double mean = sum / 6;
    double ss = 0;
    for (int l : lengths) ss += (l - mean) * (l - mean);
    EXPECT_DOUBLE_EQ(j["mean_episode_length"].get<double>(), mean);
    EXPECT_NEAR(j["episode_length_std"].get<double>(), std::sqrt(ss / 5), 1e-12);
    EXPECT_NEAR(j["episode_length_ci95"].get<double>(), 1.96 * std::sqrt(ss / 5 / 6), 1e-12);
    EXPECT_EQ(j["min_episode_length"], *std::min_element(lengths.begin(), lengths.end()));
    EXPECT_EQ(j["max_episode_length"], *std::max_element(lengths.begin(), lengths.end()));
    EXPECT_EQ(j["total_steps"], int(sum));
    const long solved = std::lround(j["success_rate"].get<double>() * 6);
    EXPECT_EQ(j["timeouts"].get<long>(), 6 - solved);
  };
  std::vector<int> eval_lengths;
  for (const auto& ep : je["per_episode"]) eval_lengths.push_back(ep["length"].get<int>());
  check(je, eval_lengths);
  check(jo, jo["lengths"].get<std::vector<int>>());
  // One episode: no spread to estimate, null in both.
  const nlohmann::json e1 = nlohmann::json::parse(
      run("eval --weights models/fcmnet_fixed.safetensors --threads 1 --brief --episodes 1").out);
  const nlohmann::json o1 = nlohmann::json::parse(run("oracle --episodes 1").out);
  for (const char* k : {"episode_length_ci95", "episode_length_std", "success_rate_ci95"}) {
    EXPECT_TRUE(e1[k].is_null()) << k;
    EXPECT_TRUE(o1[k].is_null()) << k;
  }
}

// eval --robots N: the shipped expert-free teacher (a nocomm actor on its own state, trained on
// 2 robots) runs 5-robot episodes and reports 5 robots; a model whose layout depends on n
// refuses another team size, naming it.
TEST_F(ToolsCli, EvalRunsAnOwnStateTeacherOnAnotherTeamSize) {
  const Result t =
      run("eval --weights models/teacher_noexpert.safetensors --robots 5 --episodes 3 --threads 1");
  ASSERT_EQ(t.status, 0) << t.err;
  const nlohmann::json j = nlohmann::json::parse(t.out);
  EXPECT_EQ(j["per_robot"].size(), 5u);
  EXPECT_EQ(j["per_episode"].size(), 3u);
  const Result r =
      run("eval --weights models/fcmnet_fixed.safetensors --robots 3 --episodes 1 --threads 1");
  EXPECT_NE(r.status, 0);
  EXPECT_NE(r.err.find("--robots 3"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("own_state"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace fcmnet
