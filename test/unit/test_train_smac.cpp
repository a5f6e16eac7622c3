// The task interface (train/task.h) with the SMAC task behind it: options, the map's sizes, masks
// and dead agents in the collected experience, the task's state, a short training run.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <functional>
#include <set>
#include <string>
#include <vector>

#include "fcmnet/core/random.h"
#include "fcmnet/train/evaluator.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/run_config.h"
#include "fcmnet/train/smac_task.h"
#include "fcmnet/train/task.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/trainer.h"

using fcmnet::train::ConfigError;
using fcmnet::train::loadTrainOptions;
using fcmnet::train::makeTask;
using fcmnet::train::TaskKind;
using fcmnet::train::TrainOptions;

namespace {

/// A small SMAC run on `map` (run from the repository root: config/smac).
TrainOptions smacOptions(const std::string& map, int agents, std::vector<std::string> extra = {}) {
  std::vector<std::string> o = {"task=smac",
                                "smac.map=" + map,
                                "model.num_agents=" + std::to_string(agents),
                                "model.hidden=8",
                                "model.actor_embed=8",
                                "model.critic_embed=8",
                                "ppo.teacher=none",
                                "ppo.teacher_coef=0",
                                "ppo.num_arenas=3",
                                "ppo.rollout_steps=40",
                                "ppo.epochs=1",
                                "ppo.minibatches=2",
                                "run.threads=1",
                                "run.eval_episodes=3",
                                "run.total_steps=240",
                                "run.eval_interval_steps=1000000",
                                "run.seed=5"};
  o.insert(o.end(), extra.begin(), extra.end());
  return loadTrainOptions("", o);
}

std::string errorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(SmacTask, OptionsSelectTheTaskAndItsMap) {
  const TrainOptions o = fcmnet::train::parseTrainOptions(
      "task: smac\nsmac:\n  map: 3s_vs_3z\nmodel:\n  num_agents: 3\nppo:\n  teacher: none\n",
      "test.yaml");
  EXPECT_EQ(o.task, TaskKind::kSmac);
  EXPECT_EQ(o.smac.map, "3s_vs_3z");
  // The effective options read back to the same.
  const TrainOptions back =
      fcmnet::train::parseTrainOptions(fcmnet::train::toYaml(o), "options.yaml");
  EXPECT_EQ(back.task, TaskKind::kSmac);
  EXPECT_EQ(fcmnet::train::toYaml(back), fcmnet::train::toYaml(o));
  // The model's sizes are the map's: SMAC's obs 36 and 9 actions; the critic reads the agent's
  // observation and the state (36 + 54).
  const fcmnet::ModelConfig c = fcmnet::train::modelConfigFrom(o);
  EXPECT_EQ(c.num_actions, 9);
  EXPECT_EQ(c.obsDim(), 36);
  EXPECT_EQ(c.stateDim(), 90);
  // The shipped per-map configs load.
  for (const char* m :
       {"2m_vs_1z", "3m", "2c_vs_64zg", "3s_vs_3z", "3s_vs_4z", "10m_vs_11m", "5m_vs_6m"}) {
    const TrainOptions mo = loadTrainOptions(std::string("config/smac/") + m + ".yaml");
    EXPECT_EQ(mo.smac.map, m);
    EXPECT_EQ(fcmnet::train::modelConfigFrom(mo).num_agents, mo.model.num_agents) << m;
  }
}

TEST(SmacTask, BadOptionsAreClearErrors) {
  const std::string unknown =
      errorOf([] { makeTask(smacOptions("3m", 3, {"smac.map=4m_vs_nothing"}), 1, 0, 0.1); });
  EXPECT_NE(unknown.find("smac.map = '4m_vs_nothing'"), std::string::npos) << unknown;
  EXPECT_NE(unknown.find("3s_vs_3z"), std::string::npos) << unknown;  // lists the maps
  const std::string agents = errorOf([] { makeTask(smacOptions("3m", 5), 1, 0, 0.1); });
  EXPECT_NE(agents.find("model.num_agents = 5"), std::string::npos) << agents;
  EXPECT_NE(agents.find("set model.num_agents = 3"), std::string::npos) << agents;
  EXPECT_NE(errorOf([] { loadTrainOptions("", {"task=starcraft"}); }).find("pathfinding | smac"),
            std::string::npos);
  EXPECT_NE(errorOf([] { smacOptions("../3m", 3); }).find("smac.map = '../3m'"), std::string::npos);
  EXPECT_NE(errorOf([] { loadTrainOptions("", {"task=smac"}); }).find("ppo.teacher = oracle"),
            std::string::npos);
}

TEST(SmacTask, MasksStatesAndDeadAgents) {
  const TrainOptions o = smacOptions("3m", 3);
  auto task = makeTask(o, 2, 9, 0.1);
  const int E = task->envs(), n = task->agents(), A = task->numActions();
  ASSERT_EQ(A, 9);
  ASSERT_NE(task->availActions(), nullptr);
  fcmnet::Rng rng(3);
  std::vector<int> act(size_t(E) * n);
  bool saw_dead = false;
  int ended = 0;
  for (int t = 0; t < 400 && ended < 4; ++t) {
    const uint8_t* av = task->availActions();
    const uint8_t* alive = task->alive();
    for (int r = 0; r < E * n; ++r) {
      // Dead: the no-op alone; alive: never the no-op.
      if (!alive[r]) {
        saw_dead = true;
        EXPECT_EQ(av[size_t(r) * A], 1);
        for (int k = 1; k < A; ++k) EXPECT_EQ(av[size_t(r) * A + k], 0);
      } else {
        EXPECT_EQ(av[size_t(r) * A], 0);
      }
      // The critic state: the agent's observation, then the global state.
      EXPECT_EQ(std::memcmp(task->states() + size_t(r) * task->stateDim(),
                            task->observations() + size_t(r) * task->obsDim(),
                            sizeof(float) * task->obsDim()),
                0);
      std::vector<int> legal;
      for (int k = 0; k < A; ++k)
        if (av[size_t(r) * A + k]) legal.push_back(k);
      act[r] = legal[rng.uniformInt(legal.size())];
    }
    task->step(act.data());
    for (const auto& ep : task->finished()) {
      ++ended;
      EXPECT_EQ(task->stepCount(ep.env), 0);  // restarted
      EXPECT_LE(ep.length, task->episodeLimit());
    }
  }
  EXPECT_TRUE(saw_dead);
  EXPECT_GE(ended, 1);
}

TEST(SmacTask, SavedStateContinuesBitExactly) {
  const TrainOptions o = smacOptions("3s_vs_3z", 3);
  auto a = makeTask(o, 2, 4, 0.1);
  fcmnet::Rng rng(8);
  auto randomStep = [&](fcmnet::train::Task& t, fcmnet::Rng& r) {
    std::vector<int> act(size_t(t.envs()) * t.agents());
    for (size_t i = 0; i < act.size(); ++i) {
      std::vector<int> legal;
      for (int k = 0; k < t.numActions(); ++k)
        if (t.availActions()[i * t.numActions() + k]) legal.push_back(k);
      act[i] = legal[r.uniformInt(legal.size())];
    }
    t.step(act.data());
  };
  for (int t = 0; t < 30; ++t) randomStep(*a, rng);
  const std::string saved = a->saveState();
  auto b = makeTask(o, 2, 0, 0.1);  // another seed: the state carries the copies' own
  b->restoreState(saved);
  fcmnet::Rng ra(77), rb(77);
  for (int t = 0; t < 200; ++t) {
    randomStep(*a, ra);
    randomStep(*b, rb);
    ASSERT_EQ(std::memcmp(a->states(), b->states(),
                          sizeof(float) * size_t(a->envs()) * a->agents() * a->stateDim()),
              0)
        << t;
    ASSERT_EQ(std::memcmp(a->rewards(), b->rewards(), sizeof(float) * a->envs() * a->agents()), 0);
  }
  EXPECT_THROW(b->restoreState(saved.substr(0, 10)), std::invalid_argument);
}

TEST(SmacTask, CollectedExperienceHoldsMasksAndDeadAgentsNoOps) {
  const TrainOptions o = smacOptions("3m", 3);
  fcmnet::train::RolloutCollector col(o, 3, 1);
  col.reset(0.1, 1, 2);
  fcmnet::train::TrainedNetwork actor(fcmnet::train::trainingActorSpec(o), {}, 1),
      critic(fcmnet::train::trainingCriticSpec(o), {}, 2);
  fcmnet::train::RolloutStorage st(fcmnet::train::rolloutShapeFor(o, 3));
  ASSERT_EQ(st.shape().masked_actions, 9);
  fcmnet::train::CollectInfo info;
  fcmnet::train::ValueNormalizer vn;
  col.collect(actor.params, critic.params, vn, &st, &info);
  int dead = 0;
  for (size_t r = 0; r < st.actions.size(); ++r) {
    EXPECT_EQ(st.avail[r * 9 + size_t(st.actions[r])], 1) << r;  // every action was available
    if (!st.active[r]) {
      ++dead;
      EXPECT_EQ(st.actions[r], 0);
      EXPECT_EQ(st.logp[r], 0.0f);  // the only action: probability 1
    }
  }
  EXPECT_GT(dead, 0);
  // The team reward is shared.
  for (size_t r = 0; r < st.rewards.size(); r += 3) {
    EXPECT_EQ(st.rewards[r], st.rewards[r + 1]);
    EXPECT_EQ(st.rewards[r], st.rewards[r + 2]);
  }
}

TEST(SmacTask, TrainingIsDeterministicAndEvaluatesWinRates) {
  const TrainOptions o = smacOptions("3m", 3);
  const std::string d1 = "/tmp/fcmnet_test_smac_" + std::to_string(::getpid()) + "_a",
                    d2 = "/tmp/fcmnet_test_smac_" + std::to_string(::getpid()) + "_b";
  std::filesystem::remove_all(d1);
  std::filesystem::remove_all(d2);
  fcmnet::train::Trainer a(o, d1, false), b(o, d2, false);
  a.run();
  b.run();
  EXPECT_EQ(a.actorParams().size(), b.actorParams().size());
  EXPECT_EQ(std::memcmp(a.actorParams().data(), b.actorParams().data(),
                        sizeof(float) * a.actorParams().size()),
            0);
  // A fresh sample's ratio is exactly 1 with masks too (the same masked log-probability when
  // acting and learning).
  EXPECT_LT(a.lastStats().first_ratio_deviation, 1e-5);
  const auto r = a.evaluate(4);
  EXPECT_EQ(r.lengths.size(), 4u);
  for (int len : r.lengths) EXPECT_GT(len, 0);
  EXPECT_GE(r.success_rate, 0.0);
  EXPECT_LE(r.success_rate, 1.0);
  std::filesystem::remove_all(d1);
  std::filesystem::remove_all(d2);
}

// A run stopped after its first update and resumed from the checkpoint equals the uninterrupted
// one: the checkpoint holds the SMAC copies' seeds, episodes and actions so far.
TEST(SmacTask, ResumedRunEqualsTheUninterruptedOne) {
  const TrainOptions o = smacOptions("3m", 3, {"run.checkpoint_every_updates=1"});
  const std::string base = "/tmp/fcmnet_test_smac_resume_" + std::to_string(::getpid());
  std::filesystem::remove_all(base);
  fcmnet::train::Trainer full(o, base + "/full", false);
  full.run();
  TrainOptions stop = o;
  stop.run.stop_at_update = 1;
  {
    fcmnet::train::Trainer first(stop, base + "/split", false);
    first.run();
    ASSERT_EQ(first.updates(), 1);
  }
  fcmnet::train::Trainer second(o, base + "/split", true);
  second.run();
  EXPECT_EQ(second.updates(), full.updates());
  ASSERT_EQ(second.actorParams().size(), full.actorParams().size());
  EXPECT_EQ(std::memcmp(second.actorParams().data(), full.actorParams().data(),
                        sizeof(float) * full.actorParams().size()),
            0);
  EXPECT_EQ(std::memcmp(second.criticParams().data(), full.criticParams().data(),
                        sizeof(float) * full.criticParams().size()),
            0);
  std::filesystem::remove_all(base);
}

// Sampled evaluation (EvalActions::kSampled, `fcmnet eval --actions sampled`): on 3m, where the
// start is fixed and greedy play repeats one trajectory, sampled episodes differ from one another,
// draw only available actions (the engine refuses others), and repeat exactly with the seed.
TEST(SmacTask, SampledEvaluationVariesWhereGreedyRepeatsItself) {
  const TrainOptions o = smacOptions("3m", 3);
  const std::string d = "/tmp/fcmnet_test_smac_" + std::to_string(::getpid()) + "_eval";
  std::filesystem::remove_all(d);
  fcmnet::train::Trainer tr(o, d, false);
  const fcmnet::ModelConfig cfg = fcmnet::train::modelConfigFrom(o);
  auto run = [&](fcmnet::train::EvalActions how, uint64_t seed) {
    auto task = makeTask(o, 16, seed, 0.1);
    return fcmnet::train::evaluateOn(cfg, tr.actorParams(), *task, seed, 1, how);
  };
  auto distinct = [](const std::vector<int>& v) {
    return std::set<int>(v.begin(), v.end()).size();
  };
  const auto greedy = run(fcmnet::train::EvalActions::kGreedy, 2000);
  const auto sampled = run(fcmnet::train::EvalActions::kSampled, 2000);
  EXPECT_EQ(distinct(greedy.lengths), 1u);
  EXPECT_GE(distinct(sampled.lengths), 3u);
  EXPECT_EQ(run(fcmnet::train::EvalActions::kSampled, 2000).lengths, sampled.lengths);
  EXPECT_EQ(run(fcmnet::train::EvalActions::kSampled, 2000).returns, sampled.returns);
  EXPECT_NE(run(fcmnet::train::EvalActions::kSampled, 77).returns, sampled.returns);
  std::filesystem::remove_all(d);
}
