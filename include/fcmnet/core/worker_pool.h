#pragma once
/// @file worker_pool.h
/// Worker threads started once that run the numbered chunks of a caller's work (the threads of
/// every BatchRunner, batch_runner.h), shared by the users of one thread count in the process,
/// and how long their idle threads poll before they sleep.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace fcmnet {

/// How long (microseconds) an idle pool thread polls for its next chunk before it sleeps, and
/// the caller for the pool's last chunk before it sleeps on it. A wake-up from sleep cost
/// 40-75 us on the 2-core VM this was measured on, and the rollout hands work over once per
/// step (docs/performance.md); spinning trades that for CPU time while the pool idles. 0 sleeps
/// at once. Process-wide (the trainer sets it from run.pool_spin_us).
inline constexpr int kDefaultPoolSpinMicroseconds = 100;
inline constexpr int kMaxPoolSpinMicroseconds = 100000;
/// Throws std::invalid_argument outside [0, kMaxPoolSpinMicroseconds].
void setPoolSpinMicroseconds(int us);
int poolSpinMicroseconds();

/// `workers` threads started once; run(count, fn) calls fn(t) for t = 1..count-1 on worker t-1
/// and fn(0) on the calling thread, waits for all of them and rethrows the first exception in
/// chunk order. Chunk t always runs as fn(t), so results do not depend on which thread ran it:
/// a run that finds the pool busy (another thread's run, or a run from inside a chunk) runs its
/// chunks in order on its own thread instead. One pool serves every BatchRunner of the process
/// with the same thread count (sharedWorkerPool), so that its workers can spin between runs
/// (poolSpinMicroseconds) without taking the cores of another runner's workers.
class WorkerPool {
 public:
  explicit WorkerPool(int workers);
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  int workers() const { return int(threads_.size()); }

  /// Runs fn(0) .. fn(min(count, workers() + 1) - 1) as above (at least fn(0)) and returns when
  /// all have returned.
  void run(int count, const std::function<void(int)>& fn);

 private:
  struct alignas(64) Slot {
    std::atomic<uint64_t> go{0};  // bumped once per run that worker takes part in (and at stop)
    const std::function<void(int)>* fn = nullptr;  // that run's chunks, set before the bump
  };

  static void runHere(int count, const std::function<void(int)>& fn);
  void loop(int w);

  std::vector<Slot> slots_;
  std::vector<std::thread> threads_;
  std::mutex mu_;  // only for sleeping: the hand-off itself is the atomics
  std::condition_variable wake_, done_;
  std::atomic<int> sleepers_{0}, pending_{0};
  std::atomic<bool> main_sleeping_{false}, stop_{false}, busy_{false};
  std::vector<std::exception_ptr> errors_;
};

/// The process's pool of `workers` threads: the same one for every caller while any holds it, a
/// new one after the last has let it go.
std::shared_ptr<WorkerPool> sharedWorkerPool(int workers);

}  // namespace fcmnet
