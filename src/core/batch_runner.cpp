#include "fcmnet/core/batch_runner.h"

#include <algorithm>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>

namespace fcmnet {

namespace detail {

/// `workers` threads started once; run(count, fn) calls fn(t) for t = 1..count-1 on worker t-1
/// and fn(0) on the calling thread, waits for all of them and rethrows the first exception in
/// chunk order. Chunk t always runs as fn(t), so results do not depend on which thread ran it.
class WorkerPool {
 public:
  explicit WorkerPool(int workers) {
    for (int w = 0; w < workers; ++w) threads_.emplace_back([this, w] { loop(w + 1); });
  }
  ~WorkerPool() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
      ++generation_;
    }
    wake_.notify_all();
    for (auto& th : threads_) th.join();
  }
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  void run(int count, const std::function<void(int)>& fn) {
    count = std::min(count, int(threads_.size()) + 1);
    errors_.assign(size_t(std::max(count, 1)), nullptr);
    {
      std::lock_guard<std::mutex> lock(mu_);
      fn_ = &fn;
      count_ = count;
      pending_ = count - 1;
      ++generation_;
    }
    if (count > 1) wake_.notify_all();
    try {
      fn(0);
    } catch (...) {
      errors_[0] = std::current_exception();
    }
    {
      std::unique_lock<std::mutex> lock(mu_);
      done_.wait(lock, [this] { return pending_ == 0; });
      fn_ = nullptr;
    }
    for (auto& e : errors_)
      if (e) std::rethrow_exception(e);
  }

 private:
  void loop(int t) {
    uint64_t seen = 0;
    for (;;) {
      const std::function<void(int)>* fn = nullptr;
      {
        std::unique_lock<std::mutex> lock(mu_);
        wake_.wait(lock, [&] { return generation_ != seen; });
        seen = generation_;
        if (stop_) return;
        if (t >= count_) continue;  // not needed this time (a smaller batch)
        fn = fn_;
      }
      try {
        (*fn)(t);
      } catch (...) {
        errors_[size_t(t)] = std::current_exception();
      }
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (--pending_ == 0) done_.notify_one();
      }
    }
  }

  std::vector<std::thread> threads_;
  std::mutex mu_;
  std::condition_variable wake_, done_;
  uint64_t generation_ = 0;
  bool stop_ = false;
  int count_ = 0, pending_ = 0;
  const std::function<void(int)>* fn_ = nullptr;
  std::vector<std::exception_ptr> errors_;
};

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
  if (threads > 1) pool_ = std::make_unique<detail::WorkerPool>(threads - 1);
}

template <typename T>
void BatchRunner<T>::forward(const T* params, const ForwardArgs<T>& args) {
  const int n = net_.spec().n, H = net_.spec().hidden, O = net_.spec().out;
  const int I = net_.spec().in_dim;
  batch_ = args.batch;
  const int T_ = std::min(threads_, std::max(1, batch_));
  for (int t = 0; t <= threads_; ++t) begin_[t] = t <= T_ ? int(int64_t(batch_) * t / T_) : batch_;
  auto chunk = [&](int t) {
    const int b0 = begin_[t], nb = begin_[t + 1] - b0;
    if (nb <= 0) return;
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
    net_.forward(params, a, *ws_[t]);
  };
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
