#pragma once
/// @file parallel_for.h
/// A handle on a set of threads that runs numbered chunks of work: the update's serial parts
/// (Adam, the gradient reduction and fills, the minibatch gather, the goal probe) run over the
/// threads of the trainer's BatchRunner (BatchRunner::chunkRunner) with it. Every use cuts its
/// work into chunks that write disjoint data and computes each element exactly as the serial code
/// does, so the result does not depend on how many threads ran the chunks.

#include <algorithm>
#include <cstddef>
#include <functional>

namespace fcmnet {

/// Runs body(c) for every c in [0, chunks) and returns when all have run; chunks may run on
/// several threads at once. An empty ParallelFor stands for the serial loop (parallelFor below).
using ParallelFor = std::function<void(int chunks, const std::function<void(int)>& body)>;

/// Runs body(c) for c in [0, chunks) with `pf`, or in order on this thread when `pf` is empty.
inline void parallelFor(const ParallelFor& pf, int chunks, const std::function<void(int)>& body) {
  if (chunks <= 0) return;
  if (!pf || chunks == 1) {
    for (int c = 0; c < chunks; ++c) body(c);
    return;
  }
  pf(chunks, body);
}

/// [0, n) cut into `chunks` contiguous ranges of about equal size, each a multiple of `align`
/// items long (but the last): fn(begin, end) for each non-empty one, with `pf`.
inline void parallelRanges(const ParallelFor& pf, size_t n, int chunks, size_t align,
                           const std::function<void(size_t, size_t)>& fn) {
  if (n == 0) return;
  align = std::max<size_t>(align, 1);
  const size_t blocks = (n + align - 1) / align;
  chunks = int(std::max<size_t>(1, std::min<size_t>(size_t(std::max(chunks, 1)), blocks)));
  parallelFor(pf, chunks, [&](int c) {
    const size_t b0 = blocks * size_t(c) / size_t(chunks);
    const size_t b1 = blocks * size_t(c + 1) / size_t(chunks);
    const size_t e = std::min(n, b1 * align);
    if (b0 * align < e) fn(b0 * align, e);
  });
}

}  // namespace fcmnet
