#pragma once
/// @file bench_util.h
/// Timing helpers shared by the benchmarks (header-only; the benchmarks are
/// single files).
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <vector>

#include "fcmnet/core/random.h"
#include "fcmnet/core/robot_step.h"

namespace fcmnet::bench {

using Clock = std::chrono::steady_clock;

/// CPU time of the calling thread [s]: excludes time the thread waits for a core (this machine's
/// 2 cores are shared, so wall time alone over-states single-thread latency under load).
inline double threadCpu() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

/// The q-quantile (0..1) of v, nearest rank (0 for an empty v).
inline double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

inline void fill(std::vector<float>& v, uint64_t seed) {
  Rng r(seed);
  for (float& x : v) x = static_cast<float>(r.uniform(-1, 1));
}

/// Steps per timed block of timeTeamSteps: reading the thread-CPU clock is a system call here
/// (~4-5 us on this VM), so timing every step would add ~9 us to it.
constexpr int kTeamBlock = 50;

/// Per-step times [s] of team steps, one entry per timed block (block time / kTeamBlock).
struct StepTimes {
  std::vector<double> cpu, wall;
};

/// Runs `warmup + blocks` blocks of kTeamBlock greedy team steps of `team` on the observations
/// `obs` (team.run with keys {1, 1, step}, no loss, the self-memory carried from step to step,
/// starting at zero) and times the last `blocks` of them.
inline StepTimes timeTeamSteps(TeamForward& team, const ModelConfig& cfg,
                               const std::vector<float>& obs, int blocks, int warmup) {
  const size_t mem = size_t(cfg.num_agents) * cfg.hidden;
  std::vector<float> mh(mem), mc(mem), nh(mem), nc(mem),
      logits(size_t(cfg.num_agents) * cfg.num_actions);
  StepTimes out;
  for (int blk = 0; blk < warmup + blocks; ++blk) {
    const auto t0 = Clock::now();
    const double c0 = threadCpu();
    for (int j = 0; j < kTeamBlock; ++j) {
      const int i = blk * kTeamBlock + j;
      team.run(obs.data(), mh.data(), mc.data(), {1, 1, uint64_t(i)}, false, false, logits.data(),
               nh.data(), nc.data());
      std::swap(mh, nh);
      std::swap(mc, nc);
    }
    const double c1 = threadCpu();
    const auto t1 = Clock::now();
    if (blk >= warmup) {
      out.cpu.push_back((c1 - c0) / kTeamBlock);
      out.wall.push_back(std::chrono::duration<double>(t1 - t0).count() / kTeamBlock);
    }
  }
  return out;
}

}  // namespace fcmnet::bench
