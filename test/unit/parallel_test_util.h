#pragma once
// A ParallelFor for the tests of the parallel routines: the chunks run on `threads` std::threads
// (chunk c on thread c mod threads) — another split than BatchRunner::runChunks — so that a
// routine whose result depends on which chunk ran where, or on chunk order, shows it.

#include <thread>
#include <vector>

#include "fcmnet/core/parallel_for.h"

namespace fcmnet::test {

inline ParallelFor threadedFor(int threads) {
  return [threads](int chunks, const std::function<void(int)>& body) {
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t)
      pool.emplace_back([&, t] {
        for (int c = t; c < chunks; c += threads) body(c);
      });
    for (auto& th : pool) th.join();
  };
}

/// The chunks on this thread in reverse order (a routine that needs chunk order shows it).
inline ParallelFor reversedFor() {
  return [](int chunks, const std::function<void(int)>& body) {
    for (int c = chunks - 1; c >= 0; --c) body(c);
  };
}

}  // namespace fcmnet::test
