// Authenticated training (fcmnet/bridge/training_auth.h): a chunk's tag binds every field, its
// run and its sequence number; the trainer's checks in their order (oversized and malformed
// shape before any tag, then another run's, a bad tag, then the values); a replay of a genuine
// chunk counted as replayed; the worker's rule for trainer statuses (a forged max_policy_lag 0
// status, a replay and another run's); the workers' weights tag; and without a key, everything
// passes as before.
#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "fcmnet/bridge/experience.h"
#include "fcmnet/bridge/training_auth.h"
#include "fcmnet/train/experience_aggregator.h"

using fcmnet::ExperienceChunk;
using fcmnet::RunIdentity;
using fcmnet::TeamKey;
using fcmnet::bridge::checkIncomingChunk;
using fcmnet::bridge::ChunkShape;
using fcmnet::bridge::TrainerStatusFilter;
using fcmnet::train::ChunkVerdict;

namespace {

ChunkShape shape() {
  ChunkShape s;
  s.steps = 3;
  s.update_arenas = 4;
  s.agents = 2;
  s.obs_dim = 5;
  s.state_dim = 6;
  s.hidden = 4;
  s.num_actions = 5;
  return s;
}

/// A valid chunk of `arenas` arenas of shape() (zeros, version 1).
ExperienceChunk chunk(int arenas = 2, uint64_t sequence = 0) {
  const ChunkShape s = shape();
  ExperienceChunk m;
  m.worker = "/worker_a";
  m.session = 11;
  m.sequence = sequence;
  m.policy_version = 1;
  m.steps = s.steps;
  m.arenas = arenas;
  m.agents = s.agents;
  m.obs_dim = s.obs_dim;
  m.state_dim = s.state_dim;
  m.hidden = s.hidden;
  const size_t te = size_t(s.steps) * arenas, ten = te * s.agents;
  m.observations.assign(ten * s.obs_dim, 0.5f);
  m.states.assign(ten * s.state_dim, 0.25f);
  m.actions.assign(ten, 1);
  m.teacher_actions.assign(ten, -1);
  m.log_probs.assign(ten, -1.0f);
  m.values.assign(ten, 0.0f);
  m.rewards.assign(ten, 0.1f);
  m.dones.assign(te, 0);
  m.timeouts.assign(te, 0);
  m.terminal_values.assign(ten, 0.0f);
  m.actor_h.assign(ten * s.hidden, 0.0f);
  m.actor_c = m.critic_h = m.critic_c = m.actor_h;
  m.keys.assign(te * 3, 1);
  m.last_values.assign(size_t(arenas) * s.agents, 0.0f);
  return m;
}

uint32_t bytesOf(const ExperienceChunk& m) {
  return ros::serialization::serializationLength(m);
}

ChunkVerdict check(const ExperienceChunk& m, const TeamKey* key, const RunIdentity& run) {
  std::string detail;
  return checkIncomingChunk(m, bytesOf(m), shape(), 1, key, run, &detail);
}

}  // namespace

TEST(TrainingAuth, ATaggedChunkPassesAndABadTagIsUnauthenticated) {
  const TeamKey key = fcmnet::randomTeamKey();
  const RunIdentity run = fcmnet::newRunIdentity("/");
  ExperienceChunk m = chunk();
  EXPECT_EQ(check(m, &key, run), ChunkVerdict::kUnauthenticated) << "untagged";
  fcmnet::bridge::tagExperienceChunk(key, run, m);
  EXPECT_EQ(m.run_nonce, run.nonce);
  ASSERT_EQ(check(m, &key, run), ChunkVerdict::kQueued);
  ExperienceChunk forged = m;
  forged.rewards[3] = 100.0f;  // a forger's high reward under the genuine tag
  EXPECT_EQ(check(forged, &key, run), ChunkVerdict::kUnauthenticated);
  forged = m;
  forged.teacher_actions[0] = 2;
  EXPECT_EQ(check(forged, &key, run), ChunkVerdict::kUnauthenticated);
  forged = m;
  forged.sequence = 99;  // hijacking the worker's sequence numbers
  EXPECT_EQ(check(forged, &key, run), ChunkVerdict::kUnauthenticated);
  forged = m;
  forged.mac.clear();
  EXPECT_EQ(check(forged, &key, run), ChunkVerdict::kUnauthenticated);
  ExperienceChunk other_key = chunk();
  fcmnet::bridge::tagExperienceChunk(fcmnet::randomTeamKey(), run, other_key);
  EXPECT_EQ(check(other_key, &key, run), ChunkVerdict::kUnauthenticated);
  // Without a key: no tag checked (as before authentication), a forged chunk passes.
  EXPECT_EQ(check(forged, nullptr, RunIdentity{}), ChunkVerdict::kQueued);
}

TEST(TrainingAuth, AChunkOfAnotherRunIsOutOfRun) {
  const TeamKey key = fcmnet::randomTeamKey();
  const RunIdentity run = fcmnet::newRunIdentity("/");
  const RunIdentity earlier = fcmnet::newRunIdentity("/");
  ExperienceChunk m = chunk();
  fcmnet::bridge::tagExperienceChunk(key, earlier, m);  // a recording of an earlier run
  EXPECT_EQ(check(m, &key, run), ChunkVerdict::kOtherRun);
  m.run_nonce = run.nonce;  // rewritten to this run: the tag breaks
  EXPECT_EQ(check(m, &key, run), ChunkVerdict::kUnauthenticated);
  ExperienceChunk team_b = chunk();
  fcmnet::bridge::tagExperienceChunk(key, RunIdentity{run.nonce, "/team_b"}, team_b);
  EXPECT_EQ(check(team_b, &key, run), ChunkVerdict::kUnauthenticated) << "another namespace";
}

TEST(TrainingAuth, SizesAreCheckedBeforeTheTag) {
  const TeamKey key = fcmnet::randomTeamKey();
  const RunIdentity run = fcmnet::newRunIdentity("/");
  ExperienceChunk big = chunk();
  big.observations.resize(fcmnet::bridge::maxChunkBytes(shape()) / 4 + 1);
  fcmnet::bridge::tagExperienceChunk(key, run, big);  // even genuinely tagged
  EXPECT_EQ(check(big, &key, run), ChunkVerdict::kOversized);
  EXPECT_EQ(check(big, nullptr, RunIdentity{}), ChunkVerdict::kOversized);
  EXPECT_LE(bytesOf(chunk(4)), fcmnet::bridge::maxChunkBytes(shape())) << "a full-size chunk fits";
  ExperienceChunk short_one = chunk();
  short_one.rewards.pop_back();  // untagged and malformed: malformed, no tag computed
  EXPECT_EQ(check(short_one, &key, run), ChunkVerdict::kMalformed);
  ExperienceChunk episodes = chunk();
  episodes.episode_lengths.assign(7, 1);  // 3 steps x 2 arenas end at most 6 episodes
  episodes.episode_success.assign(7, 0);
  EXPECT_EQ(check(episodes, nullptr, RunIdentity{}), ChunkVerdict::kMalformed);
  ExperienceChunk nan = chunk();
  nan.values[0] = std::numeric_limits<float>::quiet_NaN();
  fcmnet::bridge::tagExperienceChunk(key, run, nan);
  EXPECT_EQ(check(nan, &key, run), ChunkVerdict::kMalformed) << "values: after the tag";
}

TEST(TrainingAuth, AReplayedGenuineChunkIsCountedAsReplayed) {
  const TeamKey key = fcmnet::randomTeamKey();
  const RunIdentity run = fcmnet::newRunIdentity("/");
  fcmnet::train::AggregatorOptions o;
  o.update_arenas = 4;
  o.authenticated = true;
  fcmnet::train::ExperienceAggregator agg(o);
  agg.setPublishedVersion(1);
  for (uint64_t seq : {0, 1, 1, 0}) {
    ExperienceChunk m = chunk(2, seq);
    fcmnet::bridge::tagExperienceChunk(key, run, m);
    ASSERT_EQ(check(m, &key, run), ChunkVerdict::kQueued) << "the tag of a replay is genuine";
    agg.offer({m.worker, m.session, m.sequence, m.policy_version}, 2, nullptr, 0.0);
  }
  EXPECT_EQ(agg.queued(), 2u);
  EXPECT_EQ(agg.report(0).replayed, 2u);
}

TEST(TrainingAuth, WorkersIgnoreForgedReplayedAndUntaggedTrainerStatuses) {
  auto key = std::make_shared<const TeamKey>(fcmnet::randomTeamKey());
  const RunIdentity run = fcmnet::newRunIdentity("/");
  TrainerStatusFilter f(key, "/");
  fcmnet::TrainerStatus s;
  s.max_policy_lag = 2;
  s.sequence = 0;
  fcmnet::bridge::tagTrainerStatus(*key, run, s);
  EXPECT_EQ(f.offer(s), TrainerStatusFilter::Verdict::kAdopted);
  EXPECT_EQ(f.run().nonce, run.nonce);
  fcmnet::TrainerStatus stall = s;  // a forged "lag 0, learning your version" status
  stall.sequence = 1;
  stall.max_policy_lag = 0;
  stall.learning_version = 7;
  EXPECT_EQ(f.offer(stall), TrainerStatusFilter::Verdict::kIgnored) << "a forged status";
  stall.mac.clear();
  EXPECT_EQ(f.offer(stall), TrainerStatusFilter::Verdict::kIgnored) << "an untagged one";
  EXPECT_EQ(f.offer(s), TrainerStatusFilter::Verdict::kIgnored) << "a replay";
  fcmnet::TrainerStatus next = s;
  next.sequence = 1;
  fcmnet::bridge::tagTrainerStatus(*key, run, next);
  EXPECT_EQ(f.offer(next), TrainerStatusFilter::Verdict::kAccepted);
  fcmnet::TrainerStatus foreign = next;  // another team's trainer under the same key
  fcmnet::bridge::tagTrainerStatus(*key, RunIdentity{run.nonce + 1, "/team_b"}, foreign);
  EXPECT_EQ(f.offer(foreign), TrainerStatusFilter::Verdict::kIgnored);
  EXPECT_EQ(f.ignored(), 4u);
  // A restarted trainer (a new run) is adopted.
  const RunIdentity restarted = fcmnet::newRunIdentity("/");
  fcmnet::TrainerStatus fresh;
  fcmnet::bridge::tagTrainerStatus(*key, restarted, fresh);
  EXPECT_EQ(f.offer(fresh), TrainerStatusFilter::Verdict::kAdopted);
  // Without a key every status counts.
  TrainerStatusFilter open(nullptr, "/");
  EXPECT_EQ(open.offer(stall), TrainerStatusFilter::Verdict::kAccepted);
}

TEST(TrainingAuth, WorkerWeightsAndWorkerStatusTags) {
  const TeamKey key = fcmnet::randomTeamKey();
  const RunIdentity run = fcmnet::newRunIdentity("/");
  fcmnet::Weights w;
  w.version = 3;
  w.data = {1, 2, 3};
  w.train_options = "ppo: {}";
  w.success_radius_m = 0.2;
  w.critic = {0.5f, 1.5f};
  fcmnet::bridge::tagWorkerWeights(key, run, w);
  EXPECT_TRUE(fcmnet::bridge::verifyWorkerWeights(key, run, w));
  EXPECT_FALSE(fcmnet::bridge::verifyWorkerWeights(key, RunIdentity{}, w)) << "no run yet";
  EXPECT_FALSE(fcmnet::bridge::verifyWorkerWeights(key, fcmnet::newRunIdentity("/"), w));
  fcmnet::Weights bad = w;
  bad.critic[1] = 9.0f;  // the unsigned extras are covered by this tag
  EXPECT_FALSE(fcmnet::bridge::verifyWorkerWeights(key, run, bad));
  bad = w;
  bad.version = 4;
  EXPECT_FALSE(fcmnet::bridge::verifyWorkerWeights(key, run, bad));
  fcmnet::WorkerStatus ws;
  ws.worker = "/worker_a";
  ws.sequence = 5;
  fcmnet::bridge::tagWorkerStatus(key, run, ws);
  EXPECT_TRUE(fcmnet::bridge::verifyWorkerStatus(key, "/", ws));
  ws.chunks_sent = 1000;
  EXPECT_FALSE(fcmnet::bridge::verifyWorkerStatus(key, "/", ws));
}
