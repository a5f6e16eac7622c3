// trainer_node and weights-topic pieces that need no master: parameter validation (trainer_node,
// policy_node's ~weights_topic, list and topic-or-flag parameters), the weights message round trip
// and its rejection of corrupted data, and the trainer's weight bytes.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>

#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/bridge/trainer_node.h"
#include "fcmnet/core/init.h"
#include "test_util.h"

using fcmnet::bridge::ParamReader;
using fcmnet::bridge::TrainerNodeOptions;

namespace {

std::string errorOf(XmlRpc::XmlRpcValue v) {
  try {
    ParamReader p(v, "/trainer");
    TrainerNodeOptions::fromParams(p);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& what) {
  return s.find(what) != std::string::npos;
}

/// The weights messages' model: two robots, hidden 8, embeddings 16 (validated).
fcmnet::ModelConfig smallTeamConfig() {
  fcmnet::ModelConfig c;
  c.num_agents = 2;
  c.hidden = 8;
  c.actor_embed = 16;
  c.critic_embed = 16;
  c.validate();
  return c;
}

}  // namespace

TEST(TrainerNodeParams, ReadsConfigOverridesRunDirResume) {
  XmlRpc::XmlRpcValue v;
  v["config"] = std::string("config/reference.yaml");
  v["run_dir"] = std::string("/tmp/x");
  v["set"][0] = std::string("ppo.epochs=1");
  v["set"][1] = std::string("run.seed=3");
  ParamReader p(v, "/trainer");
  const TrainerNodeOptions o = TrainerNodeOptions::fromParams(p);
  EXPECT_EQ(o.config, "config/reference.yaml");
  EXPECT_EQ(o.run_dir, "/tmp/x");
  EXPECT_FALSE(o.resume);
  ASSERT_EQ(o.overrides.size(), 2u);
  EXPECT_EQ(o.overrides[1], "run.seed=3");
  EXPECT_EQ(o.wait_for_subscribers, 0);
  // One string of whitespace-separated overrides (a roslaunch argument) works too.
  v["set"] = std::string(" ppo.epochs=1   run.seed=3 ");
  ParamReader q(v, "/trainer");
  EXPECT_EQ(TrainerNodeOptions::fromParams(q).overrides, o.overrides);
}

TEST(TrainerNodeParams, ErrorsNameTheParameter) {
  XmlRpc::XmlRpcValue v;
  v["config"] = std::string("c.yaml");
  EXPECT_TRUE(contains(errorOf(v), "run_dir")) << errorOf(v);
  v["run_dir"] = std::string("/tmp/x");
  EXPECT_EQ(errorOf(v), "");
  v["set"] = 3;
  EXPECT_TRUE(contains(errorOf(v), "/trainer/set = 3")) << errorOf(v);
  XmlRpc::XmlRpcValue arr;
  arr[0] = 1;
  v["set"] = arr;
  EXPECT_TRUE(contains(errorOf(v), "item 0")) << errorOf(v);
  v["set"] = std::string("");
  v["wait_for_subscribers"] = -1;
  EXPECT_TRUE(contains(errorOf(v), "wait_for_subscribers = -1")) << errorOf(v);
  v["wait_for_subscribers"] = 2;
  v["resum"] = true;
  EXPECT_TRUE(contains(errorOf(v), "unknown parameter(s) under /trainer: resum")) << errorOf(v);
  XmlRpc::XmlRpcValue w;
  w["run_dir"] = std::string("/tmp/x");
  EXPECT_TRUE(contains(errorOf(w), "~config is not set")) << errorOf(w);
  w["resume"] = true;
  EXPECT_EQ(errorOf(w), "");  // continue with the run's own options
}

// The aggregate-mode parameters have no effect on an embedded trainer: given there they used to
// be ignored without a word; they are an error naming the parameter and ~mode.
TEST(TrainerNodeParams, AggregateParametersNeedAggregateMode) {
  XmlRpc::XmlRpcValue base;
  base["config"] = std::string("c.yaml");
  base["run_dir"] = std::string("/tmp/x");
  for (const char* name : {"max_policy_lag", "worker_timeout_s", "warn_period_s",
                           "experience_queue_size", "local_envs", "local_wait_s"}) {
    XmlRpc::XmlRpcValue v = base;
    if (std::string(name) == "max_policy_lag" || std::string(name) == "experience_queue_size" ||
        std::string(name) == "local_envs")
      v[name] = 2;
    else
      v[name] = 2.0;
    const std::string e = errorOf(v);
    EXPECT_TRUE(contains(e, std::string("/trainer/") + name + " = 2 is invalid")) << name << e;
    EXPECT_TRUE(contains(e, "~mode = embedded")) << name << e;
    v["mode"] = std::string("aggregate");
    EXPECT_EQ(errorOf(v), "") << name;
  }
}

// ~weights_secret_key_file is read and checked at start-up (a bad file stops the node, named).
TEST(TrainerNodeParams, WeightsSecretKeyFile) {
  const std::string dir = fcmnet::test::makeTempDir("trainer_key");
  const std::string sk = dir + "/t.sign", pk = dir + "/t.pub";
  fcmnet::makeWeightsKeyPair(sk, pk);
  XmlRpc::XmlRpcValue v;
  v["config"] = std::string("c.yaml");
  v["run_dir"] = std::string("/tmp/x");
  {
    ParamReader p(v, "/trainer");
    EXPECT_EQ(TrainerNodeOptions::fromParams(p).weights_secret_key, nullptr);  // unsigned
  }
  v["weights_secret_key_file"] = sk;
  {
    ParamReader p(v, "/trainer");
    const TrainerNodeOptions o = TrainerNodeOptions::fromParams(p);
    ASSERT_NE(o.weights_secret_key, nullptr);
    EXPECT_EQ(fcmnet::publicKeyOf(*o.weights_secret_key), fcmnet::loadWeightsPublicKey(pk));
  }
  ::chmod(pk.c_str(), 0600);
  v["weights_secret_key_file"] = pk;  // the public key by mistake
  EXPECT_TRUE(contains(errorOf(v), "/trainer/weights_secret_key_file = '" + pk + "' is invalid"))
      << errorOf(v);
  EXPECT_TRUE(contains(errorOf(v), "expected exactly 64")) << errorOf(v);
  ::chmod(sk.c_str(), 0644);
  v["weights_secret_key_file"] = sk;
  EXPECT_TRUE(contains(errorOf(v), "group or others")) << errorOf(v);
  std::filesystem::remove_all(dir);
}

// trainer_status used to come only at start and after updates: a trainer starved of chunks showed
// no reject counters at all. ~status_period_s (default 5 s) republishes it while nothing else
// does; 0 turns that off, and a period that would flood the topic is refused.
TEST(TrainerNodeParams, StatusPeriodIsValidated) {
  XmlRpc::XmlRpcValue v;
  v["config"] = std::string("c.yaml");
  v["run_dir"] = std::string("/tmp/x");
  {
    ParamReader p(v, "/trainer");
    EXPECT_DOUBLE_EQ(TrainerNodeOptions::fromParams(p).status_period_s, 5.0);
  }
  for (const double ok : {0.0, 0.1, 2.5, 3600.0}) {
    v["status_period_s"] = ok;
    ParamReader p(v, "/trainer");
    EXPECT_DOUBLE_EQ(TrainerNodeOptions::fromParams(p).status_period_s, ok);
  }
  v["status_period_s"] = 0.01;
  EXPECT_TRUE(contains(errorOf(v), "/trainer/status_period_s = 0.01 is invalid")) << errorOf(v);
  EXPECT_TRUE(contains(errorOf(v), "0 (off) or [0.1, 3600]")) << errorOf(v);
  v["status_period_s"] = -1.0;
  EXPECT_TRUE(contains(errorOf(v), "status_period_s = -1")) << errorOf(v);
  v["status_period_s"] = 3601.0;
  EXPECT_TRUE(contains(errorOf(v), "status_period_s = 3601")) << errorOf(v);
  v["status_period_s"] = std::string("often");
  EXPECT_TRUE(contains(errorOf(v), "status_period_s = 'often'")) << errorOf(v);
}

// The timer's decision: a status is due once a period has passed since the last one of any kind
// (at start, after an update, or periodic). A starved trainer thus publishes every period; an
// update moves the next periodic one a period after it.
TEST(TrainerStatusTimer, DueAPeriodAfterTheLastStatus) {
  using fcmnet::bridge::statusDue;
  EXPECT_FALSE(statusDue(10.0, 10.0, 5.0));
  EXPECT_FALSE(statusDue(10.0, 14.9, 5.0));
  EXPECT_TRUE(statusDue(10.0, 15.0, 5.0));
  EXPECT_TRUE(statusDue(10.0, 1e6, 5.0));
  EXPECT_FALSE(statusDue(10.0, 1e6, 0.0)) << "period 0: off";
  // A starved trainer: the start status at t = 0, the timer ticking every 1.25 s (period / 4)
  // up to 30 s, and one update's status at t = 12.6, just after a tick.
  std::vector<double> periodic, all = {0.0};
  double last = 0.0;
  for (int k = 1; k <= 24; ++k) {
    const double now = 1.25 * k;
    if (statusDue(last, now, 5.0)) {
      periodic.push_back(now);
      all.push_back(now);
      last = now;
    }
    if (k == 10) all.push_back(last = 12.6);
  }
  EXPECT_EQ(periodic, (std::vector<double>{5.0, 10.0, 18.75, 23.75, 28.75}));
  // Never longer than a period and a tick without a status.
  for (size_t i = 1; i < all.size(); ++i) EXPECT_LE(all[i] - all[i - 1], 5.0 + 1.25);
}

TEST(TrainerNodeParams, BadTrainingOptionsFailAtStart) {
  TrainerNodeOptions o;
  o.config = "";
  o.run_dir = fcmnet::test::freshTempPath("tn_none");
  o.resume = true;
  EXPECT_THROW(fcmnet::bridge::trainOptionsFor(o), fcmnet::train::CheckpointError);
  o.resume = false;
  o.overrides = {"ppo.epochz=1"};
  try {
    fcmnet::bridge::trainOptionsFor(o);
    FAIL() << "unknown key accepted";
  } catch (const fcmnet::train::ConfigError& e) {
    EXPECT_TRUE(contains(e.what(), "epochz")) << e.what();
  }
}

TEST(PolicyNodeParams, WeightsTopicIsAFlagOrATopic) {
  XmlRpc::XmlRpcValue v;
  v["index"] = 0;
  v["robots"] = 2;
  {
    ParamReader p(v, "/robot_0/policy");
    EXPECT_THROW(fcmnet::bridge::PolicyNodeOptions::fromParams(p), std::invalid_argument)
        << "no weights, no init_seed, no topic";
  }
  v["weights_topic"] = true;
  {
    ParamReader p(v, "/robot_0/policy");
    EXPECT_EQ(fcmnet::bridge::PolicyNodeOptions::fromParams(p).weights_topic, "fcmnet/weights");
  }
  v["weights_topic"] = std::string("/trainer_b/fcmnet/weights");
  {
    ParamReader p(v, "/robot_0/policy");
    EXPECT_EQ(fcmnet::bridge::PolicyNodeOptions::fromParams(p).weights_topic,
              "/trainer_b/fcmnet/weights");
  }
  v["weights_topic"] = false;
  v["init_seed"] = 3;
  {
    ParamReader p(v, "/robot_0/policy");
    EXPECT_EQ(fcmnet::bridge::PolicyNodeOptions::fromParams(p).weights_topic, "");
  }
  v["weights_topic"] = 1.5;
  ParamReader p(v, "/robot_0/policy");
  EXPECT_THROW(fcmnet::bridge::PolicyNodeOptions::fromParams(p), std::invalid_argument);
}

TEST(PolicyNodeParams, EffectiveConfigChecksTeamAndAppliesOverrides) {
  fcmnet::bridge::PolicyNodeOptions o;
  o.robots = 3;
  fcmnet::ModelConfig c;
  c.num_agents = 3;
  c.validate();
  o.order = fcmnet::MessageOrder::kRandom;
  o.loss_prob = 0.1;
  const fcmnet::ModelConfig e = fcmnet::bridge::effectivePolicyConfig(c, o);
  EXPECT_EQ(e.order, fcmnet::MessageOrder::kRandom);
  EXPECT_DOUBLE_EQ(e.loss_prob, 0.1);
  EXPECT_EQ(e.binarizer, fcmnet::Binarizer::kSign);  // "" keeps the weights' binarizer
  // ~binarizer: a binarized model acts with the one given; real-valued weights refuse stochastic
  o.binarizer = fcmnet::Binarizer::kStochastic;
  try {
    fcmnet::bridge::effectivePolicyConfig(c, o);
    ADD_FAILURE() << "stochastic bits for a real-valued model";
  } catch (const std::invalid_argument& ex) {
    EXPECT_NE(std::string(ex.what()).find("~binarizer"), std::string::npos) << ex.what();
  }
  c.bits = 20;
  EXPECT_TRUE(fcmnet::bridge::effectivePolicyConfig(c, o).stochasticBits());
  c.num_agents = 4;
  EXPECT_THROW(fcmnet::bridge::effectivePolicyConfig(c, o), std::invalid_argument);
}

TEST(WeightsMessage, RoundTripAndCorruption) {
  const fcmnet::ModelConfig c = smallTeamConfig();
  fcmnet::Parameters<float> a(fcmnet::actorSpec(c).layout()), cr(fcmnet::criticSpec(c).layout());
  fcmnet::initParameters(fcmnet::actorSpec(c), a, 5);
  fcmnet::initParameters(fcmnet::criticSpec(c), cr, 6);
  const std::string bytes = fcmnet::saveWeightsToBytes(c, a, cr);
  fcmnet::Weights m;
  fcmnet::bridge::fillWeightsMessage(7, bytes, m);
  EXPECT_EQ(m.version, 7u);
  EXPECT_EQ(std::string(m.data.begin(), m.data.end()), bytes);
  const fcmnet::WeightsFile w = fcmnet::bridge::weightsFromMessage(m, &c);
  EXPECT_EQ(w.config, c);
  ASSERT_EQ(w.actor.size(), a.size());
  for (size_t k = 0; k < a.size(); ++k) ASSERT_EQ(w.actor.data()[k], a.data()[k]);

  fcmnet::Weights bad = m;
  bad.data[bad.data.size() / 2] ^= 0x40;  // a flipped bit: the message CRC catches it
  try {
    fcmnet::bridge::weightsFromMessage(bad);
    FAIL() << "corrupted data accepted";
  } catch (const fcmnet::WeightsError& e) {
    EXPECT_TRUE(contains(e.what(), "version 7: CRC-32")) << e.what();
  }
  // With a matching message CRC the weight file's own checks still reject it.
  fcmnet::bridge::fillWeightsMessage(8, std::string(bad.data.begin(), bad.data.end()), bad);
  EXPECT_THROW(fcmnet::bridge::weightsFromMessage(bad), fcmnet::WeightsError);
  fcmnet::bridge::fillWeightsMessage(9, bytes.substr(0, 100), bad);
  EXPECT_THROW(fcmnet::bridge::weightsFromMessage(bad), fcmnet::WeightsError);
  fcmnet::bridge::fillWeightsMessage(10, "", bad);
  EXPECT_THROW(fcmnet::bridge::weightsFromMessage(bad), fcmnet::WeightsError);
  fcmnet::ModelConfig other = c;
  other.hidden = 16;
  EXPECT_THROW(fcmnet::bridge::weightsFromMessage(m, &other), fcmnet::WeightsError);
}

// Signed weights (docs/security.md): a message passes verifySignedWeightsMessage only when its
// file is signed under the key with the message's version; its other checks still apply after.
TEST(WeightsMessage, SignatureAndVersionAreChecked) {
  fcmnet::WeightsFile w;
  w.config = smallTeamConfig();
  w.actor = fcmnet::Parameters<float>(fcmnet::actorSpec(w.config).layout());
  w.has_critic = false;
  fcmnet::initParameters(fcmnet::actorSpec(w.config), w.actor, 5);
  fcmnet::WeightsSecretKey sk, other;
  fcmnet::WeightsPublicKey pk, other_pk;
  fcmnet::randomWeightsKeyPair(sk, pk);
  fcmnet::randomWeightsKeyPair(other, other_pk);
  auto sigError = [&](const fcmnet::Weights& m) -> std::string {
    try {
      fcmnet::bridge::verifySignedWeightsMessage(m, pk);
    } catch (const fcmnet::WeightsSignatureError& e) {
      return e.what();
    }
    return "";
  };
  fcmnet::Weights m;
  fcmnet::bridge::fillWeightsMessage(7, fcmnet::signWeights(w, 7, sk), m);
  EXPECT_EQ(fcmnet::bridge::verifySignedWeightsMessage(m, pk), 7u);
  EXPECT_EQ(fcmnet::bridge::weightsFromMessage(m, &w.config).signed_version, 7u);
  // The genuine file under another (larger) message version.
  fcmnet::Weights forged = m;
  forged.version = 4294967295u;
  EXPECT_TRUE(contains(sigError(forged), "not the version its file was signed with (7)"))
      << sigError(forged);
  // Unsigned; signed with another key.
  fcmnet::bridge::fillWeightsMessage(8, fcmnet::saveWeightsToBytes(w), forged);
  EXPECT_TRUE(contains(sigError(forged), "unsigned weights")) << sigError(forged);
  fcmnet::bridge::fillWeightsMessage(8, fcmnet::signWeights(w, 8, other), forged);
  EXPECT_TRUE(contains(sigError(forged), "does not verify")) << sigError(forged);
  // The message CRC is not signed: a signed message with a bad CRC passes the signature and is
  // rejected by the CRC check after it.
  forged = m;
  forged.crc32 ^= 1u;
  EXPECT_EQ(sigError(forged), "");
  EXPECT_THROW(fcmnet::bridge::weightsFromMessage(forged), fcmnet::WeightsError);
}

TEST(WeightsMessage, ActorOnlyFilesAreAccepted) {
  const fcmnet::ModelConfig c = smallTeamConfig();
  fcmnet::Parameters<float> a(fcmnet::actorSpec(c).layout());
  fcmnet::initParameters(fcmnet::actorSpec(c), a, 5);
  fcmnet::Weights m;
  fcmnet::bridge::fillWeightsMessage(3, fcmnet::saveWeightsToBytes(c, a), m);
  const fcmnet::WeightsFile w = fcmnet::bridge::weightsFromMessage(m, &c);
  EXPECT_FALSE(w.has_critic);
  ASSERT_EQ(w.actor.size(), a.size());
  for (size_t k = 0; k < a.size(); ++k) ASSERT_EQ(w.actor.data()[k], a.data()[k]);
  // policy_node's ~weights: an actor-only file gives the same actor model as the full file.
  const std::string dir = fcmnet::test::makeTempDir("actor_only");
  fcmnet::bridge::PolicyNodeOptions o;
  o.robots = 2;
  o.weights = dir + "/actor.safetensors";
  fcmnet::saveWeights(o.weights, c, a);
  const fcmnet::ActorModel model = fcmnet::bridge::loadActorModel(o);
  EXPECT_EQ(model.config(), c);
  ASSERT_EQ(model.params().size(), a.size());
  for (size_t k = 0; k < a.size(); ++k) ASSERT_EQ(model.params().data()[k], a.data()[k]);
  std::filesystem::remove_all(dir);
}

TEST(TrainerWeights, BytesAreTheRunsWeightsFile) {
  const std::string dir = fcmnet::test::freshTempPath("tn_bytes");
  for (const bool time_input : {false, true}) {
    std::filesystem::remove_all(dir);
    std::vector<std::string> o = {
        "model.num_agents=2", "model.hidden=8",     "model.actor_embed=16", "model.critic_embed=16",
        "arena.max_steps=16", "ppo.num_arenas=2",   "ppo.rollout_steps=8",  "ppo.epochs=1",
        "ppo.minibatches=2",  "run.total_steps=16", "run.eval_episodes=0",  "run.threads=1"};
    if (time_input) o.push_back("ppo.critic_time_input=true");
    fcmnet::train::Trainer tr(fcmnet::train::loadTrainOptions("", o), dir, false);
    tr.run();
    const std::string bytes = fcmnet::bridge::trainerWeightsBytes(tr);
    const fcmnet::WeightsFile file = fcmnet::loadWeights(dir + "/weights.safetensors");
    const fcmnet::WeightsFile mine = fcmnet::loadWeightsFromBytes(bytes);
    EXPECT_EQ(mine.config, file.config);
    ASSERT_EQ(mine.actor.size(), tr.actorParams().size());
    for (size_t k = 0; k < mine.actor.size(); ++k)
      ASSERT_EQ(mine.actor.data()[k], tr.actorParams().data()[k]);
    // With the time input the run's file and the message are both actor-only (no stand-in
    // critic); without it both carry the trained critic.
    EXPECT_EQ(file.has_critic, !time_input);
    EXPECT_EQ(mine.has_critic, file.has_critic);
    if (mine.has_critic && file.has_critic) {
      ASSERT_EQ(mine.critic.size(), file.critic.size());
      for (size_t k = 0; k < mine.critic.size(); ++k)
        ASSERT_EQ(mine.critic.data()[k], file.critic.data()[k]);
    }
  }
  std::filesystem::remove_all(dir);
}
