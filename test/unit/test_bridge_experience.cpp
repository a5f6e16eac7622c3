// Experience over ROS (aggregate mode) without a master: chunk validation (every kind of malformed
// chunk is rejected with a message naming the problem), the per-worker sequence ledger, the
// version-lag rule, the assembly of chunks into one update, and the central property: an update
// from chunks that two "workers" collected with the trainer's weights (through the messages, the
// validation and the assembler) is bitwise the update of the embedded trainer.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/experience.h"
#include "fcmnet/bridge/rollout_worker.h"
#include "fcmnet/bridge/trainer_node.h"
#include "fcmnet/bridge/untrusted_text.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/trainer.h"
#include "test_util.h"

using fcmnet::ExperienceChunk;
using fcmnet::bridge::ChunkId;
using fcmnet::bridge::ChunkLedger;
using fcmnet::bridge::ChunkShape;
using fcmnet::bridge::ExperienceAssembler;
using fcmnet::bridge::validateExperienceChunk;
using fcmnet::train::CollectInfo;
using fcmnet::train::RolloutCollector;
using fcmnet::train::RolloutStorage;
using fcmnet::train::Trainer;
using fcmnet::train::TrainOptions;

namespace {

/// A tiny run with everything the collection can do on: time-outs (bootstrapped), the critic's
/// time input, value normalisation, reward scaling, random training order and message loss (so
/// the step keys matter inside the actor, not only for the action draw).
TrainOptions tiny(std::vector<std::string> extra = {}) {
  std::vector<std::string> o = {"model.num_agents=2",
                                "model.hidden=8",
                                "model.actor_embed=16",
                                "model.critic_embed=16",
                                "model.train_order=random",
                                "model.loss_prob=0.2",
                                "arena.max_steps=10",
                                "ppo.num_arenas=4",
                                "ppo.rollout_steps=16",
                                "ppo.epochs=2",
                                "ppo.minibatches=4",
                                "ppo.value_normalization=true",
                                "ppo.bootstrap_timeouts=true",
                                "ppo.critic_time_input=true",
                                "ppo.reward_scale=0.5",
                                "ppo.teacher_coef=0.5",
                                "run.total_steps=1024",
                                "run.eval_episodes=0",
                                "run.threads=1",
                                "run.checkpoint_every_updates=100",
                                "run.plot_every_updates=1000",
                                "run.seed=11"};
  o.insert(o.end(), extra.begin(), extra.end());
  return fcmnet::train::loadTrainOptions("", o);
}

/// One complete chunk collected by a 2-arena collector of `opts` with fresh weights.
ExperienceChunk sampleChunk(const TrainOptions& opts, uint32_t version = 1) {
  Trainer tr(opts, fcmnet::test::freshTempPath("experience_sample"), false);
  RolloutCollector col(opts, 2, 1);
  col.reset(0.1, 5, 5);
  RolloutStorage st(fcmnet::train::rolloutShapeFor(opts, 2));
  CollectInfo info;
  EXPECT_TRUE(col.collect(tr.actorParams(), tr.criticParams(), tr.valueNormalizer(), &st, &info));
  ExperienceChunk m;
  fcmnet::bridge::fillExperienceChunk(st, info, ChunkId{"w", 1, 0, version}, m);
  return m;
}

ChunkShape shapeOf(const TrainOptions& opts) {
  return ChunkShape::of(fcmnet::train::rolloutShapeFor(opts, opts.ppo.num_arenas), 5);
}

template <typename T>
bool bitwiseEqual(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0;
}

bool bitwiseEqual(const fcmnet::Parameters<float>& a, const fcmnet::Parameters<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

}  // namespace

TEST(ExperienceChunk, ValidChunkPassesAndEveryCorruptionIsNamed) {
  const TrainOptions opts = tiny();
  const ExperienceChunk good = sampleChunk(opts);
  const ChunkShape shape = shapeOf(opts);
  EXPECT_EQ(validateExperienceChunk(good, shape, 1), "");
  // The sample has episode ends and time-outs (max_steps 10 < T = 16), so those paths are real.
  int timeouts = 0;
  for (uint8_t t : good.timeouts) timeouts += t;
  EXPECT_GT(timeouts, 0);
  EXPECT_FALSE(good.episode_lengths.empty());

  struct Case {
    const char* what;
    std::function<void(ExperienceChunk&)> corrupt;
    const char* expect;  // a substring of the error
  };
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  const std::vector<Case> cases = {
      {"version 0", [](ExperienceChunk& m) { m.policy_version = 0; }, "unknown policy version"},
      {"future version", [](ExperienceChunk& m) { m.policy_version = 2; },
       "unknown policy version"},
      {"other T", [](ExperienceChunk& m) { m.steps = 8; }, "rollout_steps"},
      {"E not dividing", [](ExperienceChunk& m) { m.arenas = 3; }, "does not divide"},
      {"E too large", [](ExperienceChunk& m) { m.arenas = 8; }, "does not divide"},
      {"other n", [](ExperienceChunk& m) { m.agents = 3; }, "model dimensions"},
      {"other H", [](ExperienceChunk& m) { m.hidden = 16; }, "model dimensions"},
      {"other state dim", [](ExperienceChunk& m) { m.state_dim -= 1; }, "model dimensions"},
      {"short obs", [](ExperienceChunk& m) { m.observations.pop_back(); }, "observations has"},
      {"short keys", [](ExperienceChunk& m) { m.keys.pop_back(); }, "keys has"},
      {"short critic_c", [](ExperienceChunk& m) { m.critic_c.resize(3); }, "critic_c has"},
      {"short last_values", [](ExperienceChunk& m) { m.last_values.clear(); }, "last_values has"},
      {"episode lists", [](ExperienceChunk& m) { m.episode_success.push_back(1); },
       "episode_success has"},
      {"NaN obs", [=](ExperienceChunk& m) { m.observations[7] = nan; }, "observations holds NaN"},
      {"Inf memory", [=](ExperienceChunk& m) { m.actor_c[3] = inf; }, "actor_c holds NaN"},
      {"NaN value", [=](ExperienceChunk& m) { m.values[0] = nan; }, "values holds NaN"},
      {"NaN reward", [=](ExperienceChunk& m) { m.rewards[5] = -inf; }, "rewards holds NaN"},
      {"log-prob > 0", [](ExperienceChunk& m) { m.log_probs[2] = 0.5f; }, "log-probability"},
      {"action 5", [](ExperienceChunk& m) { m.actions[4] = 5; }, "action 5"},
      {"action -1", [](ExperienceChunk& m) { m.actions[0] = -1; }, "action -1"},
      {"teacher action 5", [](ExperienceChunk& m) { m.teacher_actions[2] = 5; },
       "teacher action 5"},
      {"teacher action -2", [](ExperienceChunk& m) { m.teacher_actions[0] = -2; },
       "teacher action -2"},
      {"short teacher actions", [](ExperienceChunk& m) { m.teacher_actions.pop_back(); },
       "teacher_actions"},
      {"done 2", [](ExperienceChunk& m) { m.dones[1] = 2; }, "0 or 1"},
      {"time-out without done",
       [](ExperienceChunk& m) {
         m.timeouts[0] = 1;
         m.dones[0] = 0;
       },
       "time-out that is not a done"},
      {"NaN distance", [=](ExperienceChunk& m) { m.sq_dist_sum = nan; }, "sq_dist_sum"},
  };
  for (const Case& c : cases) {
    ExperienceChunk bad = good;
    c.corrupt(bad);
    const std::string err = validateExperienceChunk(bad, shape, 1);
    EXPECT_NE(err.find(c.expect), std::string::npos) << c.what << ": got '" << err << "'";
  }
}

// Strings from messages are untrusted: a 120 MB worker id became a 125 MB log line. What is
// logged or republished of one is its first 64 bytes and its length, control characters shown as
// '?' (no forged log lines, no terminal escapes).
TEST(UntrustedText, ClipBoundsWhatIsKeptOfAReceivedString) {
  using fcmnet::bridge::clipUntrusted;
  EXPECT_EQ(clipUntrusted(""), "");
  EXPECT_EQ(clipUntrusted("/rollout_worker_1"), "/rollout_worker_1");
  const std::string a64(64, 'a');
  EXPECT_EQ(clipUntrusted(a64), a64);
  EXPECT_EQ(clipUntrusted(a64 + "b"), a64 + "... (65 bytes)");
  const std::string huge(size_t(120) << 20, 'w');
  const std::string clipped = clipUntrusted(huge);  // (not printed whole if it fails)
  EXPECT_TRUE(clipped == std::string(64, 'w') + "... (125829120 bytes)")
      << clipped.size() << " bytes: " << clipped.substr(0, 100);
  EXPECT_EQ(clipUntrusted("a\nb\x1b[31m\x7f\t"), "a?b?[31m??");
  EXPECT_EQ(clipUntrusted("abcdefghij", 4), "abcd... (10 bytes)");
  EXPECT_EQ(clipUntrusted(std::string("x\0y", 3)), "x?y");
}

// The trainer's warning about a rejected chunk (TrainerNode::onChunk) describes the chunk with
// describeChunk; a chunk with an absurd worker id is malformed, so the id is never stored (the
// ledger's key, the status's update_workers).
TEST(UntrustedText, ARejectedChunkIsDescribedShortlyAndAHugeWorkerIdIsMalformed) {
  ExperienceChunk m;
  m.worker = std::string(size_t(1) << 20, 'w');
  m.sequence = 7;
  m.policy_version = 3;
  const std::string d = fcmnet::bridge::describeChunk(m);
  EXPECT_LT(d.size(), 120u) << d.size();
  EXPECT_NE(d.find("from " + std::string(64, 'w') + "... (1048576 bytes)"), std::string::npos);
  EXPECT_NE(d.find("sequence 7"), std::string::npos) << d.substr(0, 200);
  EXPECT_NE(d.find("version 3"), std::string::npos) << d.substr(0, 200);
  m.worker = "/worker\n[FATAL] forged";
  EXPECT_EQ(fcmnet::bridge::describeChunk(m).find('\n'), std::string::npos);

  const TrainOptions opts = tiny();
  ExperienceChunk c = sampleChunk(opts);
  const ChunkShape shape = shapeOf(opts);
  c.worker = std::string(fcmnet::bridge::kMaxWorkerIdBytes, 'w');
  EXPECT_EQ(validateExperienceChunk(c, shape, 1), "");
  c.worker += "w";
  const std::string err = validateExperienceChunk(c, shape, 1);
  EXPECT_NE(
      err.find("worker id of " + std::to_string(fcmnet::bridge::kMaxWorkerIdBytes + 1) + " bytes"),
      std::string::npos)
      << err.substr(0, 300);
  EXPECT_LT(err.size(), 200u);
  c.worker = "";
  EXPECT_NE(validateExperienceChunk(c, shape, 1).find("empty worker id"), std::string::npos);
}

TEST(ExperienceChunk, LedgerTellsFreshDuplicateOutOfOrderAndGaps) {
  ChunkLedger l;
  using V = ChunkLedger::Verdict;
  EXPECT_EQ(l.record({"a", 1, 0, 1}, 0.0), V::kFresh);
  EXPECT_EQ(l.record({"a", 1, 1, 1}, 0.1), V::kFresh);
  EXPECT_EQ(l.record({"a", 1, 1, 1}, 0.2), V::kDuplicate);
  EXPECT_EQ(l.record({"a", 1, 0, 1}, 0.2), V::kDuplicate);
  EXPECT_EQ(l.missing(), 0u);
  EXPECT_EQ(l.record({"a", 1, 4, 2}, 0.3), V::kFresh);  // 2 and 3 never came
  EXPECT_EQ(l.missing(), 2u);
  EXPECT_EQ(l.record({"a", 1, 3, 2}, 0.3), V::kOutOfOrder);  // ... or came late
  EXPECT_EQ(l.record({"b", 9, 0, 2}, 0.4), V::kFresh);       // another worker: its own numbering
  EXPECT_EQ(l.sessions(), 2);
  // Worker a restarts: a new session starts at 0 again, which is not a duplicate.
  EXPECT_EQ(l.record({"a", 2, 0, 3}, 5.0), V::kFresh);
  EXPECT_EQ(l.record({"a", 2, 1, 3}, 5.1), V::kFresh);
  EXPECT_EQ(l.sessions(), 3);
  EXPECT_EQ(l.activeSessions(5.2, 1.0), 1);  // b silent since 0.4
  EXPECT_EQ(l.activeSessions(5.2, 10.0), 2);
}

TEST(ExperienceChunk, LagRule) {
  using fcmnet::bridge::withinLag;
  EXPECT_TRUE(withinLag(5, 5, 0));
  EXPECT_FALSE(withinLag(4, 5, 0));
  EXPECT_TRUE(withinLag(4, 5, 1));
  EXPECT_FALSE(withinLag(3, 5, 1));
  EXPECT_FALSE(withinLag(6, 5, 3));  // from the future: never
}

TEST(ExperienceChunk, AssemblerFillsArenaBlocksAndRefusesOverflow) {
  const TrainOptions opts = tiny();
  const ExperienceChunk a = sampleChunk(opts, 1);
  ExperienceChunk b = a;
  b.policy_version = 2;
  for (float& x : b.observations) x += 1.0f;
  ExperienceAssembler as(fcmnet::train::rolloutShapeFor(opts, 4));
  EXPECT_EQ(as.freeArenas(), 4);
  as.add(a);
  EXPECT_FALSE(as.full());
  as.add(b);
  EXPECT_TRUE(as.full());
  EXPECT_THROW(as.add(a), std::invalid_argument);
  EXPECT_EQ(as.chunks(), 2);
  EXPECT_EQ(as.minVersion(), 1u);
  EXPECT_EQ(as.maxVersion(), 2u);
  EXPECT_EQ(as.info().finished.size(), a.episode_lengths.size() * 2);
  // Arena e of step t: a's arenas first, then b's.
  const RolloutStorage& s = as.storage();
  const size_t row = size_t(s.shape().agents) * s.shape().obs_dim;
  for (int t = 0; t < s.shape().steps; ++t)
    for (int e = 0; e < 4; ++e) {
      const float* got = s.obs.data() + (size_t(t) * 4 + e) * row;
      const ExperienceChunk& src = e < 2 ? a : b;
      const float* want = src.observations.data() + (size_t(t) * 2 + e % 2) * row;
      ASSERT_EQ(std::memcmp(got, want, row * sizeof(float)), 0) << "t " << t << " e " << e;
      EXPECT_EQ(s.keys[size_t(t) * 4 + e].episode, src.keys[3 * (size_t(t) * 2 + e % 2) + 1]);
    }
  as.clear();
  EXPECT_EQ(as.freeArenas(), 4);
  EXPECT_EQ(as.chunks(), 0);
}

// The central property of aggregate mode. Trainer A runs embedded (its own 4 arenas). Two
// collectors of 2 arenas each, seeded as A's arenas 0-1 and 2-3 are (VecArena: arena r gets
// seed + 100 r; the key ids are offset to match), act with A's weights as sent in the weights
// message; their chunks go through the message, the validation and the assembler into Trainer B
// (same options, aggregate). After each of 3 updates A and B hold bitwise the same parameters
// and experience. A second B fed the same chunks with one value flipped differs (the comparison
// can fail).
TEST(AggregatedExperience, SameUpdateAsTheEmbeddedTrainer) {
  const TrainOptions opts = tiny();
  Trainer a(opts, fcmnet::test::freshTempPath("experience_embedded"), false);
  Trainer b(opts, fcmnet::test::freshTempPath("experience_aggregate"), false);
  Trainer c(opts, fcmnet::test::freshTempPath("experience_perturbed"), false);
  const uint64_t seed = uint64_t(opts.run.seed);
  RolloutCollector w0(opts, 2, 1), w1(opts, 2, 1);
  const double radius = a.successRadius();
  w0.reset(radius, seed, seed, 0);
  w1.reset(radius, seed + 200, seed, 2);
  RolloutStorage s0(fcmnet::train::rolloutShapeFor(opts, 2)), s1(s0.shape());
  const ChunkShape shape = shapeOf(opts);
  for (int update = 0; update < 3; ++update) {
    // The workers' weights: what trainer_node (aggregate) publishes, unpacked as a worker does.
    fcmnet::Weights wmsg;
    fcmnet::bridge::fillWeightsMessage(uint32_t(update + 1), fcmnet::bridge::trainerWeightsBytes(b),
                                       wmsg);
    wmsg.train_options = fcmnet::train::toYaml(b.options());
    wmsg.success_radius_m = b.successRadius();
    wmsg.critic.assign(b.criticParams().data(), b.criticParams().data() + b.criticParams().size());
    const std::string vn = b.valueNormalizer().saveState();
    wmsg.value_norm.assign(vn.begin(), vn.end());
    const fcmnet::bridge::WorkerWeights ww = fcmnet::bridge::workerWeightsFromMessage(wmsg);
    ASSERT_TRUE(bitwiseEqual(ww.critic, b.criticParams()));
    CollectInfo i0, i1;
    ASSERT_TRUE(w0.collect(ww.actor, ww.critic, ww.vnorm, &s0, &i0));
    ASSERT_TRUE(w1.collect(ww.actor, ww.critic, ww.vnorm, &s1, &i1));
    ExperienceChunk m0, m1;
    fcmnet::bridge::fillExperienceChunk(s0, i0, {"w0", 1, uint64_t(update), ww.version}, m0);
    fcmnet::bridge::fillExperienceChunk(s1, i1, {"w1", 2, uint64_t(update), ww.version}, m1);
    ASSERT_EQ(validateExperienceChunk(m0, shape, ww.version), "");
    ASSERT_EQ(validateExperienceChunk(m1, shape, ww.version), "");
    ExperienceAssembler as(b.rolloutShape());
    as.add(m0);
    as.add(m1);
    ASSERT_TRUE(as.full());

    ASSERT_TRUE(a.step());
    ASSERT_TRUE(b.stepWith(as.storage(), as.info()));
    // The perturbed learner: same chunks, one reward changed.
    RolloutStorage bad = as.storage();
    bad.rewards[3] += 0.25f;
    ASSERT_TRUE(c.stepWith(bad, as.info()));

    const RolloutStorage& ra = a.lastRollout();
    const RolloutStorage& rb = b.lastRollout();
    EXPECT_TRUE(bitwiseEqual(ra.obs, rb.obs)) << "update " << update;
    EXPECT_TRUE(bitwiseEqual(ra.states, rb.states)) << "update " << update;
    EXPECT_TRUE(bitwiseEqual(ra.actions, rb.actions)) << "update " << update;
    EXPECT_TRUE(bitwiseEqual(ra.logp, rb.logp)) << "update " << update;
    EXPECT_TRUE(bitwiseEqual(ra.values, rb.values)) << "update " << update;
    EXPECT_TRUE(bitwiseEqual(ra.last_values, rb.last_values)) << "update " << update;
    EXPECT_TRUE(bitwiseEqual(ra.actor_h, rb.actor_h)) << "update " << update;
    EXPECT_TRUE(bitwiseEqual(ra.critic_c, rb.critic_c)) << "update " << update;
    EXPECT_TRUE(bitwiseEqual(ra.advantages, rb.advantages)) << "update " << update;
    EXPECT_TRUE(bitwiseEqual(ra.returns, rb.returns)) << "update " << update;
    ASSERT_TRUE(bitwiseEqual(a.actorParams(), b.actorParams())) << "update " << update;
    ASSERT_TRUE(bitwiseEqual(a.criticParams(), b.criticParams())) << "update " << update;
    EXPECT_FALSE(bitwiseEqual(a.criticParams(), c.criticParams())) << "update " << update;
    EXPECT_EQ(a.lastStats().episodes, b.lastStats().episodes);
    EXPECT_EQ(a.lastStats().train_episode_length, b.lastStats().train_episode_length);
    // (Summed per chunk, then added: the same terms in another order.)
    EXPECT_NEAR(a.lastStats().mean_sq_dist, b.lastStats().mean_sq_dist,
                1e-12 * a.lastStats().mean_sq_dist);
    EXPECT_EQ(a.lastStats().policy_loss, b.lastStats().policy_loss);
    // Fresh samples: the PPO ratio against the workers' behaviour log-probs is 1.
    EXPECT_LT(b.lastStats().first_ratio_deviation, 1e-5);
  }
  EXPECT_EQ(a.envSteps(), b.envSteps());
  EXPECT_GT(a.lastStats().episodes, 0);
}

TEST(AggregatedExperience, StepWithRejectsAnotherShape) {
  const TrainOptions opts = tiny();
  Trainer b(opts, fcmnet::test::freshTempPath("experience_shape"), false);
  RolloutStorage wrong(fcmnet::train::rolloutShapeFor(opts, 2));
  EXPECT_THROW(b.stepWith(wrong, CollectInfo{}), std::invalid_argument);
}

TEST(WorkerWeights, RejectsEmbeddedModeWeightsAndBadExtras) {
  const TrainOptions opts = tiny();
  Trainer b(opts, fcmnet::test::freshTempPath("experience_weights"), false);
  fcmnet::Weights m;
  fcmnet::bridge::fillWeightsMessage(1, fcmnet::bridge::trainerWeightsBytes(b), m);
  EXPECT_THROW(fcmnet::bridge::workerWeightsFromMessage(m), std::runtime_error);  // no options
  m.train_options = fcmnet::train::toYaml(b.options());
  m.success_radius_m = 0.1;
  m.critic.assign(b.criticParams().data(), b.criticParams().data() + b.criticParams().size());
  const std::string vn = b.valueNormalizer().saveState();
  m.value_norm.assign(vn.begin(), vn.end());
  EXPECT_NO_THROW(fcmnet::bridge::workerWeightsFromMessage(m));
  fcmnet::Weights short_critic = m;
  short_critic.critic.pop_back();
  EXPECT_THROW(fcmnet::bridge::workerWeightsFromMessage(short_critic), std::runtime_error);
  fcmnet::Weights nan_critic = m;
  nan_critic.critic[0] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(fcmnet::bridge::workerWeightsFromMessage(nan_critic), std::runtime_error);
  fcmnet::Weights no_vn = m;
  no_vn.value_norm.clear();
  EXPECT_THROW(fcmnet::bridge::workerWeightsFromMessage(no_vn), std::runtime_error);
  fcmnet::Weights other_model = m;
  other_model.train_options =
      fcmnet::train::toYaml(tiny({"model.num_agents=3"}));  // options of another team size
  EXPECT_THROW(fcmnet::bridge::workerWeightsFromMessage(other_model), std::runtime_error);
  fcmnet::Weights bad_radius = m;
  bad_radius.success_radius_m = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(fcmnet::bridge::workerWeightsFromMessage(bad_radius), std::runtime_error);
}

TEST(AggregateParams, TrainerModeLagAndWorkerParameters) {
  using fcmnet::bridge::ParamReader;
  XmlRpc::XmlRpcValue v;
  v["config"] = std::string("c.yaml");
  v["run_dir"] = std::string("/tmp/x");
  {
    ParamReader p(v, "/trainer");
    const auto o = fcmnet::bridge::TrainerNodeOptions::fromParams(p);
    EXPECT_EQ(o.mode, fcmnet::bridge::TrainerMode::kEmbedded);
    EXPECT_EQ(o.max_policy_lag, 0);
    EXPECT_EQ(o.local_envs, 0);
  }
  v["mode"] = std::string("aggregate");
  v["max_policy_lag"] = 2;
  v["local_envs"] = 4;
  {
    ParamReader p(v, "/trainer");
    const auto o = fcmnet::bridge::TrainerNodeOptions::fromParams(p);
    EXPECT_EQ(o.mode, fcmnet::bridge::TrainerMode::kAggregate);
    EXPECT_EQ(o.max_policy_lag, 2);
    EXPECT_EQ(o.local_envs, 4);
  }
  const auto trainerError = [](XmlRpc::XmlRpcValue x) -> std::string {
    try {
      ParamReader p(x, "/trainer");
      fcmnet::bridge::TrainerNodeOptions::fromParams(p);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  XmlRpc::XmlRpcValue bad = v;
  bad["mode"] = std::string("workers");
  EXPECT_NE(trainerError(bad).find("mode"), std::string::npos) << trainerError(bad);
  bad = v;
  bad["max_policy_lag"] = -1;
  EXPECT_NE(trainerError(bad).find("max_policy_lag"), std::string::npos) << trainerError(bad);
  bad = v;
  bad["local_envs"] = -2;
  EXPECT_NE(trainerError(bad).find("local_envs"), std::string::npos) << trainerError(bad);

  const auto workerError = [](XmlRpc::XmlRpcValue x) -> std::string {
    try {
      ParamReader p(x, "/worker");
      fcmnet::bridge::RolloutWorkerOptions::fromParams(p);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  XmlRpc::XmlRpcValue w;
  w["envs"] = 2;
  {
    ParamReader p(w, "/worker");
    const auto o = fcmnet::bridge::RolloutWorkerOptions::fromParams(p);
    EXPECT_EQ(o.envs, 2);
    EXPECT_EQ(o.seed, -1);
    EXPECT_TRUE(o.abandon_stale);
    EXPECT_TRUE(o.pause_while_learning);
  }
  w["envs"] = 0;
  EXPECT_NE(workerError(w).find("envs"), std::string::npos) << workerError(w);
  w["envs"] = 2;
  w["env"] = 2;  // a typo
  EXPECT_NE(workerError(w).find("env"), std::string::npos) << workerError(w);
  // A worker id the trainer would refuse (validateExperienceChunk) fails at start-up instead.
  XmlRpc::XmlRpcValue id;
  id["worker_id"] = std::string(fcmnet::bridge::kMaxWorkerIdBytes, 'w');
  EXPECT_EQ(workerError(id), "");
  id["worker_id"] = std::string(fcmnet::bridge::kMaxWorkerIdBytes + 1, 'w');
  const std::string e = workerError(id);
  EXPECT_NE(e.find("/worker/worker_id = 'wwww"), std::string::npos) << e;
  EXPECT_NE(e.find("at most " + std::to_string(fcmnet::bridge::kMaxWorkerIdBytes) + " bytes"),
            std::string::npos)
      << e;
  EXPECT_LT(e.size(), 300u) << e;
}
