#include "fcmnet/core/batch_runner.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>

namespace fcmnet {

namespace {

std::atomic<int> g_spin_us{kDefaultPoolSpinMicroseconds};

inline void cpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield");
#endif
}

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

namespace detail {

/// `workers` threads started once; run(count, fn) calls fn(t) for t = 1..count-1 on worker t-1
/// and fn(0) on the calling thread, waits for all of them and rethrows the first exception in
/// chunk order. Chunk t always runs as fn(t), so results do not depend on which thread ran it:
/// a run that finds the pool busy (another thread's run, or a run from inside a chunk) runs its
/// chunks in order on its own thread instead. One pool serves every BatchRunner of the process
/// with the same thread count (sharedWorkerPool), so that its workers can spin between runs
/// (poolSpinMicroseconds) without taking the cores of another runner's workers.
class WorkerPool {
 public:
  explicit WorkerPool(int workers) : slots_(size_t(workers)) {
    for (int w = 0; w < workers; ++w) threads_.emplace_back([this, w] { loop(w); });
  }
  ~WorkerPool() {
    stop_.store(true);
    for (auto& s : slots_) s.go.fetch_add(1);
    { std::lock_guard<std::mutex> lock(mu_); }
    wake_.notify_all();
    for (auto& th : threads_) th.join();
  }
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;
  int workers() const { return int(threads_.size()); }

  void run(int count, const std::function<void(int)>& fn) {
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

 private:
  struct alignas(64) Slot {
    std::atomic<uint64_t> go{0};  // bumped once per run that worker takes part in (and at stop)
    const std::function<void(int)>* fn = nullptr;  // that run's chunks, set before the bump
  };

  static void runHere(int count, const std::function<void(int)>& fn) {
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

  void loop(int w) {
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

  std::vector<Slot> slots_;
  std::vector<std::thread> threads_;
  std::mutex mu_;  // only for sleeping: the hand-off itself is the atomics
  std::condition_variable wake_, done_;
  std::atomic<int> sleepers_{0}, pending_{0};
  std::atomic<bool> main_sleeping_{false}, stop_{false}, busy_{false};
  std::vector<std::exception_ptr> errors_;
};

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

}  // namespace detail

template <typename T>
BatchRunner<T>::~BatchRunner() = default;
template <typename T>
BatchRunner<T>::BatchRunner(BatchRunner&&) = default;
template <typename T>
BatchRunner<T>& BatchRunner<T>::operator=(BatchRunner&&) = default;

template <typename T>
BatchRunner<T>::BatchRunner(const NetworkSpec& spec, int max_batch, int threads)
    : net_(spec), threads_(threads) {
  if (threads < 1 || threads > 64)
    throw std::invalid_argument("BatchRunner: threads " + std::to_string(threads) +
                                " outside [1, 64]");
  const int per = (max_batch + threads - 1) / threads;
  for (int t = 0; t < threads; ++t) {
    ws_.emplace_back(new Workspace<T>(spec, std::max(1, per)));
    if (threads > 1) grads_.emplace_back(net_.layout().size(), T(0));
  }
  begin_.resize(threads + 1);
  if (threads > 1) pool_ = detail::sharedWorkerPool(threads - 1);
}

template <typename T>
void BatchRunner<T>::forwardSlice(const T* params, const ForwardArgs<T>& args, int b0, int nb,
                                  int slot) {
  const int n = net_.spec().n, H = net_.spec().hidden, O = net_.spec().out;
  const int I = net_.spec().in_dim;
  if (slot < 0 || slot >= threads_ || b0 < 0 || nb < 0 || b0 + nb > args.batch ||
      nb > ws_[size_t(slot)]->maxBatch())
    throw std::invalid_argument("BatchRunner::forwardSlice: samples [" + std::to_string(b0) + ", " +
                                std::to_string(b0 + nb) + ") of " + std::to_string(args.batch) +
                                " on slot " + std::to_string(slot) +
                                " (this runner: " + std::to_string(threads_) + " slots of " +
                                std::to_string(ws_[0]->maxBatch()) + " samples)");
  if (nb == 0) return;
  ForwardArgs<T> a = args;
  const size_t r0 = size_t(b0) * n;
  a.batch = nb;
  a.input = args.input + r0 * I;
  if (args.mem_h) a.mem_h = args.mem_h + r0 * H;
  if (args.mem_c) a.mem_c = args.mem_c + r0 * H;
  if (args.keys) a.keys = args.keys + b0;
  if (args.order) a.order = args.order + r0;
  if (args.lost) a.lost = args.lost + r0 * n;
  a.head = args.head + r0 * O;
  if (args.new_mem_h) a.new_mem_h = args.new_mem_h + r0 * H;
  if (args.new_mem_c) a.new_mem_c = args.new_mem_c + r0 * H;
  if (args.features) a.features = args.features + r0 * net_.spec().headIn();
  net_.forward(params, a, *ws_[size_t(slot)]);
}

template <typename T>
void BatchRunner<T>::forward(const T* params, const ForwardArgs<T>& args) {
  batch_ = args.batch;
  const int T_ = std::min(threads_, std::max(1, batch_));
  for (int t = 0; t <= threads_; ++t) begin_[t] = t <= T_ ? int(int64_t(batch_) * t / T_) : batch_;
  auto chunk = [&](int t) { forwardSlice(params, args, begin_[t], begin_[t + 1] - begin_[t], t); };
  if (T_ == 1) {
    chunk(0);
    return;
  }
  pool_->run(T_, chunk);
}

template <typename T>
void BatchRunner<T>::backward(const T* params, const BackwardArgs<T>& args) {
  const int n = net_.spec().n, H = net_.spec().hidden, O = net_.spec().out;
  const int T_ = std::min(threads_, std::max(1, batch_));
  auto chunk = [&](int t) {
    const int b0 = begin_[t], nb = begin_[t + 1] - b0;
    if (nb <= 0) return;
    BackwardArgs<T> a = args;
    const size_t r0 = size_t(b0) * n;
    a.d_head = args.d_head + r0 * O;
    if (args.d_new_mem_h) a.d_new_mem_h = args.d_new_mem_h + r0 * H;
    if (args.d_new_mem_c) a.d_new_mem_c = args.d_new_mem_c + r0 * H;
    if (args.d_features) a.d_features = args.d_features + r0 * net_.spec().headIn();
    if (args.d_mem_h) a.d_mem_h = args.d_mem_h + r0 * H;
    if (args.d_mem_c) a.d_mem_c = args.d_mem_c + r0 * H;
    if (a.codec_recon_batch == 0) a.codec_recon_batch = batch_;
    if (args.codec_recon_sum) a.codec_recon_sum = &recon_sums_[t];
    if (args.codec_noise_sum) a.codec_noise_sum = &noise_sums_[t];
    if (T_ > 1) {
      std::fill(grads_[t].begin(), grads_[t].end(), T(0));
      a.grad = grads_[t].data();
    }
    net_.backward(params, a, *ws_[t]);
  };
  recon_sums_.assign(size_t(T_), T(0));
  noise_sums_.assign(size_t(T_), T(0));
  if (T_ == 1)
    chunk(0);
  else
    pool_->run(T_, chunk);
  if (args.codec_recon_sum)
    for (int t = 0; t < T_; ++t) *args.codec_recon_sum += recon_sums_[t];
  if (args.codec_noise_sum)
    for (int t = 0; t < T_; ++t) *args.codec_noise_sum += noise_sums_[t];
  if (T_ == 1) return;  // chunk 0 accumulated into args.grad itself
  // args.grad[i] += grads_[0][i], += grads_[1][i], ... in chunk order for every i, the
  // parameters split over the threads: the same sums as one thread adding them.
  const size_t P = net_.layout().size();
  T* out = args.grad;
  parallelRanges(chunkRunner(), P, T_, 16, [&](size_t i0, size_t i1) {
    for (int t = 0; t < T_; ++t) {
      const T* g = grads_[t].data();
      for (size_t i = i0; i < i1; ++i) out[i] += g[i];
    }
  });
}

template <typename T>
void BatchRunner<T>::runChunks(int chunks, const std::function<void(int)>& body) {
  if (chunks <= 0) return;
  const int T_ = std::min(threads_, chunks);
  if (T_ <= 1) {
    for (int c = 0; c < chunks; ++c) body(c);
    return;
  }
  pool_->run(T_, [&](int t) {
    const int c0 = int(int64_t(chunks) * t / T_), c1 = int(int64_t(chunks) * (t + 1) / T_);
    for (int c = c0; c < c1; ++c) body(c);
  });
}

template class BatchRunner<float>;
template class BatchRunner<double>;

}  // namespace fcmnet
