#pragma once
/// @file batch_runner.h
/// A batched forward/backward of one Network split over a fixed number of threads (training,
/// rollout collection, evaluation), with a pool of worker threads started once (worker_pool.h).

#include <functional>
#include <memory>
#include <vector>

#include "fcmnet/core/network.h"
#include "fcmnet/core/parallel_for.h"
#include "fcmnet/core/worker_pool.h"

namespace fcmnet {

/// A batched forward/backward split over a fixed number of threads: samples are cut into
/// `threads` contiguous chunks; each chunk has its own workspace and gradient buffer; gradients are
/// reduced in chunk order (split by parameter range over the same threads). Deterministic for a
/// fixed thread count. The `threads - 1` helper threads are started once per thread count and
/// shared by every runner of that count in the process; they wait for work between calls
/// (starting threads on every call cost milliseconds per rollout step on a loaded machine), and
/// runChunks lends them to other work between forward and backward calls.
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
  /// The forward of samples [b0, b0 + nb) of `args` (whose batch is args.batch) on this calling
  /// thread, with slot `slot`'s workspace (0 <= slot < threads(), nb <= the slot's share of
  /// max_batch): what forward() runs as chunk `slot`. Lets one runChunks run do several
  /// networks' forwards per chunk (the rollout's actor, critic and teacher: one hand-off per step
  /// instead of one per network). Each slot is to be used by one thread at a time.
  void forwardSlice(const T* params, const ForwardArgs<T>& args, int b0, int nb, int slot);
  void backward(const T* params, const BackwardArgs<T>& args);

  /// Runs body(c) for c = 0..chunks-1 on this runner's threads and returns when all have run:
  /// with T = min(threads, chunks), thread t (the calling thread is t = 0) runs chunks
  /// [t·chunks/T, (t+1)·chunks/T) in increasing order; the first exception in thread order is
  /// rethrown. Called from inside a chunk, or while another thread's run holds the shared
  /// helpers, it runs all its chunks in order on the calling thread instead.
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
  std::vector<T> recon_sums_;         // per chunk: BackwardArgs::codec_recon_sum
  std::vector<T> noise_sums_;         // per chunk: BackwardArgs::codec_noise_sum
  std::shared_ptr<WorkerPool> pool_;  // shared by the runners of one thread count
};

extern template class BatchRunner<float>;
extern template class BatchRunner<double>;

}  // namespace fcmnet
