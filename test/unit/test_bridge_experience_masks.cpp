// Experience over ROS for a task with action masks (SMAC; run from the repository root:
// config/smac): a chunk carries the masks and alive flags, every inconsistent one is rejected
// with a message naming the problem, a path-finding chunk carries none (and a trainer of one task
// rejects the other's), the training tag covers them, and an update from a worker's SMAC chunk
// (through the message, the validation and the assembler) is bitwise the in-process trainer's.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "fcmnet/bridge/experience.h"
#include "fcmnet/bridge/training_auth.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/task.h"
#include "fcmnet/train/trainer.h"
#include "test_util.h"

using fcmnet::ExperienceChunk;
using fcmnet::bridge::ChunkId;
using fcmnet::bridge::ChunkShape;
using fcmnet::bridge::ExperienceAssembler;
using fcmnet::bridge::validateExperienceChunk;
using fcmnet::train::CollectInfo;
using fcmnet::train::RolloutCollector;
using fcmnet::train::RolloutStorage;
using fcmnet::train::Trainer;
using fcmnet::train::TrainOptions;

namespace {

TrainOptions smac(std::vector<std::string> extra = {}) {
  std::vector<std::string> o = {"task=smac",
                                "smac.map=3m",
                                "model.num_agents=3",
                                "model.hidden=8",
                                "model.actor_embed=8",
                                "model.critic_embed=8",
                                "ppo.teacher=none",
                                "ppo.teacher_coef=0",
                                "ppo.num_arenas=2",
                                "ppo.rollout_steps=40",
                                "ppo.epochs=2",
                                "ppo.minibatches=2",
                                "run.threads=1",
                                "run.eval_episodes=0",
                                "run.total_steps=1000",
                                "run.checkpoint_every_updates=100",
                                "run.plot_every_updates=1000",
                                "run.seed=5"};
  o.insert(o.end(), extra.begin(), extra.end());
  return fcmnet::train::loadTrainOptions("", o);
}

TrainOptions pathfinding() {
  return fcmnet::train::loadTrainOptions(
      "", {"model.num_agents=2", "model.hidden=8", "model.actor_embed=8", "model.critic_embed=8",
           "ppo.num_arenas=2", "ppo.rollout_steps=8", "run.threads=1", "run.seed=5"});
}

/// A chunk of all `opts.ppo.num_arenas` arenas collected with fresh weights, seeded as the
/// in-process trainer's own arenas (seed and key seed = run.seed).
ExperienceChunk collectChunk(const TrainOptions& opts, const Trainer& tr, RolloutCollector& col,
                             uint32_t version, uint64_t sequence) {
  RolloutStorage st(fcmnet::train::rolloutShapeFor(opts, opts.ppo.num_arenas));
  CollectInfo info;
  EXPECT_TRUE(col.collect(tr.actorParams(), tr.criticParams(), tr.valueNormalizer(), &st, &info));
  ExperienceChunk m;
  fcmnet::bridge::fillExperienceChunk(st, info, ChunkId{"w", 1, sequence, version}, m);
  return m;
}

ChunkShape shapeOf(const TrainOptions& opts) {
  const auto u = fcmnet::train::rolloutShapeFor(opts, opts.ppo.num_arenas);
  return ChunkShape::of(u, fcmnet::train::taskSizes(opts).num_actions);
}

bool bitwiseEqual(const fcmnet::Parameters<float>& a, const fcmnet::Parameters<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

/// The first row k (agent step) whose mask leaves some action out, and one such action.
std::pair<size_t, int> maskedOutAction(const ExperienceChunk& m) {
  const size_t A = m.num_actions;
  for (size_t k = 0; k < m.actions.size(); ++k)
    for (size_t j = 0; j < A; ++j)
      if (!m.avail_actions[k * A + j]) return {k, int(j)};
  return {0, -1};
}

}  // namespace

TEST(MaskedExperience, ChunkCarriesMasksAndEveryInconsistencyIsNamed) {
  const TrainOptions opts = smac();
  Trainer tr(opts, fcmnet::test::freshTempPath("experience_masks_valid"), false);
  RolloutCollector col(opts, 2, 1);
  col.reset(tr.successRadius(), 5, 5);
  const ExperienceChunk good = collectChunk(opts, tr, col, 1, 0);
  const ChunkShape shape = shapeOf(opts);
  const size_t ten = size_t(good.steps) * good.arenas * good.agents;
  ASSERT_EQ(good.num_actions, 9u);  // 3m: no-op, stop, 4 moves, 3 enemies
  ASSERT_EQ(good.avail_actions.size(), ten * 9);
  ASSERT_EQ(good.alive.size(), ten);
  EXPECT_EQ(validateExperienceChunk(good, shape, 1), "");
  ExperienceChunk longest = good;  // the largest chunk: the longest id, an episode end everywhere
  longest.worker.assign(fcmnet::bridge::kMaxWorkerIdBytes, 'w');
  longest.episode_lengths.assign(size_t(good.steps) * good.arenas, 1);
  longest.episode_success.assign(longest.episode_lengths.size(), 1);
  longest.mac.assign(32, 0);
  EXPECT_LE(ros::serialization::serializationLength(longest), fcmnet::bridge::maxChunkBytes(shape));
  const auto [row, off] = maskedOutAction(good);
  ASSERT_GE(off, 0) << "no action masked out in the sample";

  struct Case {
    const char* what;
    std::function<void(ExperienceChunk&)> corrupt;
    const char* expect;
  };
  const size_t r = row;
  const int a = off;
  const std::vector<Case> cases = {
      {"an action its mask does not allow", [&](ExperienceChunk& m) { m.actions[r] = a; },
       "not allowed by its mask"},
      {"a mask with no allowed action",
       [&](ExperienceChunk& m) { std::fill_n(m.avail_actions.begin() + r * 9, 9, 0); },
       "allows no action"},
      {"a mask value of 2", [&](ExperienceChunk& m) { m.avail_actions[r * 9 + a] = 2; },
       "avail_actions must be 0 or 1"},
      {"an alive flag of 2", [](ExperienceChunk& m) { m.alive[3] = 2; }, "alive flags must be 0"},
      {"a short mask array", [](ExperienceChunk& m) { m.avail_actions.pop_back(); },
       "avail_actions has"},
      {"no masks", [](ExperienceChunk& m) { m.avail_actions.clear(); }, "avail_actions has"},
      {"a short alive array", [](ExperienceChunk& m) { m.alive.pop_back(); }, "alive has"},
      {"another action count", [](ExperienceChunk& m) { m.num_actions = 8; },
       "masks over 9 actions"},
      {"no action count", [](ExperienceChunk& m) { m.num_actions = 0; }, "masks over 9 actions"},
  };
  for (const Case& c : cases) {
    ExperienceChunk m = good;
    c.corrupt(m);
    const std::string err = validateExperienceChunk(m, shape, 1);
    EXPECT_NE(err.find(c.expect), std::string::npos) << c.what << ": '" << err << "'";
  }
  // Empty alive flags: every agent alive, accepted; the assembler fills ones.
  ExperienceChunk all_alive = good;
  all_alive.alive.clear();
  EXPECT_EQ(validateExperienceChunk(all_alive, shape, 1), "");
  ExperienceAssembler as(tr.rolloutShape());
  as.add(all_alive);
  for (uint8_t f : as.storage().active) ASSERT_EQ(f, 1);
  // A path-finding trainer rejects the SMAC chunk's masks (whatever its other sizes).
  ChunkShape pf = shape;
  pf.masked_actions = 0;
  EXPECT_NE(validateExperienceChunk(good, pf, 1).find("has no action masks"), std::string::npos);
}

TEST(MaskedExperience, PathfindingChunksCarryNoMasks) {
  const TrainOptions opts = pathfinding();
  Trainer tr(opts, fcmnet::test::freshTempPath("experience_masks_pathfinding"), false);
  RolloutCollector col(opts, 2, 1);
  col.reset(tr.successRadius(), 5, 5);
  const ExperienceChunk m = collectChunk(opts, tr, col, 1, 0);
  EXPECT_EQ(m.num_actions, 0u);
  EXPECT_TRUE(m.avail_actions.empty());
  EXPECT_TRUE(m.alive.empty());
  const ChunkShape shape = shapeOf(opts);
  EXPECT_EQ(validateExperienceChunk(m, shape, 1), "");
  ExperienceChunk alive = m;
  alive.alive.assign(m.actions.size(), 1);
  EXPECT_NE(validateExperienceChunk(alive, shape, 1).find("a task without masks has none"),
            std::string::npos);
  ExperienceChunk count = m;
  count.num_actions = 5;
  EXPECT_NE(validateExperienceChunk(count, shape, 1).find("has no action masks"),
            std::string::npos);
}

TEST(MaskedExperience, TheTrainingTagCoversMasksAndAliveFlags) {
  const TrainOptions opts = smac();
  Trainer tr(opts, fcmnet::test::freshTempPath("experience_masks_tag"), false);
  RolloutCollector col(opts, 2, 1);
  col.reset(tr.successRadius(), 5, 5);
  ExperienceChunk m = collectChunk(opts, tr, col, 1, 0);
  const fcmnet::TeamKey key = fcmnet::randomTeamKey();
  const fcmnet::RunIdentity run = fcmnet::newRunIdentity("/");
  fcmnet::bridge::tagExperienceChunk(key, run, m);
  EXPECT_TRUE(fcmnet::bridge::verifyExperienceChunk(key, run, m));
  const std::vector<std::function<void(ExperienceChunk&)>> edits = {
      [](ExperienceChunk& c) { c.avail_actions[5] ^= 1; },
      [](ExperienceChunk& c) { c.alive[2] ^= 1; },
      [](ExperienceChunk& c) { c.alive.clear(); },
      [](ExperienceChunk& c) { c.num_actions = 8; },
  };
  for (size_t k = 0; k < edits.size(); ++k) {
    ExperienceChunk c = m;
    edits[k](c);
    EXPECT_FALSE(fcmnet::bridge::verifyExperienceChunk(key, run, c)) << "edit " << k;
  }
}

// Trainer A trains SMAC in process; a "worker" collector of all its arenas, seeded as A's are,
// acts with B's weights; its chunks go through the message, the validation and the assembler into
// Trainer B. After each of 3 updates A and B hold bitwise the same parameters. The same chunks with
// one mask widened (an action made available that was not) train C to other parameters: the
// masks reach the update.
TEST(MaskedExperience, SameUpdateAsTheInProcessTrainer) {
  const TrainOptions opts = smac();
  Trainer a(opts, fcmnet::test::freshTempPath("experience_masks_in_process"), false);
  Trainer b(opts, fcmnet::test::freshTempPath("experience_masks_aggregate"), false);
  Trainer c(opts, fcmnet::test::freshTempPath("experience_masks_widened"), false);
  const uint64_t seed = uint64_t(opts.run.seed);
  RolloutCollector w(opts, opts.ppo.num_arenas, 1);
  w.reset(b.successRadius(), seed, seed);
  const ChunkShape shape = shapeOf(opts);
  for (int update = 0; update < 3; ++update) {
    const uint32_t version = uint32_t(update + 1);
    const ExperienceChunk m = collectChunk(opts, b, w, version, uint64_t(update));
    ASSERT_EQ(validateExperienceChunk(m, shape, version), "");
    ExperienceAssembler as(b.rolloutShape());
    as.add(m);
    ASSERT_TRUE(as.full());
    ExperienceChunk widened = m;
    const auto [row, off] = maskedOutAction(m);
    ASSERT_GE(off, 0);
    widened.avail_actions[row * m.num_actions + off] = 1;
    ExperienceAssembler asc(c.rolloutShape());
    asc.add(widened);

    ASSERT_TRUE(a.step());
    ASSERT_TRUE(b.stepWith(as.storage(), as.info()));
    ASSERT_TRUE(c.stepWith(asc.storage(), asc.info()));
    EXPECT_EQ(a.lastRollout().avail, b.lastRollout().avail) << "update " << update;
    EXPECT_EQ(a.lastRollout().active, b.lastRollout().active) << "update " << update;
    ASSERT_TRUE(bitwiseEqual(a.actorParams(), b.actorParams())) << "update " << update;
    ASSERT_TRUE(bitwiseEqual(a.criticParams(), b.criticParams())) << "update " << update;
    EXPECT_FALSE(bitwiseEqual(b.actorParams(), c.actorParams())) << "update " << update;
    EXPECT_LT(b.lastStats().first_ratio_deviation, 1e-5);
  }
  EXPECT_EQ(a.envSteps(), b.envSteps());
}
