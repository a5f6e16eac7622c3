#pragma once
/// @file shuffle.h
/// The engine's random numbers: the package's generator (fcmnet::Rng, core/random.h:
/// xoshiro256** seeded through splitmix64, Lemire's unbiased bounded integers; header-only, so
/// fcmnet_smac still links nothing of the core) and the Fisher-Yates shuffle of a tick's acting
/// order on it. Same seed -> same stream on every platform (no std:: distributions).

#include <cstdint>

#include "fcmnet/core/random.h"

namespace fcmnet::smac {

using Rng = fcmnet::Rng;

/// splitmix64's finaliser (a bijective 64-bit mixer): the engine's episode seeds.
inline uint64_t splitmix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// Fisher-Yates shuffle of v[0..n) drawn from `rng` (i from n-1 down to 1 swaps with
/// uniformInt(i + 1)).
template <typename T>
void shuffle(Rng& rng, T* v, int n) {
  for (int i = n - 1; i > 0; --i) {
    const int j = static_cast<int>(rng.uniformInt(static_cast<uint64_t>(i) + 1));
    const T tmp = v[i];
    v[i] = v[j];
    v[j] = tmp;
  }
}

}  // namespace fcmnet::smac
