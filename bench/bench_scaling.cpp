// Scaling benchmark (a small harness; no Google Benchmark needed), docs/design.md §7:
//   for each team size n: one team step (TeamForward: centralized, actor only, one sample) and
//   one rollout inference step of E arenas (BatchRunner forward of actor + critic over E samples,
//   as the trainer's collect loop does), median over repeats, with the FLOPs executed.
// The communication layer is n channels of n cells per step (n² cells), so the team step grows
// roughly with n² at large n.
// Usage: bench_scaling [--quick] [--robots 2,3,5,8,12,16] [--arenas 16] [--threads 2]
// Prints one row per n and `RESULT scaling_<n>_<key> <value>` lines for bench/run.
#include <time.h>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

#include "bench_util.h"
#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/random.h"
#include "fcmnet/core/robot_step.h"

using namespace fcmnet;
using bench::Clock;
using bench::fill;
using bench::median;
using bench::threadCpu;

namespace {

/// Forward FLOPs over B samples (multiply-adds x 2; first cells of the chains skipped), as
/// bench_model counts them.
double forwardFlops(const NetworkSpec& s, int B) {
  const double R = double(B) * s.n, H = s.hidden, E = s.embed, G = 4 * H, F = s.headIn();
  return 2 * R * E * s.in_dim + 2 * R * s.numCells() * G * E + 2 * R * G * H +
         2.0 * B * s.numChannels() * (s.n - 1) * G * H + 2 * R * F * s.out;
}

std::vector<int> parseList(const std::string& s) {
  std::vector<int> out;
  std::stringstream ss(s);
  std::string tok;
  while (std::getline(ss, tok, ',')) out.push_back(std::atoi(tok.c_str()));
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  std::vector<int> robots = {2, 3, 5, 8, 12, 16};
  int arenas = 16, threads = 2;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--quick") {
      quick = true;
    } else if (a == "--robots" && i + 1 < argc) {
      robots = parseList(argv[++i]);
    } else if (a == "--arenas" && i + 1 < argc) {
      arenas = std::atoi(argv[++i]);
    } else if (a == "--threads" && i + 1 < argc) {
      threads = std::atoi(argv[++i]);
    } else {
      std::fprintf(stderr,
                   "usage: bench_scaling [--quick] [--robots 2,3,5,8,12,16] [--arenas 16] "
                   "[--threads 2]\n");
      return 2;
    }
  }
  std::printf(
      "== Scaling: team step (n robots, actor only, one sample; thread CPU) and rollout "
      "inference (%d arenas, actor + critic, %d threads; wall) ==\n",
      arenas, threads);
  std::printf("%4s %12s %12s %10s %12s %14s %16s %12s\n", "n", "team_us", "team_wall_us", "MFLOP",
              "GFLOP/s", "rollout_us", "rollout_eigen_us", "us/robot");
  for (int n : robots) {
    ModelConfig cfg;
    cfg.num_agents = n;
    cfg.validate();
    const NetworkSpec as = actorSpec(cfg), cs = criticSpec(cfg);
    const int H = cfg.hidden, A = cfg.num_actions;

    // Team step.
    Parameters<float> p(as.layout());
    initParameters(as, p, 1);
    ActorModel model(cfg, std::move(p));
    TeamForward team(model);
    std::vector<float> obs(size_t(n) * cfg.obsDim());
    fill(obs, 3);
    const int steps = (quick ? 1000 : 5000) * 5 / std::max(5, n);
    // the first block warms up
    const bench::StepTimes times =
        bench::timeTeamSteps(team, cfg, obs, (steps + 50) / bench::kTeamBlock - 1, 1);
    const std::vector<double>&tc = times.cpu, &tw = times.wall;
    const double team_us = median(tc) * 1e6, team_wall = median(tw) * 1e6;
    const double mflop = forwardFlops(as, 1) / 1e6;

    // Rollout inference of E arenas: actor (stochastic) + critic forward, as Trainer::collect.
    Parameters<float> pa(as.layout()), pc(cs.layout());
    initParameters(as, pa, 1);
    initParameters(cs, pc, 2);
    BatchRunner<float> ra(as, arenas, std::min(threads, arenas)),
        rc(cs, arenas, std::min(threads, arenas));
    const size_t R = size_t(arenas) * n;
    std::vector<float> o(R * cfg.obsDim()), st(R * cfg.stateDim()), ah(R * H), ac(R * H), ch(R * H),
        cc(R * H), lg(R * A), val(R), nah(R * H), nac(R * H), nch(R * H), ncc(R * H);
    fill(o, 4);
    fill(st, 5);
    std::vector<StepKey> keys(arenas);
    std::vector<float> pka(pa.size()), pkc(pc.size());
    ra.network().makePacked(pa.data(), pka.data());
    rc.network().makePacked(pc.data(), pkc.data());
    // Two ways, interleaved step by step (the load drifts): as the collector runs it (weights
    // packed once per rollout for the small-batch kernel, batch-invariant) and with Eigen's GEMM
    // (which packs every weight matrix on every call; what the collector did before).
    std::vector<double> tr, tr_eigen;
    const int rsteps = (quick ? 200 : 1000) * 5 / std::max(5, n);
    for (int i = 0; i < 2 * (rsteps + 20); ++i) {
      const bool packed = i % 2 == 0;
      for (int e = 0; e < arenas; ++e) keys[e] = {1, uint64_t(e), uint64_t(i / 2)};
      const auto t0 = Clock::now();
      ForwardArgs<float> fa;
      fa.batch = arenas;
      fa.input = o.data();
      fa.mem_h = ah.data();
      fa.mem_c = ac.data();
      fa.keys = keys.data();
      fa.stochastic = true;
      fa.head = lg.data();
      fa.new_mem_h = nah.data();
      fa.new_mem_c = nac.data();
      fa.packed = packed ? pka.data() : nullptr;
      fa.packed_batch_invariant = true;
      ra.forward(pa.data(), fa);
      ForwardArgs<float> fc = fa;
      fc.input = st.data();
      fc.mem_h = ch.data();
      fc.mem_c = cc.data();
      fc.stochastic = false;
      fc.head = val.data();
      fc.new_mem_h = nch.data();
      fc.new_mem_c = ncc.data();
      fc.packed = packed ? pkc.data() : nullptr;
      rc.forward(pc.data(), fc);
      const auto t1 = Clock::now();
      if (i >= 40)
        (packed ? tr : tr_eigen).push_back(std::chrono::duration<double>(t1 - t0).count());
      std::swap(ah, nah);
      std::swap(ac, nac);
      std::swap(ch, nch);
      std::swap(cc, ncc);
    }
    const double roll_us = median(tr) * 1e6, roll_eigen_us = median(tr_eigen) * 1e6;
    std::printf("%4d %12.2f %12.2f %10.2f %12.1f %14.1f %16.1f %12.2f\n", n, team_us, team_wall,
                mflop, mflop / team_us * 1e3, roll_us, roll_eigen_us, team_us / n);
    std::printf("RESULT scaling_%d_team_us %.3f\n", n, team_us);
    std::printf("RESULT scaling_%d_team_wall_us %.3f\n", n, team_wall);
    std::printf("RESULT scaling_%d_mflop %.4f\n", n, mflop);
    std::printf("RESULT scaling_%d_rollout_us %.3f\n", n, roll_us);
    std::printf("RESULT scaling_%d_rollout_eigen_us %.3f\n", n, roll_eigen_us);
    std::fflush(stdout);
  }
  return 0;
}
