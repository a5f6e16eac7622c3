#pragma once
/// @file batch_runner.h
/// A batched forward/backward of one Network split over a fixed number of threads (training,
/// rollout collection, evaluation), with a pool of worker threads started once.

#include <memory>
#include <vector>

#include "fcmnet/core/network.h"

namespace fcmnet {

namespace detail {
class WorkerPool;  // persistent worker threads of one BatchRunner (batch_runner.cpp)
}

/// A batched forward/backward split over a fixed number of threads: samples are cut into
/// `threads` contiguous chunks; each chunk has its own workspace and gradient buffer; gradients are
/// reduced in chunk order. Deterministic for a fixed thread count. The `threads - 1` helper
/// threads are started once, in the constructor, and wait for work between calls (starting
/// threads on every call cost milliseconds per rollout step on a loaded machine).
template <typename T>
class BatchRunner {
 public:
  BatchRunner(const NetworkSpec& spec, int max_batch, int threads);
  ~BatchRunner();
  BatchRunner(BatchRunner&&);
  BatchRunner& operator=(BatchRunner&&);
  int threads() const { return threads_; }
  const Network<T>& network() const { return net_; }
  void forward(const T* params, const ForwardArgs<T>& args);
  void backward(const T* params, const BackwardArgs<T>& args);

 private:
  Network<T> net_;
  int threads_;
  int batch_ = 0;
  std::vector<std::unique_ptr<Workspace<T>>> ws_;
  std::vector<std::vector<T>> grads_;
  std::vector<int> begin_;
  std::vector<T> recon_sums_;  // per chunk: BackwardArgs::codec_recon_sum
  std::vector<T> noise_sums_;  // per chunk: BackwardArgs::codec_noise_sum
  std::unique_ptr<detail::WorkerPool> pool_;
};

extern template class BatchRunner<float>;
extern template class BatchRunner<double>;

}  // namespace fcmnet
