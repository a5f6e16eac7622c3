// What an aggregate trainer decides about chunks (fcmnet/train/experience_aggregator.h) and what a
// rollout worker decides (fcmnet/train/worker_pacing.h), on a fake clock: acceptance and the lag
// at arrival, the queue's stale head, an update's fill in arrival order (a chunk too large waits
// for the next update), the trainer's own chunks (one per update, more after local_wait_s), the
// report, the sequence ledger with retired sessions, and the worker's pacing and seeds.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <string>

#include "fcmnet/train/experience_aggregator.h"
#include "fcmnet/train/worker_pacing.h"

using fcmnet::train::AggregatorOptions;
using fcmnet::train::ChunkId;
using fcmnet::train::ChunkLedger;
using fcmnet::train::ChunkVerdict;
using fcmnet::train::ExperienceAggregator;
using fcmnet::train::WorkerPacing;
using Step = ExperienceAggregator::Step;

namespace {

ExperienceAggregator::Payload payload(int k) {
  return std::make_shared<const int>(k);
}
int valueOf(const Step& s) {
  return *static_cast<const int*>(s.payload.get());
}

AggregatorOptions opts(int arenas, int lag = 0, int local = 0, double local_wait = 1.0) {
  AggregatorOptions o;
  o.update_arenas = arenas;
  o.max_policy_lag = lag;
  o.local_envs = local;
  o.local_wait_s = local_wait;
  o.worker_timeout_s = 2.0;
  return o;
}

}  // namespace

TEST(ExperienceAggregator, QueuesCurrentChunksAndCountsStaleAndRepeats) {
  ExperienceAggregator a(opts(4));
  a.setPublishedVersion(3);
  EXPECT_EQ(a.offer({"a", 1, 0, 3}, 2, payload(0), 0.0), ChunkVerdict::kQueued);
  EXPECT_EQ(a.offer({"a", 1, 1, 2}, 2, payload(1), 0.1), ChunkVerdict::kStale);
  EXPECT_EQ(a.offer({"a", 1, 1, 3}, 2, payload(1), 0.2), ChunkVerdict::kDuplicate);
  EXPECT_EQ(a.offer({"a", 1, 5, 3}, 2, payload(5), 0.3), ChunkVerdict::kQueued);
  EXPECT_EQ(a.offer({"a", 1, 4, 3}, 2, payload(4), 0.3), ChunkVerdict::kOutOfOrder);
  EXPECT_EQ(a.queued(), 2u);
  // New weights published: the queued chunks of version 3 are stale at lag 0 once another arrives.
  a.setPublishedVersion(4);
  EXPECT_EQ(a.offer({"b", 9, 0, 4}, 2, payload(9), 0.4), ChunkVerdict::kQueued);
  EXPECT_EQ(a.queued(), 1u);
  a.rejected(ChunkVerdict::kMalformed);
  a.rejected(ChunkVerdict::kUnauthenticated);
  a.rejected(ChunkVerdict::kOtherRun);
  a.rejected(ChunkVerdict::kOversized);
  const auto r = a.report(0.5);
  EXPECT_EQ(r.stale, 3u);
  EXPECT_EQ(r.duplicate, 1u);
  EXPECT_EQ(r.out_of_order, 1u);
  EXPECT_EQ(r.missing, 3u);  // 2, 3 and 4 skipped when 5 came (4 came late)
  EXPECT_EQ(r.malformed, 1u);
  EXPECT_EQ(r.unauthenticated, 1u);
  EXPECT_EQ(r.other_run, 1u);
  EXPECT_EQ(r.oversized, 1u);
  EXPECT_EQ(r.replayed, 0u);
  EXPECT_EQ(r.worker_sessions, 2u);
  EXPECT_EQ(r.workers, 2u);
  EXPECT_EQ(a.report(2.35).workers, 1u) << "a silent since 0.3, b since 0.4";
  EXPECT_TRUE(std::isnan(r.chunk_delay_s)) << "no update yet";
}

TEST(ExperienceAggregator, FillsAnUpdateInArrivalOrderAndCarriesWhatDoesNotFit) {
  ExperienceAggregator a(opts(4, 1));
  a.setPublishedVersion(2);
  a.arrived(100, 0.5);
  a.arrived(100, 1.5);
  ASSERT_EQ(a.offer({"a", 1, 0, 1}, 2, payload(10), 0.0), ChunkVerdict::kQueued);
  ASSERT_EQ(a.offer({"big", 1, 0, 2}, 4, payload(20), 0.0), ChunkVerdict::kQueued);
  ASSERT_EQ(a.offer({"b", 1, 0, 2}, 2, payload(30), 0.0), ChunkVerdict::kQueued);
  a.beginUpdate(2, 1.0);
  Step s = a.next(1.0);
  ASSERT_EQ(s.kind, Step::kAdd);
  EXPECT_EQ(valueOf(s), 10);
  s = a.next(1.1);  // the 4-arena chunk does not fit the 2 free arenas: carried
  ASSERT_EQ(s.kind, Step::kAdd);
  EXPECT_EQ(valueOf(s), 30);
  EXPECT_EQ(a.next(1.2).kind, Step::kFull);
  a.finishUpdate();
  auto r = a.report(1.2);
  EXPECT_EQ(r.learning_version, 2u);
  EXPECT_EQ(r.used, 2u);
  EXPECT_EQ(r.update_min_version, 1u);
  EXPECT_EQ(r.update_max_version, 2u);
  EXPECT_EQ(r.update_workers, (std::vector<std::string>{"a", "b"}));
  EXPECT_DOUBLE_EQ(r.chunk_delay_s, 1.0);
  a.updateLearned();
  EXPECT_EQ(a.report(1.3).learning_version, 0u);
  // The next update starts with the carried chunk (still within the lag of version 3).
  a.setPublishedVersion(3);
  a.beginUpdate(3, 2.0);
  s = a.next(2.0);
  ASSERT_EQ(s.kind, Step::kAdd);
  EXPECT_EQ(valueOf(s), 20);
  EXPECT_EQ(a.next(2.0).kind, Step::kFull);
  a.finishUpdate();
  r = a.report(2.0);
  EXPECT_EQ(r.update_workers, (std::vector<std::string>{"big"}));
  EXPECT_TRUE(std::isnan(r.chunk_delay_s)) << "no chunk arrived since the last update";
}

TEST(ExperienceAggregator, ChunksGoneStaleWhileQueuedAreNotUsed) {
  ExperienceAggregator a(opts(2));
  a.setPublishedVersion(1);
  ASSERT_EQ(a.offer({"a", 1, 0, 1}, 2, payload(1), 0.0), ChunkVerdict::kQueued);
  a.setPublishedVersion(2);  // (no chunk arrived since: the queue still holds it)
  a.beginUpdate(2, 0.0);
  const Step s = a.next(0.0);
  EXPECT_EQ(s.kind, Step::kWait);
  EXPECT_DOUBLE_EQ(s.wait_s, 0.1);
  EXPECT_EQ(a.report(0.0).stale, 1u);
}

TEST(ExperienceAggregator, LocalChunksOnePerUpdateThenAfterTheWait) {
  ExperienceAggregator a(opts(6, 0, 2, 1.0));
  a.setPublishedVersion(1);
  a.beginUpdate(1, 10.0);
  EXPECT_EQ(a.next(10.0).kind, Step::kCollectLocal) << "its own share at once";
  a.localAdded({"/trainer/local", 0, 0, 1}, 10.2);
  Step s = a.next(10.3);
  ASSERT_EQ(s.kind, Step::kWait) << "then it waits for the workers";
  EXPECT_DOUBLE_EQ(s.wait_s, 0.1);
  s = a.next(11.15);
  ASSERT_EQ(s.kind, Step::kWait);
  EXPECT_NEAR(s.wait_s, 0.05, 1e-9) << "until local_wait_s after the last chunk";
  ASSERT_EQ(a.offer({"w", 1, 0, 1}, 2, payload(7), 11.16), ChunkVerdict::kQueued);
  s = a.next(11.17);
  ASSERT_EQ(s.kind, Step::kAdd);
  EXPECT_EQ(s.id.worker, "w");
  EXPECT_EQ(a.next(11.5).kind, Step::kWait) << "a worker chunk came: the wait starts again";
  EXPECT_EQ(a.next(12.2).kind, Step::kCollectLocal) << "local_wait_s without a worker chunk";
  a.localAdded({"/trainer/local", 0, 1, 1}, 12.3);
  EXPECT_EQ(a.next(12.3).kind, Step::kFull);
  a.finishUpdate();
  const auto r = a.report(12.3);
  EXPECT_EQ(r.local, 2u);
  EXPECT_EQ(r.used, 3u);
  EXPECT_EQ(r.update_workers, (std::vector<std::string>{"/trainer/local", "w"}));
}

TEST(ExperienceAggregator, AuthenticatedRepeatsAreReplaysAndARetiredSessionStaysClosed) {
  AggregatorOptions o = opts(4);
  o.authenticated = true;
  ExperienceAggregator a(o);
  a.setPublishedVersion(1);
  EXPECT_EQ(a.offer({"a", 1, 0, 1}, 2, payload(0), 0.0), ChunkVerdict::kQueued);
  EXPECT_EQ(a.offer({"a", 1, 0, 1}, 2, payload(0), 0.1), ChunkVerdict::kReplayed);
  EXPECT_EQ(a.offer({"a", 2, 0, 1}, 2, payload(1), 0.2), ChunkVerdict::kQueued) << "a restart";
  EXPECT_EQ(a.offer({"a", 1, 1, 1}, 2, payload(2), 0.3), ChunkVerdict::kReplayed)
      << "a chunk of the replaced session";
  EXPECT_EQ(a.offer({"a", 2, 1, 1}, 2, payload(3), 0.4), ChunkVerdict::kQueued)
      << "the new session goes on";
  const auto r = a.report(0.4);
  EXPECT_EQ(r.replayed, 2u);
  EXPECT_EQ(r.duplicate + r.out_of_order, 0u);
  EXPECT_EQ(r.worker_sessions, 2u);
  // Without a key a chunk of another session reopens it (the ledger of before).
  ChunkLedger plain;
  EXPECT_EQ(plain.record({"a", 1, 0, 1}, 0), ChunkLedger::Verdict::kFresh);
  EXPECT_EQ(plain.record({"a", 2, 0, 1}, 0), ChunkLedger::Verdict::kFresh);
  EXPECT_EQ(plain.record({"a", 1, 1, 1}, 0), ChunkLedger::Verdict::kFresh);
}

TEST(WorkerPacing, WaitsWhenUsedUpOrWhileALagZeroTrainerLearnsFromItsVersion) {
  WorkerPacing p(2, true);
  using D = WorkerPacing::Decision;
  p.actingWith(3);
  EXPECT_EQ(p.decide(3, 4), D::kCollect);
  p.sent();
  EXPECT_EQ(p.decide(3, 4), D::kCollect);
  p.sent();
  EXPECT_EQ(p.decide(3, 4), D::kUsedUp) << "(0 + 1) x 4 / 2 chunks of version 3";
  p.trainerStatus(1, 0);  // lag 1: twice as many usable
  EXPECT_EQ(p.decide(3, 4), D::kCollect);
  p.actingWith(4);  // new weights: counting restarts
  p.trainerStatus(0, 4);
  EXPECT_EQ(p.decide(4, 4), D::kLearning);
  EXPECT_TRUE(p.learningFrom(4));
  EXPECT_FALSE(p.learningFrom(5));
  p.trainerStatus(3, 4);  // at a lag the trainer never waits for one version
  EXPECT_FALSE(p.learningFrom(4));
  WorkerPacing off(2, false);
  off.trainerStatus(0, 4);
  off.actingWith(4);
  off.sent();
  off.sent();
  EXPECT_EQ(off.decide(4, 4), D::kCollect);
  EXPECT_FALSE(off.learningFrom(4));
}

TEST(WorkerPacing, ArenaSeedsFromTheSeedParameterOrDrawn) {
  const auto s0 = fcmnet::train::workerArenaSeeds(7, 1, 2, 3, 0);
  EXPECT_EQ(s0.arena, 7u);
  EXPECT_EQ(s0.key, 7u);
  const auto s1 = fcmnet::train::workerArenaSeeds(7, 1, 2, 3, 1);
  EXPECT_NE(s1.arena, 7u) << "a rebuild: fresh arenas";
  EXPECT_EQ(s1.key, 7u);
  const auto d = fcmnet::train::workerArenaSeeds(-1, 1, 2, 3, 0);
  EXPECT_EQ(d.arena, d.key);
  EXPECT_NE(d.arena, fcmnet::train::workerArenaSeeds(-1, 1, 2, 4, 0).arena) << "another session";
}
