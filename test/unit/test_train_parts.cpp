// The trainer's parts on their own: the training-episode window, the success-radius curriculum,
// the trainer state's checkpoint round trip and the run directory's files. (The loop they make
// up is tested in test_train_trainer.cpp.)
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>

#include "fcmnet/core/io.h"
#include "fcmnet/train/curriculum.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/run_config.h"
#include "fcmnet/train/trainer_state.h"
#include "test_util.h"

using namespace fcmnet::train;

namespace {

TrainOptions smallRun() {
  TrainOptions o;
  o.model.num_agents = 2;
  o.model.hidden = 8;
  o.model.actor_embed = 8;
  o.model.critic_embed = 8;
  o.ppo.num_arenas = 2;
  o.ppo.rollout_steps = 4;
  o.run.seed = 3;
  return o;
}

}  // namespace

TEST(RecentEpisodes, KeepsTheLastEpisodesAndCountsThemAll) {
  RecentEpisodes r(3);
  EXPECT_TRUE(r.empty());
  EXPECT_TRUE(std::isnan(r.meanLength()));
  EXPECT_TRUE(std::isnan(r.successRate()));
  // Worked by hand: the window keeps (30, no), (40, yes), (50, yes) of the five.
  r.record(10, true);
  r.record(20, true);
  r.record(30, false);
  r.record(40, true);
  r.record(50, true);
  EXPECT_EQ(r.total(), 5);
  EXPECT_DOUBLE_EQ(r.meanLength(), 40.0);
  EXPECT_DOUBLE_EQ(r.successRate(), 2.0 / 3.0);

  RecentEpisodes back(3);
  back.restore(r.saveWindow(), r.total());
  EXPECT_EQ(back.total(), 5);
  EXPECT_DOUBLE_EQ(back.meanLength(), 40.0);
  EXPECT_DOUBLE_EQ(back.successRate(), 2.0 / 3.0);
  EXPECT_THROW(back.restore(std::string(7, '\0'), 1), std::invalid_argument);
}

TEST(Curriculum, ShrinksWhenTheWindowSucceedsOftenEnough) {
  CurriculumSection c;
  c.enabled = true;
  c.start_radius_m = 0.5;
  c.shrink_factor = 0.5;
  c.success_threshold = 0.5;
  c.window_episodes = 4;
  Curriculum cur(c, 0.1);
  EXPECT_DOUBLE_EQ(cur.radius(), 0.5);
  // Too few episodes in the window: no promotion, whatever they were.
  for (int i = 0; i < 3; ++i) cur.record(true);
  EXPECT_FALSE(cur.maybeShrink());
  // A full window with 2 of 4 solved (the threshold): 0.5 -> 0.25, and the window starts afresh.
  cur.record(false);
  cur.record(false);  // window now: true, true, false, false
  EXPECT_TRUE(cur.maybeShrink());
  EXPECT_DOUBLE_EQ(cur.radius(), 0.25);
  EXPECT_FALSE(cur.maybeShrink());
  // 1 of 4: stays.
  for (bool s : {true, false, false, false}) cur.record(s);
  EXPECT_FALSE(cur.maybeShrink());
  // Two more promotions: 0.125, then the floor 0.1 (not 0.0625), then never again.
  for (int i = 0; i < 4; ++i) cur.record(true);
  EXPECT_TRUE(cur.maybeShrink());
  EXPECT_DOUBLE_EQ(cur.radius(), 0.125);
  for (int i = 0; i < 4; ++i) cur.record(true);
  EXPECT_TRUE(cur.maybeShrink());
  EXPECT_DOUBLE_EQ(cur.radius(), 0.1);
  for (int i = 0; i < 4; ++i) cur.record(true);
  EXPECT_FALSE(cur.maybeShrink());
}

TEST(Curriculum, OffKeepsTheArenasRadiusAndRestoresItsWindow) {
  CurriculumSection c;
  c.enabled = false;
  c.window_episodes = 2;
  Curriculum off(c, 0.1);
  EXPECT_DOUBLE_EQ(off.radius(), 0.1);
  off.record(true);
  off.record(true);
  EXPECT_FALSE(off.maybeShrink());

  c.enabled = true;
  c.start_radius_m = 0.4;
  c.shrink_factor = 0.5;
  c.success_threshold = 1.0;
  Curriculum on(c, 0.1);
  on.record(true);
  Curriculum back(c, 0.1);
  back.restore(0.3, on.saveWindow());
  EXPECT_DOUBLE_EQ(back.radius(), 0.3);
  back.record(true);  // the restored window's one episode and this one: a full window
  EXPECT_TRUE(back.maybeShrink());
  EXPECT_DOUBLE_EQ(back.radius(), 0.15);
}

TEST(TrainerState, CheckpointRoundTripRestoresEveryField) {
  const TrainOptions o = smallRun();
  const auto aspec = trainingActorSpec(o), cspec = trainingCriticSpec(o);
  TrainerState s(o, aspec, cspec);
  // Move every field away from a fresh state's.
  for (size_t i = 0; i < s.actor.params.size(); ++i) s.actor.params.data()[i] += 0.5f;
  for (size_t i = 0; i < s.critic.params.size(); ++i) s.critic.params.data()[i] -= 0.25f;
  s.goal_probe.params[1] = 2.0f;
  s.rng.next();
  const float ret[4] = {1, 2, 3, 40};
  s.vnorm.update(ret, 4);
  s.guard.record(false);
  s.recent.record(17, true);
  s.recent.record(1024, false);
  s.curriculum.record(true);
  s.update = 7;
  s.env_steps = 56;
  s.last_eval_steps = 48;
  s.last_eval_length = 33.5;
  const Checkpoint c = checkpointOf(o, s, 12.5, "arena bytes");

  TrainerState r(o, aspec, cspec);
  EXPECT_EQ(restoreState(Checkpoint::parse(c.serialize(), "mem"), o, r), "arena bytes");
  for (size_t i = 0; i < s.actor.params.size(); ++i)
    ASSERT_EQ(r.actor.params.data()[i], s.actor.params.data()[i]) << i;
  for (size_t i = 0; i < s.critic.params.size(); ++i)
    ASSERT_EQ(r.critic.params.data()[i], s.critic.params.data()[i]) << i;
  EXPECT_EQ(r.goal_probe.params, s.goal_probe.params);
  EXPECT_EQ(r.rng.next(), s.rng.next());
  EXPECT_EQ(r.vnorm.saveState(), s.vnorm.saveState());
  EXPECT_EQ(r.guard.consecutive(), 1);
  EXPECT_EQ(r.recent.total(), 2);
  EXPECT_DOUBLE_EQ(r.recent.meanLength(), (17 + 1024) / 2.0);
  EXPECT_EQ(r.curriculum.saveWindow(), s.curriculum.saveWindow());
  EXPECT_DOUBLE_EQ(r.curriculum.radius(), s.curriculum.radius());
  EXPECT_EQ(r.update, 7);
  EXPECT_EQ(r.env_steps, 56);
  EXPECT_EQ(r.last_eval_steps, 48);
  EXPECT_DOUBLE_EQ(r.last_eval_length, 33.5);
  EXPECT_DOUBLE_EQ(r.wall_offset_s, 12.5);
}

TEST(TrainerState, RestoreRefusesAnotherModelAndBadBlobs) {
  const TrainOptions o = smallRun();
  TrainerState s(o, trainingActorSpec(o), trainingCriticSpec(o));
  const Checkpoint c = checkpointOf(o, s, 0, "");

  TrainOptions other = o;
  other.model.hidden = 16;
  TrainerState t(other, trainingActorSpec(other), trainingCriticSpec(other));
  try {
    restoreState(c, other, t);
    FAIL() << "a checkpoint of another model was restored";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("differs from the configured one"), std::string::npos)
        << e.what();
  }
  Checkpoint bad = c;
  bad.put("recent_episodes", std::string(5, '\0'));
  TrainerState u(o, trainingActorSpec(o), trainingCriticSpec(o));
  EXPECT_THROW(restoreState(bad, o, u), CheckpointError);
  Checkpoint short_actor = c;
  short_actor.put("actor_params", std::string(8, '\0'));
  EXPECT_THROW(restoreState(short_actor, o, u), CheckpointError);
}

TEST(RunDirectory, RemovesTemporariesOfDeadWritersAndWritesItsFiles) {
  const std::string d = fcmnet::test::freshTempPath("parts_rundir");
  std::filesystem::create_directories(d + "/checkpoints");
  std::filesystem::create_directories(d + "/snapshots");
  // pid 999999999 is no process: its temporaries are stale.
  for (const std::string f :
       {"/weights.safetensors.tmp.999999999", "/snapshots/update_000001.safetensors.tmp.999999999",
        "/checkpoints/ckpt_000001.bin.tmp.999999999"})
    fcmnet::writeFileAtomic(d + f, std::string("partial"));
  std::ostringstream log;
  RunDirectory dir(d, 2, &log);
  for (const std::string f :
       {"/weights.safetensors.tmp.999999999", "/snapshots/update_000001.safetensors.tmp.999999999",
        "/checkpoints/ckpt_000001.bin.tmp.999999999"}) {
    EXPECT_FALSE(std::filesystem::exists(d + f)) << f;
    EXPECT_NE(log.str().find(f.substr(f.rfind('/') + 1)), std::string::npos) << log.str();
  }
  EXPECT_FALSE(dir.hasCheckpoints());
  const TrainOptions o = smallRun();
  TrainerState s(o, trainingActorSpec(o), trainingCriticSpec(o));
  for (int64_t u = 1; u <= 3; ++u) {
    s.update = u;
    dir.saveCheckpoint(checkpointOf(o, s, 0, ""), u);
  }
  EXPECT_TRUE(dir.hasCheckpoints());
  const auto loaded = dir.loadLatest(&log);
  ASSERT_TRUE(loaded.has_value());
  EXPECT_EQ(loaded->update, 3);
  EXPECT_FALSE(std::filesystem::exists(d + "/checkpoints/ckpt_000001.bin"));  // keeps 2
  dir.writeOptions(o);
  EXPECT_TRUE(std::filesystem::exists(d + "/options.yaml"));
  EXPECT_EQ(dir.writeSnapshot(fcmnet::train::modelConfigFrom(o), s.actor.params, 12),
            d + "/snapshots/update_000012.safetensors");
  EXPECT_TRUE(std::filesystem::exists(d + "/snapshots/update_000012.safetensors"));
  std::filesystem::remove_all(d);
}
