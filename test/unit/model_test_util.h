#pragma once
// Helpers shared by the model's tests (test_model_*) and test_auth_weights_signing.
#include <cmath>
#include <utility>
#include <vector>

#include "fcmnet/core/actor_model.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/model_config.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/random.h"

namespace fcmnet::test {

/// A small config that keeps finite-difference checks fast.
inline ModelConfig smallConfig(Variant variant = Variant::kFcmnet, int n = 3) {
  ModelConfig c;
  c.variant = variant;
  c.num_agents = n;
  c.hidden = 4;
  c.actor_embed = 6;
  c.critic_embed = 7;
  return c;
}

template <typename T>
inline void fillUniform(T* p, size_t n, uint64_t seed, double lo = -1.0, double hi = 1.0) {
  Rng rng(seed);
  for (size_t i = 0; i < n; ++i) p[i] = static_cast<T>(rng.uniform(lo, hi));
}

/// An actor with its init's weights plus a deterministic ripple (0.1·sin(0.37·i)), larger than the
/// init's so that every path matters numerically.
inline ActorModel perturbedActor(const ModelConfig& c, uint64_t seed) {
  Parameters<float> p(actorSpec(c).layout());
  initParameters(actorSpec(c), p, seed);
  for (size_t i = 0; i < p.size(); ++i) p.data()[i] += 0.1f * std::sin(float(i) * 0.37f);
  return ActorModel(c, std::move(p));
}

/// Relative error with a floor, as used by the gradient checks.
inline double relErr(double a, double b, double floor = 1e-3) {
  return std::abs(a - b) / std::max({std::abs(a), std::abs(b), floor});
}

}  // namespace fcmnet::test

/// Each test_model_*.cpp is its own executable (catkin_add_gtest links gtest without gtest_main).
#define FCMNET_GTEST_MAIN                   \
  int main(int argc, char** argv) {         \
    ::testing::InitGoogleTest(&argc, argv); \
    return RUN_ALL_TESTS();                 \
  }
