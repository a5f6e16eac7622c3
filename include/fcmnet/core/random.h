#pragma once
/// @file random.h
/// Deterministic random numbers shared by the arena, the model and training.
///
/// Two kinds of randomness:
/// - `Rng`: a sequential generator (xoshiro256**, seeded through splitmix64). Same seed -> same
///   stream on every platform (no std:: distributions, whose output is implementation-defined).
/// - `counterUniform(seed, a, b, c, d)`: a counter-based draw, a pure function of its key. Used for
///   everything random inside the actor (message-loss mask, random channel order, binarization
///   noise), so that a distributed robot, the rollout and the training forward all derive the same
///   value from (seed, arena/episode, step, channel, position) without sending it around.

#include <cmath>
#include <cstdint>

namespace fcmnet {

/// splitmix64 finaliser: a bijective 64-bit mixer.
inline uint64_t mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

/// Hash of a key of up to five 64-bit words (order matters).
inline uint64_t counterHash(uint64_t seed, uint64_t a = 0, uint64_t b = 0, uint64_t c = 0,
                            uint64_t d = 0) {
  uint64_t h = mix64(seed ^ 0x6A09E667F3BCC908ULL);
  h = mix64(h ^ a);
  h = mix64(h ^ (b + 0x3C6EF372FE94F82BULL));
  h = mix64(h ^ (c + 0xA54FF53A5F1D36F1ULL));
  h = mix64(h ^ (d + 0x510E527FADE682D1ULL));
  return h;
}

/// Uniform double in [0, 1) with 53 random bits.
inline double toUnit(uint64_t x) {
  return static_cast<double>(x >> 11) * 0x1.0p-53;
}

/// Counter-based uniform draw in [0, 1): a pure function of the key.
inline double counterUniform(uint64_t seed, uint64_t a = 0, uint64_t b = 0, uint64_t c = 0,
                             uint64_t d = 0) {
  return toUnit(counterHash(seed, a, b, c, d));
}

/// xoshiro256** sequential generator.
class Rng {
 public:
  explicit Rng(uint64_t seed = 0) { reseed(seed); }

  void reseed(uint64_t seed) {
    uint64_t z = seed;
    for (auto& s : s_) {
      z += 0x9E3779B97F4A7C15ULL;
      uint64_t x = z;
      x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
      x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
      s = x ^ (x >> 31);
    }
  }

  uint64_t next() {
    const uint64_t result = rotl(s_[1] * 5, 7) * 9;
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

  /// Uniform in [0, 1).
  double uniform() { return toUnit(next()); }
  /// Uniform in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  /// Uniform integer in [0, n), n > 0 (unbiased, Lemire's method).
  uint64_t uniformInt(uint64_t n) {
    uint64_t x = next();
    __uint128_t m = static_cast<__uint128_t>(x) * n;
    uint64_t l = static_cast<uint64_t>(m);
    if (l < n) {
      const uint64_t t = (0 - n) % n;
      while (l < t) {
        x = next();
        m = static_cast<__uint128_t>(x) * n;
        l = static_cast<uint64_t>(m);
      }
    }
    return static_cast<uint64_t>(m >> 64);
  }
  /// Standard normal (Box-Muller, no caching so the stream position is simple to reason about).
  double normal() {
    double u1 = uniform();
    while (u1 <= 0.0) u1 = uniform();
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }

  /// Full state, for checkpoints.
  const uint64_t* state() const { return s_; }
  void setState(const uint64_t* s) {
    for (int i = 0; i < 4; ++i) s_[i] = s[i];
  }

 private:
  static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  uint64_t s_[4];
};

}  // namespace fcmnet
