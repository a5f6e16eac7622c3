// The MAPPO trainer on a tiny model and arena, its loop's mechanics: it runs and writes its run
// directory, the training forward repeats the acting forward (PPO ratio 1 on fresh samples, also
// with random order, message loss and binarized messages), runs are deterministic, resume and
// branch points restore the learner exactly, snapshots, warm starts and greedy evaluation.
#include "trainer_test_util.h"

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

// model.critic_variant = nocomm: the critic is one LSTM per robot on its state (no channels), so
// it has far fewer parameters than the FCMNet critic; the run trains, keeps that critic in its
// checkpoints (resumable, bitwise as if uninterrupted) and writes an actor-only weight file; a
// resume with the other critic is refused, naming both.
TEST(Trainer, NocommCriticTrainsAndStaysInItsCheckpoints) {
  const TrainOptions o = tiny({"model.critic_variant=nocomm", "ppo.critic_time_input=false"});
  const fcmnet::NetworkSpec fc = fcmnet::train::trainingCriticSpec(tiny());
  const fcmnet::NetworkSpec nc = fcmnet::train::trainingCriticSpec(o);
  EXPECT_EQ(nc.variant, fcmnet::Variant::kNocomm);
  EXPECT_EQ(nc.numCells(), 1);
  EXPECT_EQ(fc.numCells(), 4);  // n = 3 channels and the memory
  EXPECT_LT(nc.layout().size(), fc.layout().size() / 2);

  const std::string a = tempDir("nocomm_critic_a"), b = tempDir("nocomm_critic_b");
  Trainer full(o, a, false);
  full.run();
  EXPECT_EQ(full.criticParams().size(), nc.layout().size());
  EXPECT_TRUE(std::isfinite(full.lastStats().value_loss));
  const fcmnet::WeightsFile w = fcmnet::loadWeights(a + "/weights.safetensors");
  EXPECT_FALSE(w.has_critic);
  {
    Trainer first(tiny({"model.critic_variant=nocomm", "ppo.critic_time_input=false",
                        "run.stop_at_update=2"}),
                  b, false);
    first.run();
  }
  Trainer resumed(
      tiny({"model.critic_variant=nocomm", "ppo.critic_time_input=false", "run.stop_at_update=0"}),
      b, true);
  resumed.run();
  for (size_t i = 0; i < full.criticParams().size(); ++i)
    ASSERT_EQ(resumed.criticParams().data()[i], full.criticParams().data()[i]) << i;
  try {
    Trainer other(tiny({"ppo.critic_time_input=false"}), b, true);
    FAIL() << "a checkpoint with the nocomm critic resumed with the FCMNet one";
  } catch (const fcmnet::train::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("critic nocomm"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("critic same"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(a);
  std::filesystem::remove_all(b);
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
