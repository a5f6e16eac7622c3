#include "fcmnet/core/worker_pool.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <stdexcept>
#include <string>

#include "cpu_relax.h"

namespace fcmnet {

namespace {

std::atomic<int> g_spin_us{kDefaultPoolSpinMicroseconds};

/// true once ready() holds, polling it for up to `us` microseconds (yielding the core now and
/// then, so that a runnable thread of another process is not kept waiting); false if it did not.
template <typename Ready>
bool spinUntil(const Ready& ready, int us) {
  if (ready()) return true;
  if (us <= 0) return false;
  const auto until = std::chrono::steady_clock::now() + std::chrono::microseconds(us);
  for (unsigned i = 1;; ++i) {
    cpuRelax();
    if (ready()) return true;
    if ((i & 63) == 0) {
      if (std::chrono::steady_clock::now() >= until) return ready();
      std::this_thread::yield();
    }
  }
}

}  // namespace

void setPoolSpinMicroseconds(int us) {
  if (us < 0 || us > kMaxPoolSpinMicroseconds)
    throw std::invalid_argument("pool spin " + std::to_string(us) + " us outside [0, " +
                                std::to_string(kMaxPoolSpinMicroseconds) + "]");
  g_spin_us.store(us, std::memory_order_relaxed);
}

int poolSpinMicroseconds() {
  return g_spin_us.load(std::memory_order_relaxed);
}

WorkerPool::WorkerPool(int workers) : slots_(size_t(workers)) {
  for (int w = 0; w < workers; ++w) threads_.emplace_back([this, w] { loop(w); });
}

WorkerPool::~WorkerPool() {
  stop_.store(true);
  for (auto& s : slots_) s.go.fetch_add(1);
  { std::lock_guard<std::mutex> lock(mu_); }
  wake_.notify_all();
  for (auto& th : threads_) th.join();
}

void WorkerPool::run(int count, const std::function<void(int)>& fn) {
  count = std::min(count, workers() + 1);
  if (count <= 1 || busy_.exchange(true, std::memory_order_acquire)) {
    runHere(count, fn);
    return;
  }
  errors_.assign(size_t(count), nullptr);
  pending_.store(count - 1);
  for (int t = 1; t < count; ++t) {
    slots_[size_t(t - 1)].fn = &fn;
    slots_[size_t(t - 1)].go.fetch_add(1);  // seq_cst: ordered before the sleepers_ read below
  }
  if (sleepers_.load() > 0) {
    std::lock_guard<std::mutex> lock(mu_);
    wake_.notify_all();
  }
  try {
    fn(0);
  } catch (...) {
    errors_[0] = std::current_exception();
  }
  auto done = [this] { return pending_.load() == 0; };
  if (!spinUntil(done, poolSpinMicroseconds())) {
    std::unique_lock<std::mutex> lock(mu_);
    main_sleeping_.store(true);
    done_.wait(lock, done);
    main_sleeping_.store(false);
  }
  std::exception_ptr first;  // taken before the pool is free for the next run
  for (const auto& e : errors_)
    if (e && !first) first = e;
  busy_.store(false, std::memory_order_release);
  if (first) std::rethrow_exception(first);
}

void WorkerPool::runHere(int count, const std::function<void(int)>& fn) {
  std::exception_ptr first;
  for (int t = 0; t < std::max(count, 1); ++t) {
    try {
      fn(t);
    } catch (...) {
      if (!first) first = std::current_exception();
    }
  }
  if (first) std::rethrow_exception(first);
}

void WorkerPool::loop(int w) {
  Slot& slot = slots_[size_t(w)];
  uint64_t seen = 0;
  for (;;) {
    auto ready = [&] { return slot.go.load() != seen; };
    if (!spinUntil(ready, poolSpinMicroseconds())) {
      std::unique_lock<std::mutex> lock(mu_);
      sleepers_.fetch_add(1);  // seq_cst: ordered before ready()'s read of go
      wake_.wait(lock, ready);
      sleepers_.fetch_sub(1);
    }
    seen = slot.go.load();
    if (stop_.load()) return;
    try {
      (*slot.fn)(w + 1);
    } catch (...) {
      errors_[size_t(w + 1)] = std::current_exception();
    }
    if (pending_.fetch_sub(1) == 1 && main_sleeping_.load()) {
      std::lock_guard<std::mutex> lock(mu_);
      done_.notify_one();
    }
  }
}

std::shared_ptr<WorkerPool> sharedWorkerPool(int workers) {
  static std::mutex mu;
  static std::map<int, std::weak_ptr<WorkerPool>> pools;
  std::lock_guard<std::mutex> lock(mu);
  std::weak_ptr<WorkerPool>& slot = pools[workers];
  std::shared_ptr<WorkerPool> pool = slot.lock();
  if (!pool) {
    pool = std::make_shared<WorkerPool>(workers);
    slot = pool;
  }
  return pool;
}

}  // namespace fcmnet
