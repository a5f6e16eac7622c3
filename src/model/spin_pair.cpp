#include "fcmnet/core/spin_pair.h"

#include "cpu_relax.h"

namespace fcmnet {

SpinPair::SpinPair(double spin_us) : spin_(std::chrono::duration<double, std::micro>(spin_us)) {
  thread_ = std::thread([this] { loop(); });
}

SpinPair::~SpinPair() {
  stop_.store(true);
  post();
  thread_.join();
}

void SpinPair::run(const std::function<void(int)>& fn) {
  fn_ = &fn;
  error_ = nullptr;
  const uint64_t g = post();
  std::exception_ptr mine;
  try {
    fn(0);
  } catch (...) {
    mine = std::current_exception();
  }
  // The helper's half takes about as long as ours: spin, then yield if it was descheduled.
  for (int i = 0; done_.load(std::memory_order_acquire) != g; ++i) {
    if (i < 100000)
      cpuRelax();
    else
      std::this_thread::yield();
  }
  fn_ = nullptr;
  if (mine) std::rethrow_exception(mine);
  if (error_) std::rethrow_exception(error_);
}

uint64_t SpinPair::post() {
  const uint64_t g = gen_.fetch_add(1) + 1;  // seq_cst: ordered before the load of sleeping_
  if (sleeping_.load()) {
    std::lock_guard<std::mutex> lock(mu_);
    cv_.notify_one();
  }
  return g;
}

void SpinPair::loop() {
  uint64_t seen = 0;
  for (;;) {
    uint64_t g = gen_.load(std::memory_order_acquire);
    if (g == seen) {
      const auto until = std::chrono::steady_clock::now() + spin_;
      for (int i = 0; (g = gen_.load(std::memory_order_acquire)) == seen; ++i) {
        cpuRelax();
        if ((i & 63) == 63 && std::chrono::steady_clock::now() > until) break;
      }
      if (g == seen) {
        std::unique_lock<std::mutex> lock(mu_);
        sleeping_.store(true);  // seq_cst: ordered before the load of gen_ in the predicate
        cv_.wait(lock, [&] { return gen_.load() != seen; });
        sleeping_.store(false);
        g = gen_.load(std::memory_order_acquire);
      }
    }
    seen = g;
    if (stop_.load()) return;
    try {
      (*fn_)(1);
    } catch (...) {
      error_ = std::current_exception();
    }
    done_.store(g, std::memory_order_release);
  }
}

}  // namespace fcmnet
