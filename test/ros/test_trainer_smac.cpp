// rostest node for SMAC over ROS: trainer_node in aggregate mode and one rollout_worker (its ~envs
// the trainer's ppo.num_arenas, its ~seed the run's seed, ~max_policy_lag 0: lockstep) on a
// task-smac config (test/ros/trainer_smac_tiny.yaml).
//
// - The worker's chunks carry the task's action masks and alive flags (num_actions = A, sizes
//   [T][E][n][A] and [T][E][n]; some actions masked out, every action taken allowed).
// - The trainer uses every update's one chunk and rejects none.
// - Every weights version the trainer publishes is byte for byte that of an in-process
//   fcmnet::train::Trainer (what `fcmnet train --config` runs) after as many updates, with the
//   same options: aggregate training over ROS is the in-process training.
//
// Private parameters: ~config, ~set (the trainer's), ~timeout_s (bound on every wait, wall time).
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <unistd.h>

#include <filesystem>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "fcmnet/ExperienceChunk.h"
#include "fcmnet/TrainerStatus.h"
#include "fcmnet/Weights.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/bridge/trainer_node.h"
#include "fcmnet/train/task.h"
#include "fcmnet/train/trainer.h"

#include "ros_test_util.h"

namespace {

using fcmnet::test::waitFor;

struct Recorder {
  explicit Recorder(ros::NodeHandle nh) {
    ros::NodeHandle p("~");
    fcmnet::bridge::ParamReader params(p);
    config = params.requiredStr("config");
    sets = params.strList("set");
    timeout_s = params.real("timeout_s", 60.0, 1.0, 600.0);
    params.finish();
    subs.push_back(nh.subscribe("fcmnet/trainer_status", 100, &Recorder::onStatus, this));
    subs.push_back(nh.subscribe("fcmnet/experience", 100, &Recorder::onChunk, this));
    // Last: the trainer waits for this second weights subscriber (after the worker) to start.
    subs.push_back(nh.subscribe("fcmnet/weights", 100, &Recorder::onWeights, this));
  }
  void onWeights(const fcmnet::Weights::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    weights[m->version] = std::string(m->data.begin(), m->data.end());
  }
  void onStatus(const fcmnet::TrainerStatus::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    last_status = m;
  }
  void onChunk(const fcmnet::ExperienceChunk::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    if (!chunk) chunk = m;
  }

  std::string config;
  std::vector<std::string> sets;
  double timeout_s = 60;
  std::mutex mutex;
  std::map<uint32_t, std::string> weights;  // version -> weight-file bytes
  fcmnet::TrainerStatus::ConstPtr last_status;
  fcmnet::ExperienceChunk::ConstPtr chunk;
  std::vector<ros::Subscriber> subs;
};

Recorder* g_rec = nullptr;

bool finished(Recorder& r) {
  std::lock_guard<std::mutex> lock(r.mutex);
  return r.last_status && r.last_status->state == fcmnet::TrainerStatus::FINISHED &&
         r.weights.count(r.last_status->weights_version) > 0;
}

TEST(TrainerSmac, ChunksCarryMasksAndAliveFlags) {
  Recorder& r = *g_rec;
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex);
        return r.chunk != nullptr;
      },
      r.timeout_s))
      << "no chunk on fcmnet/experience";
  const fcmnet::train::TrainOptions opts = fcmnet::train::loadTrainOptions(r.config, r.sets);
  const fcmnet::train::TaskSizes ts = fcmnet::train::taskSizes(opts);
  ASSERT_TRUE(ts.masks) << "the test's config is not a task with masks";
  std::lock_guard<std::mutex> lock(r.mutex);
  const fcmnet::ExperienceChunk& c = *r.chunk;
  const size_t ten = size_t(c.steps) * c.arenas * c.agents;
  ASSERT_EQ(c.num_actions, uint32_t(ts.num_actions));
  ASSERT_EQ(c.agents, uint32_t(ts.agents));
  ASSERT_EQ(c.avail_actions.size(), ten * c.num_actions);
  ASSERT_EQ(c.alive.size(), ten);
  size_t masked_out = 0;
  for (size_t k = 0; k < ten; ++k) {
    const uint8_t* av = c.avail_actions.data() + k * c.num_actions;
    for (uint32_t a = 0; a < c.num_actions; ++a) masked_out += av[a] == 0;
    ASSERT_EQ(av[c.actions[k]], 1) << "action " << c.actions[k] << " at " << k << " not allowed";
  }
  EXPECT_GT(masked_out, 0u) << "no action masked out: the masks are not the task's";
}

TEST(TrainerSmac, SameWeightsAsAnInProcessTrainer) {
  Recorder& r = *g_rec;
  ASSERT_TRUE(waitFor([&] { return finished(r); }, r.timeout_s)) << "the trainer did not finish";
  std::map<uint32_t, std::string> node;
  fcmnet::TrainerStatus::ConstPtr st;
  {
    std::lock_guard<std::mutex> lock(r.mutex);
    node = r.weights;
    st = r.last_status;
  }
  EXPECT_EQ(st->chunks_used, st->updates) << "lockstep: one chunk per update";
  EXPECT_EQ(st->chunks_malformed + st->chunks_oversized, 0u) << "the worker's chunks rejected";
  const std::string dir =
      ::testing::TempDir() + "fcmnet_trainer_smac_" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);
  fcmnet::train::Trainer tr(fcmnet::train::loadTrainOptions(r.config, r.sets), dir, false);
  int compared = 0;
  for (;;) {
    const uint32_t version = static_cast<uint32_t>(tr.updates() + 1);
    const auto it = node.find(version);
    if (it != node.end()) {
      EXPECT_TRUE(it->second == fcmnet::bridge::trainerWeightsBytes(tr, version, nullptr))
          << "weights version " << version << " differs from the in-process trainer's";
      ++compared;
    }
    if (!tr.step()) break;
  }
  EXPECT_EQ(uint64_t(tr.updates()), st->updates);
  EXPECT_GE(tr.updates(), 2);
  EXPECT_GE(compared, 2);
  EXPECT_TRUE(node.count(uint32_t(tr.updates() + 1))) << "the final version was not received";
  std::filesystem::remove_all(dir);
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_trainer_smac");
  ros::NodeHandle nh;
  Recorder rec(nh);
  g_rec = &rec;
  ros::AsyncSpinner spinner(2);
  spinner.start();
  const int result = RUN_ALL_TESTS();
  spinner.stop();
  g_rec = nullptr;
  return result;
}
