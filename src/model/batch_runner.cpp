#include "fcmnet/core/batch_runner.h"

#include <algorithm>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>

namespace fcmnet {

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
  if (threads > 1) pool_ = sharedWorkerPool(threads - 1);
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
