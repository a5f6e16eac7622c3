// The cost of team authentication (fcmnet/core/team_auth.h) per channel message: encoding +
// tagging (the sender), encoding + verifying (the receiver), and both, for a real-valued message
// of the reference model (H = 64: 2 x 64 floats) and a binarized one (20 bits in 3 bytes).
//   cmake --build build --target bench_auth && build/devel/lib/fcmnet/bench_auth
// Counter bytes_added: what a tag adds to a message on the wire (uint8[] mac: a 4-byte length and
// 32 bytes; an untagged message carries the 4-byte length only).
#include <benchmark/benchmark.h>

#include "fcmnet/core/team_auth.h"

namespace {

using fcmnet::ChainMessage;

ChainMessage message(int hidden, bool binarized) {
  ChainMessage m;
  m.episode = 12345;
  m.step = 17;
  m.channel = 2;
  m.sender = 1;
  m.receiver = 3;
  m.position = 2;
  if (binarized) {
    m.payload.bits = {0xa5, 0x3c, 0x0f};
  } else {
    for (int k = 0; k < hidden; ++k) {
      m.payload.h.push_back(0.01f * k - 0.3f);
      m.payload.c.push_back(-0.02f * k + 1.0f);
    }
  }
  return m;
}

void setCounters(benchmark::State& state, const ChainMessage& m) {
  state.counters["bytes_added"] = static_cast<double>(fcmnet::kAuthTagBytes);
  state.counters["encoded_bytes"] = static_cast<double>(fcmnet::encodeChainMessage(m).size());
  state.counters["msgs/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}

void BM_Tag(benchmark::State& state) {
  const fcmnet::TeamKey key = fcmnet::randomTeamKey();
  ChainMessage m = message(static_cast<int>(state.range(0)), state.range(1) != 0);
  for (auto _ : state) {
    fcmnet::tagChainMessage(key, m);
    benchmark::DoNotOptimize(m.mac.data());
  }
  setCounters(state, m);
}

void BM_Verify(benchmark::State& state) {
  const fcmnet::TeamKey key = fcmnet::randomTeamKey();
  ChainMessage m = message(static_cast<int>(state.range(0)), state.range(1) != 0);
  fcmnet::tagChainMessage(key, m);
  for (auto _ : state) {
    const bool ok = fcmnet::verifyChainMessage(key, m);
    benchmark::DoNotOptimize(ok);
    if (!ok) state.SkipWithError("a valid tag did not verify");
  }
  setCounters(state, m);
}

/// One hop: the sender tags, the receiver verifies.
void BM_TagAndVerify(benchmark::State& state) {
  const fcmnet::TeamKey key = fcmnet::randomTeamKey();
  ChainMessage m = message(static_cast<int>(state.range(0)), state.range(1) != 0);
  for (auto _ : state) {
    fcmnet::tagChainMessage(key, m);
    const bool ok = fcmnet::verifyChainMessage(key, m);
    benchmark::DoNotOptimize(ok);
  }
  setCounters(state, m);
}

// Args: hidden size, binarized.
BENCHMARK(BM_Tag)->ArgNames({"H", "bits"})->Args({64, 0})->Args({64, 1});
BENCHMARK(BM_Verify)->ArgNames({"H", "bits"})->Args({64, 0})->Args({64, 1});
BENCHMARK(BM_TagAndVerify)->ArgNames({"H", "bits"})->Args({64, 0})->Args({64, 1});

}  // namespace

BENCHMARK_MAIN();
