// rostest node for trainer_node in aggregate mode with two rollout_worker nodes (worker_a,
// worker_b; 2 arenas each, the trainer's updates have 4):
//
// - The trainer publishes weights versions 1, 2, ... in order; every update used exactly two
//   chunks (4 arenas) and only chunks of the version it trained from (status update_min_version
//   = update_max_version = weights_version - 1).
// - Each worker receives the versions published while it runs (worker_status: >= 90 % of them,
//   the rest superseded in its subscriber queue under overload) and follows them.
// - worker_b is killed (SIGKILL) mid-run: training goes on with worker_a alone (updates made of
//   worker_a's chunks only); roslaunch respawns it, and the new process (a new session) receives
//   the newest weights and sends chunks that train updates again.
// The run is long (its total_steps is never reached): the phases are driven by events, not by
// time, so the test does not depend on the machine's speed; rostest stops the trainer at the end.
// - Chunks this test injects are rejected and counted in the right counter: a replay of one of
//   worker_a's chunks (duplicate, or out of order if the trainer never got the original), a
//   chunk with NaN and one of an unknown version (malformed), and a forged worker's chunks 5, 5
//   (duplicate) and 3 (out of order).
//
// Private parameters: ~timeout_s (bound on every wait, wall time), ~kill_at_version.
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <signal.h>

#include <algorithm>
#include <limits>
#include <map>
#include <mutex>
#include <set>
#include <vector>

#include "fcmnet/ExperienceChunk.h"
#include "fcmnet/TrainerStatus.h"
#include "fcmnet/Weights.h"
#include "fcmnet/WorkerStatus.h"
#include "fcmnet/bridge/params.h"

#include "ros_test_util.h"

namespace {

using fcmnet::test::nodePid;
using fcmnet::test::waitFor;

struct Recorder {
  explicit Recorder(ros::NodeHandle nh) {
    ros::NodeHandle p("~");
    fcmnet::bridge::ParamReader params(p);
    timeout_s = params.real("timeout_s", 60.0, 1.0, 600.0);
    kill_at_version = static_cast<uint32_t>(params.integer("kill_at_version", 6, 4, 1000));
    scenario = params.str("scenario", "kill", {"kill", "local"});
    params.finish();
    subs.push_back(nh.subscribe("fcmnet/trainer_status", 1000, &Recorder::onStatus, this));
    subs.push_back(nh.subscribe("fcmnet/worker_status", 1000, &Recorder::onWorker, this));
    subs.push_back(nh.subscribe("fcmnet/experience", 100, &Recorder::onChunk, this));
    // Last: the trainer waits for this third weights subscriber before it starts.
    subs.push_back(nh.subscribe("fcmnet/weights", 100, &Recorder::onWeights, this));
    inject = nh.advertise<fcmnet::ExperienceChunk>("fcmnet/experience", 10);
  }

  void onWeights(const fcmnet::Weights::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    versions.push_back(m->version);
    version_time[m->version] = ros::WallTime::now().toSec();
  }
  void onStatus(const fcmnet::TrainerStatus::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    statuses.push_back(m);
  }
  void onWorker(const fcmnet::WorkerStatus::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    auto& s = sessions[{m->worker, m->session}];
    if (m->policy_version > 0) s.installed.insert(m->policy_version);
    if (m->received_version > 0) s.received.insert(m->received_version);
    s.chunks_sent = std::max(s.chunks_sent, m->chunks_sent);
    s.last = m;
  }
  void onChunk(const ros::MessageEvent<const fcmnet::ExperienceChunk>& ev) {
    std::lock_guard<std::mutex> lock(mutex);
    if (ev.getPublisherName() == "/worker_a" && !sample_a) sample_a = ev.getConstMessage();
  }
  uint32_t newestVersion() {
    std::lock_guard<std::mutex> lock(mutex);
    return versions.empty() ? 0 : versions.back();
  }
  fcmnet::TrainerStatus::ConstPtr lastStatus() {
    std::lock_guard<std::mutex> lock(mutex);
    return statuses.empty() ? nullptr : statuses.back();
  }

  struct Session {
    std::set<uint32_t> installed, received;
    uint64_t chunks_sent = 0;
    fcmnet::WorkerStatus::ConstPtr last;
  };

  double timeout_s = 60;
  uint32_t kill_at_version = 6;
  std::string scenario = "kill";
  std::mutex mutex;
  std::vector<uint32_t> versions;
  std::map<uint32_t, double> version_time;  // arrival here [s, wall]
  std::vector<fcmnet::TrainerStatus::ConstPtr> statuses;
  std::map<std::pair<std::string, uint64_t>, Session> sessions;
  fcmnet::ExperienceChunk::ConstPtr sample_a;
  std::vector<ros::Subscriber> subs;
  ros::Publisher inject;
};

Recorder* g_rec = nullptr;

TEST(TrainerWorkers, TrainsFromWorkersSurvivesAKilledWorkerAndRejectsBadChunks) {
  Recorder& r = *g_rec;
  if (r.scenario != "kill") GTEST_SKIP() << "scenario " << r.scenario;
  // Phase 1: both workers contribute; inject the bad chunks once a real one is at hand and the
  // run is past version 3 (so that the forged version-1 chunks are stale, never used).
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex);
        // Two subscribers: this test's own (intraprocess) and the trainer.
        return r.sample_a != nullptr && r.inject.getNumSubscribers() >= 2 && !r.versions.empty() &&
               r.versions.back() >= 3;
      },
      r.timeout_s))
      << "no chunk from worker_a, no version 3, or the trainer does not subscribe to "
         "fcmnet/experience";
  fcmnet::ExperienceChunk sample;
  {
    std::lock_guard<std::mutex> lock(r.mutex);
    sample = *r.sample_a;
  }
  // A replay: same worker, session and sequence. A duplicate if the trainer got the original;
  // out of order if its subscriber queue dropped it (workers flood chunks of version 1 while the
  // trainer waits for its subscribers).
  r.inject.publish(sample);
  fcmnet::ExperienceChunk nan = sample;
  nan.worker = "/nan_worker";
  nan.values[0] = std::numeric_limits<float>::quiet_NaN();
  r.inject.publish(nan);
  fcmnet::ExperienceChunk unknown = sample;
  unknown.worker = "/future_worker";
  unknown.policy_version = 100000;
  r.inject.publish(unknown);
  fcmnet::ExperienceChunk forged = sample;
  forged.worker = "/forged";
  forged.session = 77;
  forged.policy_version = 1;
  forged.sequence = 5;
  r.inject.publish(forged);
  r.inject.publish(forged);  // the same again: a duplicate
  forged.sequence = 3;
  r.inject.publish(forged);  // lower than 5, never seen: out of order

  // Phase 2: kill worker_b once the run is under way (and has run a while: the version checks
  // below leave 0.5 s for delivery); training goes on with worker_a alone.
  ASSERT_TRUE(waitFor([&] { return r.newestVersion() >= r.kill_at_version; }, r.timeout_s))
      << "the trainer did not reach version " << r.kill_at_version;
  ros::WallDuration(1.0).sleep();
  const int pid = nodePid("/worker_b");
  ASSERT_GT(pid, 0) << "cannot find the pid of /worker_b";
  uint64_t b_session = 0;
  {
    std::lock_guard<std::mutex> lock(r.mutex);
    for (const auto& [key, s] : r.sessions)
      if (key.first == "/worker_b") b_session = key.second;
  }
  ASSERT_NE(b_session, 0u) << "no status from worker_b before the kill";
  ASSERT_EQ(::kill(pid, SIGKILL), 0);
  const double t_kill = ros::WallTime::now().toSec();
  const uint32_t v_kill = r.newestVersion();
  ASSERT_TRUE(waitFor([&] { return r.newestVersion() >= v_kill + 3; }, r.timeout_s))
      << "training stalled after worker_b was killed (version " << r.newestVersion() << ")";

  // Phase 3: the respawned worker_b (a new session) rejoins: its chunks train updates again
  // (no chunk of the old session can train an update that makes version v_kill + 3 or later).
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(r.mutex);
        for (const auto& st : r.statuses)
          if (st->weights_version >= v_kill + 3 &&
              std::count(st->update_workers.begin(), st->update_workers.end(), "/worker_b"))
            return true;
        return false;
      },
      r.timeout_s))
      << "the respawned worker_b's chunks were not used";
  const uint32_t v_rejoin = r.newestVersion();
  ASSERT_TRUE(waitFor([&] { return r.newestVersion() >= v_rejoin + 3; }, r.timeout_s));
  ros::WallDuration(1.0).sleep();
  // On a loaded machine the trainer's callback may lag behind the chunk stream: give the injected
  // chunks time to be processed (a lost one fails below, with all counters printed).
  waitFor(
      [&] {
        const auto st = r.lastStatus();
        return st && st->chunks_malformed >= 2 &&
               st->chunks_duplicate + st->chunks_out_of_order >= 3;
      },
      r.timeout_s);

  std::lock_guard<std::mutex> lock(r.mutex);
  const double t_snap = ros::WallTime::now().toSec();
  const auto& last = r.statuses.back();
  EXPECT_EQ(last->mode, "aggregate");
  EXPECT_EQ(last->state, fcmnet::TrainerStatus::RUNNING);

  // Versions: 1, 2, 3, ... in order, each once.
  ASSERT_FALSE(r.versions.empty());
  // (The trainer starts once this test subscribes; version 2 can then race with the delivery of
  // the latched version 1.)
  EXPECT_LE(r.versions.front(), 2u);
  // In order, each once; consecutive unless this test was starved for 4 versions (the trainer's
  // publisher then drops the oldest for this subscriber: the newest is what counts).
  int gaps = 0;
  for (size_t k = 1; k < r.versions.size(); ++k) {
    EXPECT_GT(r.versions[k], r.versions[k - 1]) << "weights versions out of order at " << k;
    gaps += r.versions[k] != r.versions[k - 1] + 1;
  }
  EXPECT_LE(gaps, int(r.versions.size()) / 10) << "this test missed many versions";

  // Every update: two chunks (2 + 2 arenas) of exactly the version it trained from.
  int checked = 0, a_alone = 0;
  for (const auto& st : r.statuses) {
    if (st->learning_version != 0) {
      // Published when an update's chunks are complete, before it learns (workers pause).
      EXPECT_EQ(st->learning_version, st->weights_version) << "update " << st->updates + 1;
      EXPECT_EQ(st->update_min_version, st->weights_version) << "update " << st->updates + 1;
      EXPECT_EQ(st->update_max_version, st->weights_version) << "update " << st->updates + 1;
      EXPECT_EQ(st->chunks_used, 2 * (st->updates + 1)) << "update " << st->updates + 1;
      continue;
    }
    if (st->updates == 0) continue;
    EXPECT_EQ(st->update_min_version, st->weights_version - 1) << "update " << st->updates;
    EXPECT_EQ(st->update_max_version, st->weights_version - 1) << "update " << st->updates;
    EXPECT_EQ(st->chunks_used, 2 * st->updates) << "update " << st->updates;
    if (st->weights_version >= v_kill + 2 && st->update_workers.size() == 1 &&
        st->update_workers[0] == "/worker_a")
      ++a_alone;
    ++checked;
  }
  EXPECT_GE(checked, int(last->updates) - 1) << "too few trainer statuses recorded";
  EXPECT_GE(a_alone, 1) << "no update from worker_a alone while worker_b was down";

  // The injected chunks, each in its counter.
  SCOPED_TRACE("counters: received " + std::to_string(last->chunks_received) + ", used " +
               std::to_string(last->chunks_used) + ", stale " + std::to_string(last->chunks_stale) +
               ", duplicate " + std::to_string(last->chunks_duplicate) + ", out of order " +
               std::to_string(last->chunks_out_of_order) + ", missing " +
               std::to_string(last->chunks_missing) + ", malformed " +
               std::to_string(last->chunks_malformed));
  EXPECT_GE(last->chunks_duplicate, 1u);
  EXPECT_GE(last->chunks_out_of_order, 1u);
  EXPECT_EQ(last->chunks_duplicate + last->chunks_out_of_order, 3u);
  EXPECT_EQ(last->chunks_malformed, 2u);
  // Sessions: worker_a, worker_b twice, the forged worker.
  EXPECT_EQ(last->worker_sessions, 4u);
  // (Chunks still queued count as received only.)
  EXPECT_GE(last->chunks_received, last->chunks_used + last->chunks_stale + last->chunks_duplicate +
                                       last->chunks_out_of_order + last->chunks_malformed);

  // Each worker received the versions published while it ran: its own count of weights messages
  // against the span of versions it saw (this test may miss some of the hundreds of statuses per
  // second; the worker's counters do not), and it followed them to within 0.5 s.
  bool saw_b2 = false;
  for (const auto& [key, s] : r.sessions) {
    if (key.first != "/worker_a" && key.first != "/worker_b") continue;
    const auto& w = *s.last;
    EXPECT_GT(w.first_received_version, 0u) << key.first;
    // Versions come every few ms here; a worker starved for longer (niced, with other rostests
    // and training runs on the 2 cores) falls 4 versions behind the trainer's publisher queue,
    // and newer versions supersede older ones: allow 10 % (measured: 100 %, 99.5 %, and 80 %
    // once at nice 15 before the publisher queue was raised from 1 to 4).
    const uint32_t span = w.received_version - w.first_received_version + 1;
    // (+1: a status can be sent between counting a weights message and recording its version,
    // and the latched message can arrive again on a reconnect; seen once in CI: 120 vs 119.)
    EXPECT_LE(w.versions_received, span + 1);
    EXPECT_GE(double(w.versions_received), 0.9 * span)
        << key.first << " (session " << key.second << ") received " << w.versions_received
        << " of the versions " << w.first_received_version << " .. " << w.received_version;
    double until = t_snap - 0.5;
    if (key.first == "/worker_b" && key.second == b_session) {
      until = t_kill - 0.5;
      EXPECT_EQ(w.first_received_version, 1u);
    } else if (key.first == "/worker_b") {
      saw_b2 = true;
      EXPECT_GE(w.first_received_version, v_kill);
    } else {
      EXPECT_EQ(w.first_received_version, 1u);
    }
    uint32_t due = 0;  // the newest version that arrived here before `until`
    for (const auto& [v, t] : r.version_time)
      if (t <= until) due = std::max(due, v);
    EXPECT_GE(w.received_version, due) << key.first << " did not follow the versions";
  }
  EXPECT_TRUE(saw_b2) << "no status from the respawned worker_b";
}

// trainer_local_worker.test: the trainer collects 2 of its 4 arenas itself (~local_envs) and one
// worker the others; updates mix both, each only of the version it trains from.
TEST(TrainerWorkers, TrainerArenasAndAWorkerTogether) {
  Recorder& r = *g_rec;
  if (r.scenario != "local") GTEST_SKIP() << "scenario " << r.scenario;
  const auto mixed = [&] {
    std::lock_guard<std::mutex> lock(r.mutex);
    for (const auto& st : r.statuses)
      if (st->learning_version == 0 &&
          std::count(st->update_workers.begin(), st->update_workers.end(), "/trainer/local") &&
          std::count(st->update_workers.begin(), st->update_workers.end(), "/worker_a"))
        return true;
    return false;
  };
  ASSERT_TRUE(waitFor([&] { return r.newestVersion() >= 20 && mixed(); }, r.timeout_s))
      << "no update of the trainer's and the worker's chunks together by version "
      << r.newestVersion();
  std::lock_guard<std::mutex> lock(r.mutex);
  const auto& last = r.statuses.back();
  EXPECT_GT(last->chunks_local, 0u);
  EXPECT_GT(last->chunks_used, last->chunks_local) << "no worker chunk used";
  EXPECT_EQ(last->chunks_malformed + last->chunks_duplicate + last->chunks_out_of_order, 0u);
  for (size_t k = 1; k < r.versions.size(); ++k)
    EXPECT_GT(r.versions[k], r.versions[k - 1]) << "weights versions out of order at " << k;
  // The trainer puts one chunk of its own into each update and waits (~local_wait_s) for the
  // worker's: most updates mix both (the first may come before the worker is connected).
  int reports = 0, mixed_updates = 0;
  for (const auto& st : r.statuses) {
    if (st->updates < 2 || st->learning_version != 0) continue;
    ++reports;
    mixed_updates += std::count(st->update_workers.begin(), st->update_workers.end(), "/worker_a");
  }
  EXPECT_GE(2 * mixed_updates, reports) << mixed_updates << " of " << reports << " updates mixed";
  for (const auto& st : r.statuses) {
    if (st->updates == 0 || st->learning_version != 0) continue;
    EXPECT_EQ(st->update_min_version, st->weights_version - 1) << "update " << st->updates;
    EXPECT_EQ(st->update_max_version, st->weights_version - 1) << "update " << st->updates;
    EXPECT_EQ(st->chunks_used, 2 * st->updates) << "update " << st->updates;
  }
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_trainer_workers");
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
