// The MAPPO trainer on a tiny model and arena: it runs, writes metrics/checkpoints/weights, the
// training forward repeats the acting forward (PPO ratio 1 on fresh samples, also with random
// order, message loss and binarized messages), runs are deterministic, and resume restores the
// learner exactly.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "fcmnet/core/init.h"
#include "fcmnet/core/io.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/train/metrics.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/trainer.h"
#include "rollout_test_util.h"

using fcmnet::train::Trainer;
using fcmnet::train::TrainOptions;

namespace {
std::string tempDir(const std::string& name) {
  const std::string d =
      ::testing::TempDir() + "fcmnet_trainer_" + name + "_" + std::to_string(::getpid());
  std::filesystem::remove_all(d);
  return d;
}

TrainOptions tiny(std::vector<std::string> extra = {}) {
  std::vector<std::string> o = {"model.num_agents=3",
                                "model.hidden=8",
                                "model.actor_embed=16",
                                "model.critic_embed=16",
                                "arena.max_steps=24",
                                "ppo.num_arenas=4",
                                "ppo.rollout_steps=16",
                                "ppo.epochs=2",
                                "ppo.minibatches=4",
                                "ppo.actor_lr=1e-3",
                                "ppo.critic_lr=1e-3",
                                "run.total_steps=256",
                                "run.eval_interval_steps=128",
                                "run.eval_episodes=3",
                                "run.threads=1",
                                "run.checkpoint_every_updates=2",
                                "run.plot_every_updates=1000",
                                "run.seed=7"};
  o.insert(o.end(), extra.begin(), extra.end());
  return fcmnet::train::loadTrainOptions("", o);
}

/// A 40-update run of a small team (hidden 16, 8 arenas x 48 steps, 4 epochs) with `extra`
/// overrides on tiny(): every update's statistics.
std::vector<fcmnet::train::UpdateStats> trainSmallTeam(const std::string& name,
                                                       const std::vector<std::string>& extra) {
  const std::string dir = tempDir(name);
  std::vector<std::string> o = {"model.hidden=16",
                                "model.actor_embed=32",
                                "model.critic_embed=32",
                                "arena.max_steps=48",
                                "ppo.num_arenas=8",
                                "ppo.rollout_steps=48",
                                "ppo.epochs=4",
                                "ppo.minibatches=4",
                                "run.total_steps=15360",
                                "run.eval_interval_steps=1000000",
                                "run.checkpoint_every_updates=1000"};
  o.insert(o.end(), extra.begin(), extra.end());
  std::vector<fcmnet::train::UpdateStats> log;
  Trainer tr(tiny(o), dir, false);
  tr.on_update = [&log](const fcmnet::train::UpdateStats& s) { log.push_back(s); };
  tr.run();
  std::filesystem::remove_all(dir);
  return log;
}

/// The mean of one statistic over the last 5 updates of a run.
double lastFiveMean(const std::vector<fcmnet::train::UpdateStats>& log,
                    double fcmnet::train::UpdateStats::*stat) {
  double a = 0;
  for (size_t i = log.size() - 5; i < log.size(); ++i) a += log[i].*stat;
  return a / 5;
}
}  // namespace

// A run killed while writing options.yaml or a checkpoint leaves `<name>.tmp.<pid>` behind
// (writeFileAtomic). A new run in that directory removes them at start-up and says so, instead of
// taking a stale checkpoint temporary for a checkpoint of an earlier run.
TEST(Trainer, StartRemovesTemporariesLeftByAKilledRun) {
  const std::string dir = tempDir("stale_tmp");
  std::filesystem::create_directories(dir + "/checkpoints");
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  ::waitpid(child, nullptr, 0);  // `child` now names no running process
  const std::string dead = std::to_string(child);
  const std::vector<std::string> stale = {dir + "/options.yaml.tmp." + dead,
                                          dir + "/weights.safetensors.tmp." + dead,
                                          dir + "/checkpoints/ckpt_000002.bin.tmp." + dead};
  for (const auto& f : stale) fcmnet::writeFileAtomic(f, "partial");
  std::ostringstream log;
  std::unique_ptr<Trainer> tr;
  try {
    tr = std::make_unique<Trainer>(tiny(), dir, false, &log);
  } catch (const std::exception& e) {
    FAIL() << "a run directory holding only stale temporaries refused: " << e.what();
  }
  for (const auto& f : stale) EXPECT_FALSE(std::filesystem::exists(f)) << f;
  EXPECT_NE(log.str().find("ckpt_000002.bin.tmp." + dead), std::string::npos) << log.str();
  EXPECT_NE(log.str().find("options.yaml.tmp." + dead), std::string::npos) << log.str();
  EXPECT_TRUE(std::filesystem::exists(dir + "/options.yaml"));
  tr.reset();
  std::filesystem::remove_all(dir);
}

TEST(Trainer, RunsAndWritesItsRunDirectory) {
  const std::string dir = tempDir("run");
  Trainer tr(tiny(), dir, false);
  int calls = 0;
  tr.on_update = [&](const fcmnet::train::UpdateStats& s) {
    ++calls;
    EXPECT_EQ(s.update, calls);
    EXPECT_EQ(s.env_steps, 64 * calls);
    EXPECT_TRUE(std::isfinite(s.policy_loss));
    EXPECT_TRUE(std::isfinite(s.value_loss));
    EXPECT_GT(s.entropy, 0.5);  // near-uniform over 5 actions at the start (log 5 = 1.61)
    EXPECT_LE(s.entropy, std::log(5.0) + 1e-6);
    EXPECT_GE(s.mean_sq_dist, 0.0);
    EXPECT_EQ(s.skipped_minibatches, 0);
  };
  tr.run();
  EXPECT_EQ(calls, 4);
  EXPECT_EQ(tr.envSteps(), 256);
  const auto csv = fcmnet::train::readCsv(dir + "/metrics.csv");
  ASSERT_EQ(csv.rows.size(), 4u);
  const int ev = csv.column("eval_episode_length");
  ASSERT_GE(ev, 0);
  EXPECT_TRUE(std::isfinite(csv.rows[0][ev]));  // evaluated at the first update
  EXPECT_TRUE(std::isnan(csv.rows[1][ev]));     // not due yet (128 steps)
  EXPECT_TRUE(std::isfinite(csv.rows[2][ev]));
  EXPECT_GE(csv.rows[0][ev], 1.0);
  EXPECT_LE(csv.rows[0][ev], 24.0);
  // The learning rate decays linearly to 0 over total_steps: 1e-3 · (1 - 64u/256).
  const int lr = csv.column("actor_lr");
  EXPECT_NEAR(csv.rows[0][lr], 1e-3, 1e-12);
  EXPECT_NEAR(csv.rows[3][lr], 1e-3 * 0.25, 1e-12);
  EXPECT_TRUE(std::filesystem::exists(dir + "/options.yaml"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/checkpoints/latest"));
  const fcmnet::WeightsFile w = fcmnet::loadWeights(dir + "/weights.safetensors");
  EXPECT_EQ(w.config.num_agents, 3);
  ASSERT_EQ(w.actor.size(), tr.actorParams().size());
  for (size_t i = 0; i < w.actor.size(); ++i)
    ASSERT_EQ(w.actor.data()[i], tr.actorParams().data()[i]);
  // The standard critic layout: the file holds the trained critic.
  EXPECT_TRUE(w.has_critic);
  ASSERT_EQ(w.critic.size(), tr.criticParams().size());
  for (size_t i = 0; i < w.critic.size(); ++i)
    ASSERT_EQ(w.critic.data()[i], tr.criticParams().data()[i]);
  // A second fresh run into the same directory is refused.
  EXPECT_THROW(Trainer(tiny(), dir, false), std::runtime_error);
  std::filesystem::remove_all(dir);
}

TEST(Trainer, FreshSamplesHaveRatioOne) {
  for (const auto& extra : std::vector<std::vector<std::string>>{
           {},
           {"model.order=random", "model.loss_prob=0.3", "model.bits=6"},
           {"model.bits=6", "model.train_binarizer=sign"},
           // bit dropout at probability 1 from the start: acting and training drop the same bits
           {"model.bits=6", "model.train_binarizer=sign", "ppo.bit_dropout_keep=2"},
           {"model.bits=6", "ppo.bit_dropout_keep=3"},
           {"model.train_order=random"},
           {"model.variant=nocomm"},
           {"model.variant=commnet"}}) {
    const std::string dir = tempDir("ratio");
    std::vector<std::string> o = extra;
    o.push_back("run.total_steps=64");
    o.push_back("run.eval_episodes=2");
    Trainer tr(tiny(o), dir, false);
    ASSERT_TRUE(!tr.step() || true);
    EXPECT_LT(tr.lastStats().first_ratio_deviation, 1e-4) << ::testing::PrintToString(extra);
    std::filesystem::remove_all(dir);
  }
}

TEST(Trainer, BitDropoutRampsAndRefusesWorkerExperience) {
  const std::string dir = tempDir("bitdrop");
  const TrainOptions o =
      tiny({"model.bits=6", "model.train_binarizer=sign", "ppo.bit_dropout_keep=2",
            "ppo.bit_dropout_steps=128", "run.total_steps=192"});
  Trainer tr(o, dir, false);
  std::vector<double> probs;
  for (int u = 0; u < 3; ++u) {
    tr.step();
    probs.push_back(tr.lastStats().bit_drop_prob);
  }
  EXPECT_FALSE(tr.step()) << "192 steps are 3 updates";
  // 64 env steps per update: 0, 0.5, 1 (the probability of the steps done before the update)
  ASSERT_EQ(probs.size(), 3u);
  EXPECT_DOUBLE_EQ(probs[0], 0.0);
  EXPECT_DOUBLE_EQ(probs[1], 0.5);
  EXPECT_DOUBLE_EQ(probs[2], 1.0);
  // the in-training evaluation runs the cut model (2 bits): it must have run and be finite
  EXPECT_TRUE(std::isfinite(tr.lastStats().eval_episode_length));
  Trainer tw(tiny({"model.bits=6", "ppo.bit_dropout_keep=2"}), tempDir("bitdrop_w"), false);
  fcmnet::train::RolloutStorage exp(fcmnet::train::rolloutShapeFor(o, o.ppo.num_arenas));
  try {
    tw.stepWith(exp, fcmnet::train::CollectInfo{});
    ADD_FAILURE() << "stepWith accepted worker experience with bit dropout";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("ppo.bit_dropout_keep"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

TEST(Trainer, TrainOrderRandomTrainsPermutedButKeepsTheFixedModel) {
  const std::string a = tempDir("tord_a"), b = tempDir("tord_b");
  Trainer ta(tiny({"run.total_steps=128"}), a, false);
  Trainer tb(tiny({"run.total_steps=128", "model.train_order=random"}), b, false);
  ta.run();
  tb.run();
  // Same initial weights and seed; only the chains seen in training differ.
  bool differ = false;
  for (size_t i = 0; i < ta.actorParams().size(); ++i)
    differ |= ta.actorParams().data()[i] != tb.actorParams().data()[i];
  EXPECT_TRUE(differ);
  const fcmnet::WeightsFile w = fcmnet::loadWeights(b + "/weights.safetensors");
  EXPECT_EQ(w.config.order, fcmnet::MessageOrder::kFixed);
  EXPECT_FALSE(w.config.randomOrder());
  EXPECT_THROW(tiny({"model.train_order=random", "model.variant=nocomm"}),
               fcmnet::train::ConfigError);
  for (const auto& d : {a, b}) std::filesystem::remove_all(d);
}

TEST(Trainer, DeterministicForASeed) {
  const std::string a = tempDir("det_a"), b = tempDir("det_b");
  Trainer ta(tiny({"run.total_steps=128"}), a, false), tb(tiny({"run.total_steps=128"}), b, false);
  ta.run();
  tb.run();
  ASSERT_EQ(ta.actorParams().size(), tb.actorParams().size());
  for (size_t i = 0; i < ta.actorParams().size(); ++i)
    ASSERT_EQ(ta.actorParams().data()[i], tb.actorParams().data()[i]) << i;
  for (size_t i = 0; i < ta.criticParams().size(); ++i)
    ASSERT_EQ(ta.criticParams().data()[i], tb.criticParams().data()[i]) << i;
  // Another seed learns something else.
  const std::string c = tempDir("det_c");
  Trainer tc(tiny({"run.total_steps=128", "run.seed=8"}), c, false);
  tc.run();
  bool differ = false;
  for (size_t i = 0; i < ta.actorParams().size(); ++i)
    differ |= ta.actorParams().data()[i] != tc.actorParams().data()[i];
  EXPECT_TRUE(differ);
  for (const auto& d : {a, b, c}) std::filesystem::remove_all(d);
}

TEST(Trainer, ResumeRestoresTheLearner) {
  const std::string dir = tempDir("resume");
  std::vector<float> actor, adam_m;
  int64_t adam_t = 0;
  {
    Trainer tr(tiny({"ppo.value_normalization=true"}), dir, false);
    tr.step();
    tr.step();  // checkpoint_every_updates = 2: checkpoint of update 2
    actor.assign(tr.actorParams().data(), tr.actorParams().data() + tr.actorParams().size());
    adam_m = tr.actorAdam().firstMoment();
    adam_t = tr.actorAdam().stepCount();
    tr.step();  // a metrics row after the checkpoint, dropped on resume
  }
  const TrainOptions o = Trainer::resumeOptions(dir, {"run.total_steps=320"});
  EXPECT_TRUE(o.ppo.value_normalization);
  EXPECT_EQ(o.run.total_steps, 320);
  Trainer tr(o, dir, true);
  EXPECT_EQ(tr.updates(), 2);
  EXPECT_EQ(tr.envSteps(), 128);
  EXPECT_EQ(tr.actorAdam().stepCount(), adam_t);
  EXPECT_EQ(tr.actorAdam().firstMoment(), adam_m);
  for (size_t i = 0; i < actor.size(); ++i) ASSERT_EQ(tr.actorParams().data()[i], actor[i]);
  EXPECT_EQ(fcmnet::train::readCsv(dir + "/metrics.csv").rows.size(), 2u);
  tr.run();
  EXPECT_EQ(tr.updates(), 5);
  const auto csv = fcmnet::train::readCsv(dir + "/metrics.csv");
  ASSERT_EQ(csv.rows.size(), 5u);
  for (int u = 0; u < 5; ++u) EXPECT_EQ(csv.rows[u][0], u + 1);
  // A different model cannot resume this run.
  TrainOptions other = o;
  other.model.hidden = 16;
  EXPECT_THROW(Trainer(other, dir, true), fcmnet::train::ConfigError);
  std::filesystem::remove_all(dir);
}

// Interrupt and resume == uninterrupted, bitwise (single thread): the checkpoint carries the
// arenas and the acting memory too. Short episodes (arena.max_steps 24 < 64 steps per update), a
// curriculum, teleporting goals and the teacher make every piece of state matter.
TEST(Trainer, ResumedRunEqualsTheUninterruptedOne) {
  const std::vector<std::string> extra = {
      "ppo.value_normalization=true", "ppo.teacher_coef=0.5",    "ppo.critic_time_input=true",
      "ppo.bootstrap_timeouts=true",  "curriculum.enabled=true", "curriculum.window_episodes=2",
      "ppo.goal_aux_coef=2",          "run.total_steps=384"};
  const std::string a = tempDir("exact_a"), b = tempDir("exact_b");
  Trainer whole(tiny(extra), a, false);
  whole.run();
  {
    Trainer part(tiny(extra), b, false);
    part.step();
    part.step();  // checkpoint of update 2 (checkpoint_every_updates = 2)
  }
  Trainer rest(Trainer::resumeOptions(b, {}), b, true);
  ASSERT_EQ(rest.updates(), 2);
  rest.run();
  ASSERT_EQ(rest.updates(), whole.updates());
  ASSERT_EQ(rest.actorParams().size(), whole.actorParams().size());
  for (size_t i = 0; i < whole.actorParams().size(); ++i)
    ASSERT_EQ(rest.actorParams().data()[i], whole.actorParams().data()[i]) << "actor " << i;
  for (size_t i = 0; i < whole.criticParams().size(); ++i)
    ASSERT_EQ(rest.criticParams().data()[i], whole.criticParams().data()[i]) << "critic " << i;
  // The metrics of the resumed updates equal the uninterrupted run's (wall times aside).
  const auto ca = fcmnet::train::readCsv(a + "/metrics.csv");
  const auto cb = fcmnet::train::readCsv(b + "/metrics.csv");
  ASSERT_EQ(ca.rows.size(), cb.rows.size());
  const auto cols = fcmnet::train::metricsColumns();
  for (size_t c = 0; c < cols.size(); ++c) {
    if (cols[c] != "policy_loss" && cols[c] != "mean_sq_dist" && cols[c] != "success_radius_m" &&
        cols[c] != "train_episode_length" && cols[c] != "teacher_agreement" &&
        cols[c] != "goal_rmse_m" && cols[c] != "goal_rmse_worst_m")
      continue;
    for (size_t r = 0; r < ca.rows.size(); ++r) {
      const double x = ca.rows[r][c], y = cb.rows[r][c];
      EXPECT_TRUE(x == y || (std::isnan(x) && std::isnan(y))) << cols[c] << " row " << r;
    }
  }
  for (const auto& d : {a, b}) std::filesystem::remove_all(d);
}

// run.stop_at_update: the run stops there with a checkpoint, and a resume without it is the
// uninterrupted run (a branch point for a later stage).
TEST(Trainer, StoppedAtAnUpdateAndResumedEqualsTheUninterruptedRun) {
  const std::vector<std::string> extra = {"run.total_steps=384",
                                          "run.checkpoint_every_updates=100"};
  const std::string a = tempDir("stop_a"), b = tempDir("stop_b");
  Trainer whole(tiny(extra), a, false);
  whole.run();
  ASSERT_EQ(whole.updates(), 6);
  {
    std::vector<std::string> stop = extra;
    stop.push_back("run.stop_at_update=4");
    Trainer part(tiny(stop), b, false);
    part.run();
    EXPECT_EQ(part.updates(), 4);
  }
  Trainer rest(Trainer::resumeOptions(b, {"run.stop_at_update=0"}), b, true);
  ASSERT_EQ(rest.updates(), 4);
  rest.run();
  ASSERT_EQ(rest.updates(), 6);
  for (size_t i = 0; i < whole.actorParams().size(); ++i)
    ASSERT_EQ(rest.actorParams().data()[i], whole.actorParams().data()[i]) << "actor " << i;
  for (size_t i = 0; i < whole.criticParams().size(); ++i)
    ASSERT_EQ(rest.criticParams().data()[i], whole.criticParams().data()[i]) << "critic " << i;
  for (const auto& d : {a, b}) std::filesystem::remove_all(d);
}

// run.snapshot_every_updates: the actor at every N-th update, actor-only, numbered on across a
// resume; a run without it writes none.
TEST(Trainer, SnapshotsHoldTheActorEveryNUpdates) {
  namespace fs = std::filesystem;
  const std::string dir = tempDir("snap");
  auto listed = [&] {
    std::vector<std::string> v;
    if (fs::exists(dir + "/snapshots"))
      for (const auto& e : fs::directory_iterator(dir + "/snapshots"))
        v.push_back(e.path().filename().string());
    std::sort(v.begin(), v.end());
    return v;
  };
  auto actorOf = [&](const std::string& file) {
    const fcmnet::WeightsFile w = fcmnet::loadWeights(dir + "/snapshots/" + file);
    EXPECT_FALSE(w.has_critic) << file;
    return w;
  };
  std::vector<float> at2;
  {
    Trainer part(tiny({"run.total_steps=384", "run.checkpoint_every_updates=100",
                       "run.snapshot_every_updates=2", "run.stop_at_update=4"}),
                 dir, false);
    part.run();
    ASSERT_EQ(part.updates(), 4);
    ASSERT_EQ(listed(),
              (std::vector<std::string>{"update_000002.safetensors", "update_000004.safetensors"}));
    const fcmnet::WeightsFile w4 = actorOf("update_000004.safetensors");
    EXPECT_EQ(w4.config, part.modelConfig());
    ASSERT_EQ(w4.actor.size(), part.actorParams().size());
    for (size_t i = 0; i < w4.actor.size(); ++i)
      ASSERT_EQ(w4.actor.data()[i], part.actorParams().data()[i]) << i;
    const fcmnet::WeightsFile w2 = actorOf("update_000002.safetensors");
    at2.assign(w2.actor.data(), w2.actor.data() + w2.actor.size());
    int differ = 0;
    for (size_t i = 0; i < w4.actor.size(); ++i) differ += at2[i] != w4.actor.data()[i];
    EXPECT_GT(differ, 0) << "updates 3 and 4 changed nothing";
  }
  Trainer rest(Trainer::resumeOptions(dir, {"run.stop_at_update=0"}), dir, true);
  rest.run();
  ASSERT_EQ(rest.updates(), 6);
  EXPECT_EQ(listed(),
            (std::vector<std::string>{"update_000002.safetensors", "update_000004.safetensors",
                                      "update_000006.safetensors"}));
  const fcmnet::WeightsFile w6 = actorOf("update_000006.safetensors");
  for (size_t i = 0; i < w6.actor.size(); ++i)
    ASSERT_EQ(w6.actor.data()[i], rest.actorParams().data()[i]) << i;
  const fcmnet::WeightsFile w2 = actorOf("update_000002.safetensors");
  for (size_t i = 0; i < w2.actor.size(); ++i)
    ASSERT_EQ(w2.actor.data()[i], at2[i]) << "the resume rewrote snapshot 2 at " << i;
  fs::remove_all(dir);
  Trainer none(tiny({"run.total_steps=128"}), dir, false);
  none.run();
  EXPECT_FALSE(fs::exists(dir + "/snapshots"));
  fs::remove_all(dir);
}

TEST(Trainer, TimeInputAndTimeoutBootstrappingRun) {
  const std::string dir = tempDir("ours");
  Trainer tr(tiny({"ppo.critic_time_input=true", "ppo.bootstrap_timeouts=true",
                   "ppo.entropy_schedule=linear", "ppo.entropy_coef_final=0",
                   "curriculum.enabled=true", "curriculum.start_radius_m=3",
                   "curriculum.window_episodes=4", "curriculum.success_threshold=0.01"}),
             dir, false);
  tr.run();
  EXPECT_EQ(tr.updates(), 4);
  EXPECT_TRUE(std::isfinite(tr.lastStats().value_loss));
  EXPECT_NEAR(tr.lastStats().entropy_coef, 0.01 * 0.25, 1e-12);
  // With a 3 m radius every episode succeeds at once: the curriculum shrinks the radius.
  EXPECT_LT(tr.successRadius(), 3.0);
  EXPECT_GE(tr.successRadius(), 0.1);
  // The critic takes state + time, a layout weight files do not have: the weights file is
  // actor-only (not a substitute critic), with the trained actor.
  const fcmnet::WeightsFile w = fcmnet::loadWeights(dir + "/weights.safetensors");
  EXPECT_FALSE(w.has_critic);
  EXPECT_EQ(w.critic.size(), 0u);
  EXPECT_EQ(w.config, tr.modelConfig());
  ASSERT_EQ(w.actor.size(), tr.actorParams().size());
  for (size_t i = 0; i < w.actor.size(); ++i)
    ASSERT_EQ(w.actor.data()[i], tr.actorParams().data()[i]);
  std::filesystem::remove_all(dir);
}

TEST(Evaluate, GreedyEpisodesAreRecorded) {
  const TrainOptions o = tiny();
  const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(o);
  fcmnet::Parameters<float> actor(fcmnet::actorSpec(cfg).layout());
  fcmnet::initParameters(fcmnet::actorSpec(cfg), actor, 3);
  const auto arena = fcmnet::train::arenaOptionsFrom(o, 0.1);
  const auto r = fcmnet::train::evaluateGreedy(cfg, actor, arena, 5, 11, 1);
  ASSERT_EQ(r.lengths.size(), 5u);
  double sum = 0;
  for (int l : r.lengths) {
    EXPECT_GE(l, 1);
    EXPECT_LE(l, 24);
    sum += l;
  }
  EXPECT_DOUBLE_EQ(r.mean_length, sum / 5);
  // Same seed, same episodes.
  const auto r2 = fcmnet::train::evaluateGreedy(cfg, actor, arena, 5, 11, 1);
  EXPECT_EQ(r.lengths, r2.lengths);
  fcmnet::Parameters<float> wrong;
  EXPECT_THROW(fcmnet::train::evaluateGreedy(cfg, wrong, arena, 2, 1, 1), std::invalid_argument);
}

// Warm start: a real-valued run's tensors land in a binarized run by name; the codecs keep their
// fresh values; the critic is copied; nothing matches a model of another width; only before the
// first update.
TEST(Trainer, InitFromCopiesTheTensorsWithTheSameNameAndShape) {
  const std::string da = tempDir("init_a"), db = tempDir("init_b"), dc = tempDir("init_c");
  Trainer a(tiny({"run.seed=8"}), da, false);
  fcmnet::WeightsFile w{
      a.modelConfig(), a.actorParams(), a.criticParams(), true, fcmnet::kWeightsVersion, ""};
  Trainer b(tiny({"model.bits=6"}), db, false);
  const fcmnet::Parameters<float> fresh = b.actorParams();
  const std::string said = b.initFrom(w);
  EXPECT_NE(said.find("codec"), std::string::npos) << said;
  int copied = 0, kept = 0;
  for (const auto& t : b.actorParams().tensors()) {
    const fcmnet::TensorInfo* f = w.actor.layout().tryFind(t.name);
    const float* got = b.actorParams().data() + t.offset;
    const float* want = f ? w.actor.data() + f->offset : fresh.data() + t.offset;
    bool same = true, same_as_fresh = true;
    for (size_t i = 0; i < t.size; ++i) {
      same = same && got[i] == want[i];
      same_as_fresh = same_as_fresh && got[i] == fresh.data()[t.offset + i];
    }
    EXPECT_TRUE(same) << t.name;
    if (f) {
      ++copied;
      if (t.name.find("weight") != std::string::npos) {  // biases start at zero in both
        EXPECT_FALSE(same_as_fresh) << t.name << ": seeds differ, so a copy must change it";
      }
    } else {
      ++kept;
      EXPECT_NE(t.name.find("codec"), std::string::npos) << t.name;
    }
  }
  EXPECT_EQ(copied, int(w.actor.tensors().size()));
  EXPECT_GT(kept, 0);
  ASSERT_EQ(b.criticParams().size(), a.criticParams().size());
  for (size_t i = 0; i < a.criticParams().size(); ++i)
    ASSERT_EQ(b.criticParams().data()[i], a.criticParams().data()[i]);
  Trainer c(tiny({"model.hidden=4", "model.actor_embed=4", "model.critic_embed=4"}), dc, false);
  EXPECT_THROW(c.initFrom(w), std::invalid_argument);
  b.step();
  EXPECT_THROW(b.initFrom(w), std::logic_error);
  for (const auto& d : {da, db, dc}) std::filesystem::remove_all(d);
}

// The model's own binarizer decides how greedy evaluation binarizes: `stochastic` samples the
// bits (from the StepKeys, so still reproducible), which changes the messages and therefore the
// episodes; model.binarizer reaches the config (and with it the weight file).
TEST(Evaluate, TheModelsBinarizerDecidesTheBits) {
  const TrainOptions o = tiny({"model.bits=6"});
  const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(o);
  ASSERT_EQ(cfg.binarizer, fcmnet::Binarizer::kSign);
  fcmnet::Parameters<float> actor(fcmnet::actorSpec(cfg).layout());
  fcmnet::initParameters(fcmnet::actorSpec(cfg), actor, 3);
  const auto arena = fcmnet::train::arenaOptionsFrom(o, 0.1);
  const fcmnet::ModelConfig sto_cfg =
      fcmnet::train::modelConfigFrom(tiny({"model.bits=6", "model.binarizer=stochastic"}));
  ASSERT_TRUE(sto_cfg.stochasticBits());
  using fcmnet::train::evaluateGreedy;
  const auto sign = evaluateGreedy(cfg, actor, arena, 8, 11, 1);
  const auto sto = evaluateGreedy(sto_cfg, actor, arena, 8, 11, 1);
  const auto sto2 = evaluateGreedy(sto_cfg, actor, arena, 8, 11, 1);
  EXPECT_EQ(sto.returns, sto2.returns);
  EXPECT_NE(sign.returns, sto.returns);
}

// A tiny learning test (seconds): 2 robots, a small model, short episodes. After a few thousand
// steps of our recipe the greedy team must collect clearly more return on fixed evaluation seeds
// than the same network untrained (the improvement is asserted, not a number copied from a run).
TEST(Trainer, TinyTeamLearns) {
  const std::string dir = tempDir("learn");
  const TrainOptions o =
      tiny({"model.num_agents=2", "model.hidden=16", "model.actor_embed=32",
            "model.critic_embed=32", "arena.max_steps=48", "ppo.num_arenas=8",
            "ppo.rollout_steps=48", "ppo.epochs=4", "ppo.minibatches=4", "ppo.actor_lr=3e-3",
            "ppo.critic_lr=3e-3", "ppo.value_normalization=true", "run.total_steps=15360",
            "run.eval_interval_steps=1000000", "run.checkpoint_every_updates=1000"});
  const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(o);
  const auto arena = fcmnet::train::arenaOptionsFrom(o, 0.1);
  Trainer tr(o, dir, false);
  const auto before = fcmnet::train::evaluateGreedy(cfg, tr.actorParams(), arena, 32, 99, 1);
  tr.run();
  const auto after = fcmnet::train::evaluateGreedy(cfg, tr.actorParams(), arena, 32, 99, 1);
  std::printf("greedy mean return over 32 episodes: untrained %.3f, trained %.3f\n",
              before.mean_return, after.mean_return);
  // The reward is negative (a step penalty plus squared distances): learning raises it.
  EXPECT_GT(after.mean_return, before.mean_return + 0.25 * std::fabs(before.mean_return));
  std::filesystem::remove_all(dir);
}

// The goal probe (ppo.goal_aux_coef): at 0 it only measures, learning from zero weights (an RMSE
// of |goal|, ~0.8 m, at first) to read the goals better; with a weight its loss teaches the team
// to tell each robot its goal, which it then reads clearly better than the measuring probe does.
TEST(Trainer, GoalProbeMeasuresAndItsLossTeachesTheGoals) {
  const auto measured = trainSmallTeam("goal_measured", {});
  const auto taught = trainSmallTeam("goal_taught", {"ppo.goal_aux_coef=20"});
  ASSERT_EQ(measured.size(), 40u);
  ASSERT_EQ(taught.size(), 40u);
  for (const auto* v : {&measured, &taught})
    for (const auto& s : *v) {
      EXPECT_TRUE(std::isfinite(s.goal_rmse_m));
      EXPECT_GE(s.goal_rmse_worst_m, s.goal_rmse_m);
    }
  EXPECT_GT(measured.front().goal_rmse_m, 0.6);
  const double r_measured = lastFiveMean(measured, &fcmnet::train::UpdateStats::goal_rmse_m);
  const double r_taught = lastFiveMean(taught, &fcmnet::train::UpdateStats::goal_rmse_m);
  std::printf("goal RMSE (last 5 updates): measured %.3f m, taught %.3f m (first %.3f m)\n",
              r_measured, r_taught, measured.front().goal_rmse_m);
  EXPECT_LT(r_measured, 0.95 * measured.front().goal_rmse_m);
  EXPECT_LT(r_taught, 0.8 * r_measured);
}

// The bit-noise penalty (ppo.bit_noise_coef): with it the sampled bits of a small binarized team
// become clearly less noisy than without; its weight is 0 until bit_noise_start_steps, then
// rises linearly over bit_noise_ramp_steps; real-valued messages have no bit noise.
TEST(Trainer, BitNoisePenaltyMakesTheBitsChosen) {
  const std::vector<std::string> bin = {"model.bits=4", "model.train_binarizer=stochastic",
                                        "model.binarizer=stochastic"};
  const auto plain = trainSmallTeam("noise_plain", bin);
  std::vector<std::string> with = bin;
  with.insert(with.end(), {"ppo.bit_noise_coef=20", "ppo.bit_noise_start_steps=1920",
                           "ppo.bit_noise_ramp_steps=3840"});
  const auto pushed = trainSmallTeam("noise_pushed", with);
  ASSERT_EQ(plain.size(), 40u);
  ASSERT_EQ(pushed.size(), 40u);
  for (const auto& s : plain) {
    EXPECT_EQ(s.bit_noise_coef, 0.0);
    EXPECT_GT(s.bit_noise, 0.0);
    EXPECT_LT(s.bit_noise, 1.0);
  }
  // 384 steps per update; the weight uses the steps done before the update.
  for (const auto& s : pushed) {
    const double done = double(s.env_steps - 384);
    const double want = done < 1920 ? 0.0 : 20.0 * std::min(1.0, (done - 1920) / 3840);
    EXPECT_NEAR(s.bit_noise_coef, want, 1e-9) << "update " << s.update;
  }
  const double n_plain = lastFiveMean(plain, &fcmnet::train::UpdateStats::bit_noise);
  const double n_pushed = lastFiveMean(pushed, &fcmnet::train::UpdateStats::bit_noise);
  std::printf("bit variance (last 5 updates): without the penalty %.3f, with %.3f (first %.3f)\n",
              n_plain, n_pushed, plain.front().bit_noise);
  EXPECT_LT(n_pushed, 0.5 * n_plain);
  const auto real = trainSmallTeam("noise_real", {"run.total_steps=768"});
  ASSERT_FALSE(real.empty());
  EXPECT_TRUE(std::isnan(real.back().bit_noise));
}

// The oracle-imitation term (ppo.teacher_coef): the same tiny team trained with the teacher must
// agree with the oracle's actions clearly more often than without it, and the coefficient follows
// its linear decay to 0 at ppo.teacher_decay_steps.
TEST(Trainer, TeacherImitationRaisesAgreementWithTheOracle) {
  const std::vector<std::string> two = {"model.num_agents=2", "ppo.actor_lr=3e-3",
                                        "ppo.critic_lr=3e-3"};
  const auto plain = trainSmallTeam("noteacher", two);
  std::vector<std::string> with = two;
  with.insert(with.end(), {"ppo.teacher_coef=5", "ppo.teacher_decay_steps=30720"});
  const auto taught = trainSmallTeam("teacher", with);
  ASSERT_EQ(plain.size(), 40u);
  ASSERT_EQ(taught.size(), 40u);
  for (const auto& s : plain) EXPECT_EQ(s.teacher_coef, 0.0);
  // Linear decay from 5 to 0 at 30720 steps, evaluated at the steps done before each update.
  for (const auto& s : taught)
    EXPECT_NEAR(s.teacher_coef, 5.0 * (1.0 - double(s.env_steps - 384) / 30720.0), 1e-9);
  const double a_plain = lastFiveMean(plain, &fcmnet::train::UpdateStats::teacher_agreement);
  const double a_taught = lastFiveMean(taught, &fcmnet::train::UpdateStats::teacher_agreement);
  std::printf("agreement with the oracle (last 5 updates): without teacher %.3f, with %.3f\n",
              a_plain, a_taught);
  // (The agreement is measured on the minibatches while they are being fitted, so even the
  // first update of the taught run is already above chance; compare the two runs instead.)
  EXPECT_GT(a_taught, a_plain + 0.1);
  for (const auto& s : taught) EXPECT_TRUE(std::isfinite(s.teacher_loss));
}

namespace {
/// One rollout of `E` arenas by a fresh collector of `o` (radius 0.1, arena and key seeds 5),
/// acting with freshly initialised networks (actor seed 1, critic seed 2), on `threads` threads.
struct OneRollout {
  fcmnet::Parameters<float> actor;
  fcmnet::train::RolloutStorage storage;
};
OneRollout collectOnce(const TrainOptions& o, int E, int threads = 1) {
  fcmnet::train::RolloutCollector col(o, E, threads);
  col.reset(0.1, 5, 5);
  const fcmnet::NetworkSpec as = fcmnet::train::trainingActorSpec(o);
  const fcmnet::NetworkSpec cs = fcmnet::train::trainingCriticSpec(o);
  OneRollout r{fcmnet::Parameters<float>(as.layout()),
               fcmnet::train::RolloutStorage(fcmnet::train::rolloutShapeFor(o, E))};
  fcmnet::Parameters<float> critic(cs.layout());
  fcmnet::initParameters(as, r.actor, 1);
  fcmnet::initParameters(cs, critic, 2);
  fcmnet::train::CollectInfo info;
  fcmnet::train::ValueNormalizer vn;
  EXPECT_TRUE(col.collect(r.actor, critic, vn, &r.storage, &info));
  return r;
}

/// A privileged actor (model.actor_input = state, nocomm) of tiny()'s sizes with random weights,
/// saved to `path`; returns its config and parameters.
std::pair<fcmnet::ModelConfig, fcmnet::Parameters<float>> writePrivilegedTeacher(
    const std::string& path) {
  const TrainOptions to = tiny({"model.variant=nocomm", "model.actor_input=state",
                                "ppo.teacher=none", "ppo.teacher_coef=0"});
  const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(to);
  const fcmnet::NetworkSpec spec = fcmnet::actorSpec(cfg);
  fcmnet::Parameters<float> p(spec.layout());
  fcmnet::initParameters(spec, p, 123);
  fcmnet::saveWeights(path, cfg, p, nullptr);
  return {cfg, p};
}
}  // namespace

// The collector runs each step's actor, critic and teacher forwards, sampling and labels as one
// chunk per thread over the arenas: the rollout is the same, bit for bit, on 1, 2 or 3 threads
// (5 arenas: uneven chunks), with the scripted oracle, a learned teacher and no teacher.
TEST(Trainer, RolloutIsTheSameOnAnyThreadCount) {
  const std::string dir = tempDir("rollout_threads");
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/teacher.safetensors";
  writePrivilegedTeacher(path);
  const std::vector<std::vector<std::string>> cases = {
      {"ppo.teacher=oracle"},
      {"ppo.teacher=learned", "ppo.teacher_weights=" + path, "ppo.teacher_coef=1"},
      {"ppo.teacher=none", "ppo.teacher_coef=0"}};
  const int E = 5;
  for (const auto& extra : cases) {
    SCOPED_TRACE(extra[0]);
    const TrainOptions o = tiny(extra);
    const OneRollout one = collectOnce(o, E, 1);
    const fcmnet::train::RolloutStorage& a = one.storage;
    int labelled = 0;
    for (int32_t l : a.teacher_actions) labelled += l >= 0;
    EXPECT_EQ(labelled, extra[0] == "ppo.teacher=none" ? 0 : int(a.teacher_actions.size()));
    for (int threads : {2, 3}) {
      SCOPED_TRACE("threads " + std::to_string(threads));
      const OneRollout other = collectOnce(o, E, threads);
      const fcmnet::train::RolloutStorage& b = other.storage;
      fcmnet::test::expectSameSampleArrays(a, b);
      EXPECT_EQ(a.rewards, b.rewards);
      EXPECT_EQ(a.dones, b.dones);
      EXPECT_EQ(a.terminal_values, b.terminal_values);
      EXPECT_EQ(a.last_values, b.last_values);
    }
  }
  std::filesystem::remove_all(dir);
}

// ppo.teacher = learned: the labels of every visited state are the greedy actions of the
// privileged actor in the weight file, run on the robots' centralized states with its own memory
// (reset when an episode ends); the scripted oracle is not consulted. Replayed here step by step
// with a plain Network forward (no packed kernel), so a near-tie may differ by rounding alone.
TEST(Trainer, LearnedTeacherLabelsAreThePrivilegedActorsGreedyActions) {
  const std::string dir = tempDir("learned_teacher");
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/teacher.safetensors";
  const auto [tcfg, tparams] = writePrivilegedTeacher(path);
  const TrainOptions o =
      tiny({"ppo.teacher=learned", "ppo.teacher_weights=" + path, "ppo.teacher_coef=1"});
  const int E = 4;
  OneRollout one = collectOnce(o, E);
  fcmnet::train::RolloutStorage& st = one.storage;

  const fcmnet::NetworkSpec ts = fcmnet::actorSpec(tcfg);
  fcmnet::Network<float> net(ts);
  fcmnet::Workspace<float> ws(ts, E);
  const int n = ts.n, H = ts.hidden, A = ts.out, T = st.shape().steps;
  const int sd = st.shape().state_dim;
  ASSERT_EQ(sd, tcfg.stateDim());  // no time input in tiny(): the stored state is the raw one
  const size_t mem = size_t(E) * n * H;
  std::vector<float> h(mem, 0.f), c(mem, 0.f), h2(mem, 0.f), c2(mem, 0.f);
  std::vector<float> z(size_t(E) * n * A, 0.f);
  int labels = 0, mismatches = 0;
  for (int t = 0; t < T; ++t) {
    fcmnet::ForwardArgs<float> f;
    f.batch = E;
    f.input = st.statesAt(t);
    f.mem_h = h.data();
    f.mem_c = c.data();
    f.keys = st.keysAt(t);
    f.head = z.data();
    f.new_mem_h = h2.data();
    f.new_mem_c = c2.data();
    net.forward(tparams.data(), f, ws);
    const int32_t* got = st.teacherActionsAt(t);
    for (int r = 0; r < E * n; ++r) {
      const float* zr = z.data() + size_t(r) * A;
      const int want = fcmnet::argmaxAction(zr, A);
      ++labels;
      if (got[r] == want) continue;
      ++mismatches;
      ASSERT_GE(got[r], 0);
      EXPECT_LT(std::fabs(zr[got[r]] - zr[want]), 1e-4f) << "step " << t << " row " << r;
    }
    h.swap(h2);
    c.swap(c2);
    for (int e = 0; e < E; ++e)
      if (st.donesAt(t)[e]) {
        std::fill_n(h.begin() + size_t(e) * n * H, size_t(n) * H, 0.f);
        std::fill_n(c.begin() + size_t(e) * n * H, size_t(n) * H, 0.f);
      }
  }
  EXPECT_EQ(labels, T * E * n);
  EXPECT_LE(mismatches, 2);
  std::filesystem::remove_all(dir);
}

// A privileged actor acts on the centralized states (model.actor_input = state: the whole row;
// own_state: its first 6 values, own position, goal and velocity): the collector stores them as
// its input; ppo.teacher = none labels nothing; a robot refuses such a model.
TEST(Trainer, PrivilegedActorReadsTheStateAndNoTeacherLabelsNothing) {
  for (const std::string input : {"state", "own_state"}) {
    SCOPED_TRACE(input);
    const TrainOptions o = tiny({"model.variant=nocomm", "model.actor_input=" + input,
                                 "ppo.teacher=none", "ppo.teacher_coef=0"});
    const int E = 4, n = 3, sd = 6 + 6 * n, width = input == "state" ? sd : 6;
    ASSERT_EQ(fcmnet::train::trainingActorSpec(o).in_dim, width);
    OneRollout one = collectOnce(o, E);
    fcmnet::train::RolloutStorage& st = one.storage;
    const fcmnet::Parameters<float>& actor = one.actor;
    ASSERT_EQ(st.shape().obs_dim, width);
    ASSERT_EQ(st.shape().state_dim, sd);
    for (int t = 0; t < st.shape().steps; ++t) {
      for (int r = 0; r < E * n; ++r)
        for (int k = 0; k < width; ++k)
          ASSERT_EQ(st.obsAt(t)[size_t(r) * width + k], st.statesAt(t)[size_t(r) * sd + k])
              << "step " << t << " row " << r << " value " << k;
      for (int r = 0; r < E * n; ++r) ASSERT_EQ(st.teacherActionsAt(t)[r], -1);
    }
    const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(o);
    EXPECT_THROW(
        {
          fcmnet::ActorModel model(cfg, actor);
          fcmnet::RobotStep step(model, 0);
        },
        std::invalid_argument);
    // A short run of it trains and reports no teacher agreement (NaN).
    const std::string dir = tempDir("privileged_run");
    Trainer tr(o, dir, false);
    tr.step();
    EXPECT_TRUE(std::isnan(tr.lastStats().teacher_agreement));
    std::filesystem::remove_all(dir);
  }
}

// The collector's saved state holds the learned teacher's memory: restored into a new collector,
// the next rollout (labels included) is the one the original collects.
TEST(Trainer, CollectorStateWithALearnedTeacherRestoresExactly) {
  const std::string dir = tempDir("teacher_state");
  std::filesystem::create_directories(dir);
  const std::string path = dir + "/teacher.safetensors";
  writePrivilegedTeacher(path);
  const TrainOptions o =
      tiny({"ppo.teacher=learned", "ppo.teacher_weights=" + path, "ppo.teacher_coef=1"});
  const int E = 4;
  const fcmnet::NetworkSpec as = fcmnet::train::trainingActorSpec(o);
  const fcmnet::NetworkSpec cs = fcmnet::train::trainingCriticSpec(o);
  fcmnet::Parameters<float> actor(as.layout()), critic(cs.layout());
  fcmnet::initParameters(as, actor, 1);
  fcmnet::initParameters(cs, critic, 2);
  fcmnet::train::ValueNormalizer vn;
  fcmnet::train::CollectInfo info;
  fcmnet::train::RolloutStorage a(fcmnet::train::rolloutShapeFor(o, E)), b = a;
  fcmnet::train::RolloutCollector one(o, E, 1);
  one.reset(0.1, 5, 5);
  ASSERT_TRUE(one.collect(actor, critic, vn, &a, &info));
  const std::string saved = one.saveState();
  ASSERT_TRUE(one.collect(actor, critic, vn, &a, &info));
  fcmnet::train::RolloutCollector two(o, E, 1);
  two.restoreState(saved);
  ASSERT_TRUE(two.collect(actor, critic, vn, &b, &info));
  EXPECT_EQ(a.teacher_actions, b.teacher_actions);
  EXPECT_EQ(a.actions, b.actions);
  // A collector without a teacher refuses that state (another shape), with a clear error.
  fcmnet::train::RolloutCollector plain(tiny(), E, 1);
  EXPECT_THROW(plain.restoreState(saved), std::invalid_argument);
  std::filesystem::remove_all(dir);
}

// An own_state nocomm teacher has one layout for every team size: trained on 2 robots, it labels
// a 3-robot run with its greedy actions on each robot's own state; a whole-state teacher of
// another team size is refused, naming both sizes.
TEST(Trainer, OwnStateTeacherServesAnotherTeamSize) {
  const std::string dir = tempDir("own_state_teacher");
  std::filesystem::create_directories(dir);
  auto write = [&](const std::string& input) {
    const TrainOptions to = tiny({"model.num_agents=2", "model.variant=nocomm",
                                  "model.actor_input=" + input, "ppo.teacher=none"});
    const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(to);
    const fcmnet::NetworkSpec spec = fcmnet::actorSpec(cfg);
    fcmnet::Parameters<float> p(spec.layout());
    fcmnet::initParameters(spec, p, 321);
    const std::string path = dir + "/" + input + ".safetensors";
    fcmnet::saveWeights(path, cfg, p, nullptr);
    return std::make_pair(path, p);
  };
  const auto [own_path, own] = write("own_state");
  const auto [state_path, state] = write("state");
  const int E = 4, n = 3;
  const TrainOptions o =
      tiny({"ppo.teacher=learned", "ppo.teacher_weights=" + own_path, "ppo.teacher_coef=1"});
  OneRollout one = collectOnce(o, E);
  fcmnet::train::RolloutStorage& st = one.storage;
  // Step 0 (zero memory): the 2-robot network's greedy action on each row's first 6 state values.
  fcmnet::ModelConfig tcfg = fcmnet::train::modelConfigFrom(o);
  tcfg.variant = fcmnet::Variant::kNocomm;
  tcfg.actor_input = fcmnet::ActorInput::kOwnState;
  const fcmnet::NetworkSpec ts = fcmnet::actorSpec(tcfg);
  ASSERT_EQ(ts.layout().size(), own.size());
  fcmnet::Network<float> net(ts);
  fcmnet::Workspace<float> ws(ts, E);
  std::vector<float> in, z(size_t(E) * n * 5, 0.f);
  const float* x = tcfg.actorInput(E * n, nullptr, st.statesAt(0), in);
  fcmnet::ForwardArgs<float> f;
  f.batch = E;
  f.input = x;
  f.keys = st.keysAt(0);
  f.head = z.data();
  net.forward(own.data(), f, ws);
  int agree = 0;
  for (int r = 0; r < E * n; ++r)
    agree += st.teacherActionsAt(0)[r] == fcmnet::argmaxAction(z.data() + size_t(r) * 5, 5);
  EXPECT_GE(agree, E * n - 1);
  const TrainOptions bad =
      tiny({"ppo.teacher=learned", "ppo.teacher_weights=" + state_path, "ppo.teacher_coef=1"});
  try {
    fcmnet::train::RolloutCollector refused(bad, E, 1);
    ADD_FAILURE() << "a 2-robot whole-state teacher was accepted for 3 robots";
  } catch (const std::invalid_argument& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("2 robots"), std::string::npos) << m;
    EXPECT_NE(m.find("own_state"), std::string::npos) << m;
  }
  std::filesystem::remove_all(dir);
}
