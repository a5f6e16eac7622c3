#pragma once
/// @file batch_runner.h
/// A batched forward/backward of one Network split over a fixed number of threads (training,
/// rollout collection, evaluation), with a pool of worker threads started once.

#include <functional>
#include <memory>
#include <vector>

#include "fcmnet/core/network.h"
#include "fcmnet/core/parallel_for.h"

namespace fcmnet {

namespace detail {
class WorkerPool;  // persistent worker threads of one BatchRunner (batch_runner.cpp)
}

/// A batched forward/backward split over a fixed number of threads: samples are cut into
/// `threads` contiguous chunks; each chunk has its own workspace and gradient buffer; gradients are
/// reduced in chunk order (split by parameter range over the same threads). Deterministic for a
/// fixed thread count. The `threads - 1` helper threads are started once, in the constructor, and
/// wait for work between calls (starting threads on every call cost milliseconds per rollout step
/// on a loaded machine); runChunks lends them to other work between forward and backward calls.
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

  /// Runs body(c) for c = 0..chunks-1 on this runner's threads and returns when all have run:
  /// with T = min(threads, chunks), thread t (the calling thread is t = 0) runs chunks
  /// [t·chunks/T, (t+1)·chunks/T) in increasing order; the first exception in thread order is
  /// rethrown. Not to be called from inside a chunk, nor from two threads at once.
  void runChunks(int chunks, const std::function<void(int)>& body);
  /// runChunks as a ParallelFor (it refers to this runner: keep the runner where it is).
  ParallelFor chunkRunner() {
    return [this](int chunks, const std::function<void(int)>& body) { runChunks(chunks, body); };
  }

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
