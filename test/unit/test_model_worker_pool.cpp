// The worker pool (fcmnet/core/worker_pool.h): a run's chunks, each once, chunk 0 on the caller and
// chunk t on worker t-1; exceptions in chunk order; the process's one pool per thread count, shared
// by the BatchRunners of that count; a busy pool running a run on its caller; the hand-over when
// the workers poll and when they sleep.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/worker_pool.h"

namespace fcmnet {
namespace {

// run(count, fn): fn(0) on the caller, fn(t) on worker t-1 (distinct threads), each once; at most
// workers() + 1 chunks (the rest is the caller's to cut); at least fn(0).
TEST(WorkerPool, RunsEachChunkOnceChunkZeroOnTheCaller) {
  WorkerPool pool(3);
  EXPECT_EQ(pool.workers(), 3);
  for (int count : {0, 1, 2, 4, 7}) {
    std::vector<int> runs(8, 0);
    std::vector<std::thread::id> who(8);
    pool.run(count, [&](int t) {
      ++runs[size_t(t)];
      who[size_t(t)] = std::this_thread::get_id();
    });
    const int ran = std::max(1, std::min(count, 4));
    std::set<std::thread::id> ids;
    for (int t = 0; t < 8; ++t) {
      EXPECT_EQ(runs[size_t(t)], t < ran ? 1 : 0) << "count " << count << ", chunk " << t;
      if (t < ran) ids.insert(who[size_t(t)]);
    }
    EXPECT_EQ(int(ids.size()), ran) << "count " << count;
    EXPECT_EQ(who[0], std::this_thread::get_id()) << "count " << count;
  }
  // The same chunk on the same worker run after run.
  std::vector<std::thread::id> a(4), b(4);
  pool.run(4, [&](int t) { a[size_t(t)] = std::this_thread::get_id(); });
  pool.run(4, [&](int t) { b[size_t(t)] = std::this_thread::get_id(); });
  EXPECT_EQ(a, b);
}

// Every chunk runs even when others throw; the first exception in chunk order reaches the caller,
// whichever thread threw it and whenever; the pool is still usable after.
TEST(WorkerPool, RethrowsTheFirstExceptionInChunkOrder) {
  WorkerPool pool(3);
  auto thrown = [&](std::vector<int> throwers) {
    std::vector<std::atomic<int>> runs(4);
    try {
      pool.run(4, [&](int t) {
        ++runs[size_t(t)];
        for (int x : throwers)
          if (x == t) {
            // the later chunks throw first
            std::this_thread::sleep_for(std::chrono::milliseconds(4 - t));
            throw std::runtime_error("chunk " + std::to_string(t));
          }
      });
    } catch (const std::runtime_error& e) {
      for (int t = 0; t < 4; ++t) EXPECT_EQ(runs[size_t(t)].load(), 1) << "chunk " << t;
      return std::string(e.what());
    }
    return std::string("none");
  };
  EXPECT_EQ(thrown({}), "none");
  EXPECT_EQ(thrown({3}), "chunk 3");
  EXPECT_EQ(thrown({2, 3}), "chunk 2");
  EXPECT_EQ(thrown({1, 2, 3}), "chunk 1");
  EXPECT_EQ(thrown({0, 3}), "chunk 0");
  EXPECT_EQ(thrown({3, 1}), "chunk 1");
  // Without workers (and with one chunk) the chunks run here, with the same rule.
  WorkerPool none(0);
  EXPECT_THROW(none.run(3, [](int) { throw std::runtime_error("here"); }), std::runtime_error);
}

// sharedWorkerPool: one pool per thread count while anybody holds it, a new one after.
TEST(WorkerPool, SharedPoolIsOnePerThreadCount) {
  std::shared_ptr<WorkerPool> a = sharedWorkerPool(2), b = sharedWorkerPool(2);
  std::shared_ptr<WorkerPool> c = sharedWorkerPool(1);
  EXPECT_EQ(a.get(), b.get());
  EXPECT_NE(a.get(), c.get());
  EXPECT_EQ(a->workers(), 2);
  EXPECT_EQ(c->workers(), 1);
  a.reset();
  b.reset();
  std::shared_ptr<WorkerPool> d = sharedWorkerPool(2);
  EXPECT_EQ(d->workers(), 2);
  std::vector<int> runs(3, 0);
  d->run(3, [&](int t) { ++runs[size_t(t)]; });
  EXPECT_EQ(runs, std::vector<int>(3, 1));
}

// The runners of one thread count share one pool of worker threads (so that its workers may
// spin between runs without competing with another runner's): chunk t > 0 of either runner runs
// on the same worker.
TEST(WorkerPool, RunnersOfOneThreadCountShareTheirWorkers) {
  const NetworkSpec spec = actorSpec(ModelConfig{});
  BatchRunner<float> a(spec, 8, 3), b(spec, 8, 3), other(spec, 8, 2);
  auto workers = [](BatchRunner<float>& r) {
    std::vector<std::thread::id> who(3);
    r.runChunks(3, [&](int k) { who[size_t(k)] = std::this_thread::get_id(); });
    return who;
  };
  const auto wa = workers(a), wb = workers(b);
  EXPECT_EQ(wa[1], wb[1]);
  EXPECT_EQ(wa[2], wb[2]);
  EXPECT_NE(wa[1], wa[2]);
  EXPECT_NE(wa[1], std::this_thread::get_id());
  std::thread::id wo;
  other.runChunks(2, [&](int k) {
    if (k == 1) wo = std::this_thread::get_id();
  });
  EXPECT_NE(wo, wa[1]);  // another thread count, another pool
  EXPECT_NE(wo, wa[2]);
}

// A run that finds the shared pool busy (started from inside a chunk, or from another thread at
// the same time) runs its chunks in order on its own thread: every chunk runs once, nothing
// deadlocks, and exceptions still reach the caller.
TEST(WorkerPool, BusyPoolRunsTheChunksOnTheCaller) {
  const NetworkSpec spec = actorSpec(ModelConfig{});
  BatchRunner<float> outer(spec, 8, 2), inner(spec, 8, 2);
  std::vector<std::vector<int>> runs(2, std::vector<int>(5, 0));
  std::vector<int> inner_elsewhere(2, 0);
  outer.runChunks(2, [&](int k) {
    const std::thread::id me = std::this_thread::get_id();
    inner.runChunks(5, [&](int j) {
      ++runs[size_t(k)][size_t(j)];
      inner_elsewhere[size_t(k)] += std::this_thread::get_id() != me;
    });
  });
  for (int k = 0; k < 2; ++k) {
    for (int j = 0; j < 5; ++j) EXPECT_EQ(runs[size_t(k)][size_t(j)], 1) << k << " " << j;
    EXPECT_EQ(inner_elsewhere[size_t(k)], 0) << "outer chunk " << k;
  }
  // Two threads running their own runners (one pool) many times at once.
  const int reps = 300, chunks = 4;
  std::vector<std::vector<int>> count(2, std::vector<int>(chunks, 0));
  auto hammer = [&](int i) {
    BatchRunner<float> r(spec, 8, 2);
    for (int rep = 0; rep < reps; ++rep)
      r.runChunks(chunks, [&](int k) { ++count[size_t(i)][size_t(k)]; });
  };
  std::thread t1(hammer, 1);
  hammer(0);
  t1.join();
  for (int i = 0; i < 2; ++i)
    for (int k = 0; k < chunks; ++k) EXPECT_EQ(count[size_t(i)][size_t(k)], reps) << i << " " << k;
  EXPECT_THROW(outer.runChunks(2,
                               [&](int) {
                                 inner.runChunks(3, [](int j) {
                                   if (j == 2) throw std::runtime_error("inner chunk 2");
                                 });
                               }),
               std::runtime_error);
}

// The hand-over between the caller and the workers, polling (run.pool_spin_us) or sleeping at
// once (0), and with pauses longer than the polling so that the workers fall asleep between
// runs: every chunk of every run runs once (a lost wake-up would hang here), results do not
// depend on it, and out-of-range settings are refused.
TEST(WorkerPool, PoolHandsOverWhetherItSpinsOrSleeps) {
  const NetworkSpec spec = actorSpec(ModelConfig{});
  const int saved = fcmnet::poolSpinMicroseconds();
  for (int spin : {0, 20, 2000}) {
    fcmnet::setPoolSpinMicroseconds(spin);
    EXPECT_EQ(fcmnet::poolSpinMicroseconds(), spin);
    BatchRunner<float> r(spec, 8, 3);
    std::vector<int> count(3, 0);
    const int reps = 3000;
    for (int rep = 0; rep < reps; ++rep) {
      r.runChunks(3, [&](int k) { ++count[size_t(k)]; });
      if (rep % 500 == 499) std::this_thread::sleep_for(std::chrono::microseconds(3000));
    }
    for (int k = 0; k < 3; ++k) EXPECT_EQ(count[size_t(k)], reps) << "spin " << spin;
    EXPECT_THROW(r.runChunks(3,
                             [](int k) {
                               if (k == 2) throw std::runtime_error("worker chunk");
                             }),
                 std::runtime_error);
    int after = 0;
    r.runChunks(3, [&](int k) { after += k == 2; });  // still usable
    EXPECT_EQ(after, 1);
  }
  EXPECT_THROW(fcmnet::setPoolSpinMicroseconds(-1), std::invalid_argument);
  EXPECT_THROW(fcmnet::setPoolSpinMicroseconds(fcmnet::kMaxPoolSpinMicroseconds + 1),
               std::invalid_argument);
  fcmnet::setPoolSpinMicroseconds(saved);
}

}  // namespace
}  // namespace fcmnet
