#pragma once
/// @file spin_pair.h
/// A caller and one helper thread that run the two halves of jobs of a few microseconds (the
/// two-thread TeamForward of robot_step.h: half of a team step's LSTM cells each).

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>

namespace fcmnet {

/// One helper thread for jobs of a few microseconds: run(fn) runs fn(1) on the helper and fn(0)
/// on the caller and returns when both are done (rethrowing either's exception, part 0's first).
/// The handoff is a shared counter the helper spins on (a condition variable's wake-up would
/// cost more than the job); after spin_us without a job the helper sleeps on a condition
/// variable until the next one. One caller at a time.
class SpinPair {
 public:
  explicit SpinPair(double spin_us);
  ~SpinPair();
  SpinPair(const SpinPair&) = delete;
  SpinPair& operator=(const SpinPair&) = delete;

  void run(const std::function<void(int)>& fn);

 private:
  uint64_t post();
  void loop();

  std::chrono::duration<double, std::micro> spin_;
  std::atomic<uint64_t> gen_{0}, done_{0};
  std::atomic<bool> sleeping_{false}, stop_{false};
  std::mutex mu_;
  std::condition_variable cv_;
  const std::function<void(int)>* fn_ = nullptr;
  std::exception_ptr error_;
  std::thread thread_;
};

}  // namespace fcmnet
