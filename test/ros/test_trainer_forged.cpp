// rostest node of trainer_forged.test: two identical authenticated aggregate runs, /clean and
// /attacked (a trainer and one seeded 4-arena worker each: one chunk per update, lockstep), and
// this node forging at /attacked while it trains, every ~10 ms in turn:
//   - a copy of the worker's newest chunk with rewards 10 and other teacher labels under its id and
//     its next sequence number, untagged, and the same with a random tag (unauthenticated);
//   - that chunk tagged with the real key for another run (other run);
//   - the worker's chunk itself again (a replay);
//   - a chunk with ten times the observations (oversized);
//   - a trainer status saying max_policy_lag 0 and learning_version = the newest version (which
//     would make the worker drop its chunk in progress and wait), untagged and with a random tag.
// Then: both trainers published the same weights, byte for byte, for every version (30 updates);
// /attacked's trainer counted the forged chunks exactly in their counters (none of them used:
// chunks_used equal in both runs), /clean's counted nothing; /attacked's worker ignored every
// forged status it received (some, at least; none accepted).
//
// Private parameters: ~timeout_s (bound on every wait, wall time), ~training_key_file.
#include <gtest/gtest.h>
#include <ros/ros.h>

#include <map>
#include <mutex>
#include <random>
#include <string>
#include <vector>

#include "fcmnet/ExperienceChunk.h"
#include "fcmnet/TrainerStatus.h"
#include "fcmnet/Weights.h"
#include "fcmnet/WorkerStatus.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/bridge/training_auth.h"
#include "fcmnet/core/run_auth.h"

#include "ros_test_util.h"

namespace {

using fcmnet::test::waitFor;

constexpr uint32_t kLastVersion = 31;  // 30 updates (run.total_steps = 30 x 4 arenas x 64 steps)

struct RunSeen {
  std::map<uint32_t, fcmnet::Weights::ConstPtr> weights;
  fcmnet::TrainerStatus::ConstPtr status;
  fcmnet::WorkerStatus::ConstPtr worker;
};

struct Forger {
  explicit Forger(ros::NodeHandle nh) {
    ros::NodeHandle p("~");
    fcmnet::bridge::ParamReader params(p);
    timeout_s = params.real("timeout_s", 90.0, 1.0, 600.0);
    key_file = params.str("training_key_file", "");
    params.finish();
    key = fcmnet::bridge::loadTrainingKey(key_file);
    for (const char* ns : {"clean", "attacked"}) {
      const std::string n = std::string("/") + ns + "/fcmnet/";
      subs.push_back(nh.subscribe<fcmnet::TrainerStatus>(
          n + "trainer_status", 100, [this, ns](const fcmnet::TrainerStatus::ConstPtr& m) {
            if (!key || !fcmnet::bridge::verifyTrainerStatus(*key, std::string("/") + ns, *m))
              return;  // ours (forged)
            std::lock_guard<std::mutex> lock(mutex);
            runs[ns].status = m;
          }));
      subs.push_back(nh.subscribe<fcmnet::WorkerStatus>(
          n + "worker_status", 100, [this, ns](const fcmnet::WorkerStatus::ConstPtr& m) {
            std::lock_guard<std::mutex> lock(mutex);
            runs[ns].worker = m;
          }));
    }
    chunks = nh.advertise<fcmnet::ExperienceChunk>("/attacked/fcmnet/experience", 100);
    statuses = nh.advertise<fcmnet::TrainerStatus>("/attacked/fcmnet/trainer_status", 10);
  }

  void onChunk(const ros::MessageEvent<const fcmnet::ExperienceChunk>& ev) {
    if (ev.getPublisherName() != "/attacked/worker") return;  // not our own forgeries
    std::lock_guard<std::mutex> lock(mutex);
    genuine = ev.getConstMessage();
  }

  /// Once the attacked trainer has its first chunk (this node must not be the subscriber that the
  /// worker waits for before it sends one).
  void subscribeChunks(ros::NodeHandle nh) {
    chunk_sub = nh.subscribe("/attacked/fcmnet/experience", 100, &Forger::onChunk, this);
  }

  /// Last, once this node is connected to the worker's chunks and to the trainer and worker it
  /// forges at: each trainer starts once its worker and this node subscribe to its weights.
  void subscribeWeights(ros::NodeHandle nh) {
    for (const char* ns : {"clean", "attacked"})
      subs.push_back(nh.subscribe<fcmnet::Weights>(std::string("/") + ns + "/fcmnet/weights", 100,
                                                   [this, ns](const fcmnet::Weights::ConstPtr& m) {
                                                     std::lock_guard<std::mutex> lock(mutex);
                                                     runs[ns].weights[m->version] = m;
                                                   }));
  }

  std::vector<uint8_t> randomTag() {
    std::vector<uint8_t> t(fcmnet::kAuthTagBytes);
    for (auto& b : t) b = uint8_t(rng());
    return t;
  }

  /// One forgery of the cycle (k) from the worker's newest chunk `g` at run `run` of version `v`.
  void forge(int k, const fcmnet::ExperienceChunk& g, uint64_t run, uint32_t v) {
    fcmnet::ExperienceChunk f = g;
    for (float& r : f.rewards) r = 10.0f;
    for (int32_t& a : f.teacher_actions) a = 0;
    f.sequence = g.sequence + 1;
    f.policy_version = v;
    switch (k % 7) {
      case 0:  // untagged
        f.mac.clear();
        f.run_nonce = 0;
        chunks.publish(f);
        ++sent_unauthenticated;
        break;
      case 1:  // a random tag
        f.mac = randomTag();
        f.run_nonce = run;
        chunks.publish(f);
        ++sent_unauthenticated;
        break;
      case 2:  // genuinely tagged, for another run
        fcmnet::bridge::tagExperienceChunk(*key, fcmnet::RunIdentity{run + 1, "/attacked"}, f);
        chunks.publish(f);
        ++sent_other_run;
        break;
      case 3:  // a replay
        chunks.publish(g);
        ++sent_replayed;
        break;
      case 4:  // oversized
        f.observations.resize(10 * f.observations.size());
        chunks.publish(f);
        ++sent_oversized;
        break;
      default: {  // "lag 0, learning from your version": the worker would drop its chunk and wait
        fcmnet::TrainerStatus s;
        s.state = fcmnet::TrainerStatus::RUNNING;
        s.mode = "aggregate";
        s.max_policy_lag = 0;
        s.learning_version = v;
        s.weights_version = v;
        s.run_nonce = run;
        s.sequence = 1u << 30;
        if (k % 7 == 6) s.mac = randomTag();
        statuses.publish(s);
        ++sent_statuses;
        break;
      }
    }
  }

  double timeout_s = 90;
  std::string key_file;
  std::shared_ptr<const fcmnet::TeamKey> key;
  std::mutex mutex;
  std::map<std::string, RunSeen> runs;
  fcmnet::ExperienceChunk::ConstPtr genuine;
  std::vector<ros::Subscriber> subs;
  ros::Subscriber chunk_sub;
  ros::Publisher chunks, statuses;
  std::mt19937 rng{7};
  uint64_t sent_unauthenticated = 0, sent_other_run = 0, sent_replayed = 0, sent_oversized = 0,
           sent_statuses = 0;
};

Forger* g_forger = nullptr;

TEST(TrainerForged, ForgedChunksAndStatusesChangeNothingAndAreCounted) {
  Forger& f = *g_forger;
  ASSERT_TRUE(f.key) << "~training_key_file is required";
  // Connected to the attacked trainer (its chunks) and worker (its statuses; and this node):
  // then the runs may start.
  ASSERT_TRUE(waitFor(
      [&] { return f.chunks.getNumSubscribers() >= 1 && f.statuses.getNumSubscribers() >= 2; },
      f.timeout_s))
      << "not connected to /attacked's trainer and worker";
  f.subscribeWeights(ros::NodeHandle());
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(f.mutex);
        const auto& s = f.runs["attacked"].status;
        return s && s->chunks_received >= 1;
      },
      f.timeout_s))
      << "the attacked trainer got no chunk";
  f.subscribeChunks(ros::NodeHandle());
  // Forge from the worker's first chunk on until the attacked run's last update.
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(f.mutex);
        return f.genuine && f.runs["attacked"].status;
      },
      f.timeout_s))
      << "no chunk from /attacked/worker (" << (f.genuine ? "got one" : "none")
      << ") or no tagged trainer status (" << (f.runs["attacked"].status ? "got one" : "none")
      << "); its worker: "
      << (f.runs["attacked"].worker
              ? std::to_string(f.runs["attacked"].worker->chunks_sent) + " chunks sent, version " +
                    std::to_string(f.runs["attacked"].worker->policy_version)
              : "no status");
  int k = 0;
  const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(f.timeout_s);
  while (ros::ok() && ros::WallTime::now() < until) {
    fcmnet::ExperienceChunk::ConstPtr g;
    uint64_t run = 0;
    uint32_t v = 0;
    {
      std::lock_guard<std::mutex> lock(f.mutex);
      const RunSeen& a = f.runs["attacked"];
      if (a.status && a.status->weights_version >= kLastVersion) break;
      g = f.genuine;
      run = a.status->run_nonce;
      v = a.weights.empty() ? 1 : a.weights.rbegin()->first;
    }
    f.forge(k++, *g, run, v);
    ros::WallDuration(0.01).sleep();
  }
  ASSERT_GE(k, 7) << "the run ended before a whole cycle of forgeries";
  // Both runs done; the counters of the attacked trainer caught up (the status comes every 1 s).
  const auto counted = [&] {
    std::lock_guard<std::mutex> lock(f.mutex);
    const auto& s = f.runs["attacked"].status;
    const auto& w = f.runs["attacked"].worker;
    return s &&
           s->chunks_unauthenticated + s->chunks_other_run + s->chunks_replayed +
                   s->chunks_oversized >=
               f.sent_unauthenticated + f.sent_other_run + f.sent_replayed + f.sent_oversized &&
           w && w->trainer_status_ignored > 0;
  };
  waitFor(counted, f.timeout_s);
  ASSERT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(f.mutex);
        return f.runs["clean"].weights.count(kLastVersion) &&
               f.runs["attacked"].weights.count(kLastVersion);
      },
      f.timeout_s))
      << "a run did not reach version " << kLastVersion;

  std::lock_guard<std::mutex> lock(f.mutex);
  const RunSeen& clean = f.runs["clean"];
  const RunSeen& attacked = f.runs["attacked"];
  for (uint32_t v = 2; v <= kLastVersion; ++v) {
    ASSERT_TRUE(clean.weights.count(v) && attacked.weights.count(v)) << "version " << v;
    const auto& c = *clean.weights.at(v);
    const auto& a = *attacked.weights.at(v);
    EXPECT_TRUE(c.data == a.data) << "the weights of version " << v << " differ";
    EXPECT_TRUE(c.critic == a.critic) << "the critic of version " << v << " differs";
    EXPECT_EQ(c.crc32, a.crc32) << "version " << v;
  }
  const auto& s = *attacked.status;
  SCOPED_TRACE("attacked: received " + std::to_string(s.chunks_received) + ", used " +
               std::to_string(s.chunks_used) + ", unauthenticated " +
               std::to_string(s.chunks_unauthenticated) + " (sent " +
               std::to_string(f.sent_unauthenticated) + "), other run " +
               std::to_string(s.chunks_other_run) + " (" + std::to_string(f.sent_other_run) +
               "), replayed " + std::to_string(s.chunks_replayed) + " (" +
               std::to_string(f.sent_replayed) + "), oversized " +
               std::to_string(s.chunks_oversized) + " (" + std::to_string(f.sent_oversized) +
               "), malformed " + std::to_string(s.chunks_malformed));
  EXPECT_TRUE(s.authenticated);
  EXPECT_EQ(s.chunks_unauthenticated, f.sent_unauthenticated);
  EXPECT_EQ(s.chunks_other_run, f.sent_other_run);
  EXPECT_EQ(s.chunks_replayed, f.sent_replayed);
  EXPECT_EQ(s.chunks_oversized, f.sent_oversized);
  EXPECT_EQ(s.chunks_malformed, 0u);
  EXPECT_EQ(s.chunks_used, clean.status->chunks_used) << "a forged chunk was used";
  EXPECT_EQ(s.worker_sessions, 1u) << "the forged sequence numbers opened no session";
  const auto& cs = *clean.status;
  EXPECT_EQ(cs.chunks_unauthenticated + cs.chunks_other_run + cs.chunks_replayed +
                cs.chunks_oversized + cs.chunks_malformed,
            0u);
  ASSERT_TRUE(attacked.worker);
  // (Statuses: the worker's subscriber queue of 4 may drop some of a burst before its callback.)
  EXPECT_GT(attacked.worker->trainer_status_ignored, 0u);
  EXPECT_LE(attacked.worker->trainer_status_ignored, f.sent_statuses);
  EXPECT_EQ(attacked.worker->run_nonce, s.run_nonce) << "the worker follows the trainer's run";
  EXPECT_NE(attacked.status->run_nonce, clean.status->run_nonce) << "two runs, two nonces";
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_trainer_forged");
  ros::NodeHandle nh;
  Forger forger(nh);
  g_forger = &forger;
  ros::AsyncSpinner spinner(2);
  spinner.start();
  const int result = RUN_ALL_TESTS();
  spinner.stop();
  g_forger = nullptr;
  return result;
}
