// Shared by the trainer's tests (test_train_trainer, test_train_learning, test_train_teachers):
// a temporary directory, a tiny run's options, a small team's 40-update run.
#pragma once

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
#include "test_util.h"

using fcmnet::train::Trainer;
using fcmnet::train::TrainOptions;

namespace trainer_test {
/// A fresh temporary path of this process (test_util.h), "trainer_<name>".
inline std::string tempDir(const std::string& name) {
  return fcmnet::test::freshTempPath("trainer_" + name);
}

inline TrainOptions tiny(std::vector<std::string> extra = {}) {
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
inline std::vector<fcmnet::train::UpdateStats> trainSmallTeam(
    const std::string& name, const std::vector<std::string>& extra) {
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
inline double lastFiveMean(const std::vector<fcmnet::train::UpdateStats>& log,
                           double fcmnet::train::UpdateStats::*stat) {
  double a = 0;
  for (size_t i = log.size() - 5; i < log.size(); ++i) a += log[i].*stat;
  return a / 5;
}
}  // namespace trainer_test

using namespace trainer_test;
