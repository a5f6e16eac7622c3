// Model benchmark (a small harness printing ratios; no Google Benchmark needed):
//   1. GEMM roofline: Eigen float GEMM at the model's shapes (20480x192x256, 20480x320x256),
//      1 and 2 threads (rows split), the same kernel the model uses.
//   2. Team forward latency (n = 5, actor only, one sample), median.
//   3. Batched forward+backward of actor + critic at minibatch 4096 (x 5 robots), 1 and 2
//      threads: time, achieved GFLOP/s (FLOPs actually executed) and the ratio to the roofline;
//      then forward+backward+Adam (both networks' Adam steps, as one minibatch of an update).
//   4. Small-GEMM roofline: one team step's W_ih product (n rows x embed -> (n+1)·4H), 1 thread.
//   5. (--kernels) Our small kernel against Eigen's GEMM at every product shape of the batched
//      forward+backward (the minibatch's rows), 1 thread: the measurement behind the choice of
//      kernel for large batches (lstm_kernels.h).
// Usage: bench_model [--quick] [--fwdbwd-only] [--kernels] [--batch B] [--threads T]
//        bench_model --flops N [--critic same|nocomm]   (the FLOPs per sample at n = N, and exit)
//   --fwdbwd-only: only the roofline and section 3 (for profiling the training kernels).
//   --kernels: only section 5.  --batch: the minibatch of sections 3 and 5 (default 4096).
//   --threads: the largest thread count of sections 1 and 3 (default 2; 1: single thread only).
// Besides the human-readable lines it prints `RESULT <key> <value>` lines (read by bench/run).
#include <time.h>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "bench_util.h"
#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/random.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/train/optim.h"
#include "lstm_kernels.h"  // src/model: the model's internal kernels

using namespace fcmnet;
using bench::Clock;
using bench::fill;
using bench::median;
using bench::quantile;
using bench::threadCpu;

namespace {

double seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

double best(const std::vector<double>& v) {
  return *std::min_element(v.begin(), v.end());
}

/// GFLOP/s of C[M][N] = A[M][K] · W[N][K]^T with rows split over `threads`: Eigen's GEMM, or
/// (`ours`) our small kernel on weights packed once (kernels::gemmSmallT, which the batched
/// forward and the input-gradient products now use: faster than Eigen's at these shapes).
double gemmRoofline(int M, int K, int N, int threads, int reps, bool ours = false) {
  std::vector<float> a(size_t(M) * K), w(size_t(N) * K), c(size_t(M) * N), wp(w.size());
  fill(a, 1);
  fill(w, 2);
  kernels::packWeights<float>(w.data(), N, K, wp.data());
  auto part = [&](int t) {
    const int r0 = int(int64_t(M) * t / threads), r1 = int(int64_t(M) * (t + 1) / threads);
    if (ours)
      kernels::gemmSmallT<float>(r1 - r0, N, K, a.data() + size_t(r0) * K, K, wp.data(),
                                 c.data() + size_t(r0) * N, N, false);
    else
      kernels::gemmNT<float>(r1 - r0, N, K, a.data() + size_t(r0) * K, K, w.data(), K,
                             c.data() + size_t(r0) * N, N, false);
  };
  std::vector<double> times;
  for (int rep = 0; rep < reps + 1; ++rep) {
    const auto t0 = Clock::now();
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(part, t);
    part(0);
    for (auto& th : pool) th.join();
    if (rep > 0) times.push_back(seconds(t0, Clock::now()));  // first run warms up
  }
  return 2.0 * M * K * N / best(times) / 1e9;  // best: the least disturbed run
}

/// GFLOP/s of one small product C[M][N] = A[M][K]·W[N][K]^T (a team step's shape), median of
/// many calls on one thread (thread CPU time: waiting for a core does not count).
double smallGemm(int M, int K, int N, int calls) {
  std::vector<float> a(size_t(M) * K), w(size_t(N) * K), c(size_t(M) * N);
  fill(a, 1);
  fill(w, 2);
  std::vector<double> t;
  for (int i = 0; i < calls + 100; ++i) {
    const double c0 = threadCpu();
    kernels::gemmNT<float>(M, N, K, a.data(), K, w.data(), K, c.data(), N, false);
    if (i >= 100) t.push_back(threadCpu() - c0);
  }
  return 2.0 * M * K * N / median(t) / 1e9;
}

/// FLOPs of one forward and one backward (multiply-adds x 2) of a network over B samples.
void countFlops(const NetworkSpec& s, int B, double& fwd, double& bwd) {
  const double R = double(B) * s.n, H = s.hidden, E = s.embed, G = 4 * H, F = s.headIn();
  const double cells = s.numCells();
  const double enc = 2 * R * E * s.in_dim;
  const double wih = 2 * R * cells * G * E;
  const double mem = 2 * R * G * H;
  const double chan = 2.0 * B * s.numChannels() * (s.n - 1) * G * H;  // first cell skipped
  const double codec = s.bits > 0 ? 2.0 * B * s.numChannels() * (s.n - 1) *
                                        (2 * H * H + H * s.bits + s.bits * H + H * 2 * H)
                                  : 0.0;
  const double comm = s.variant == Variant::kCommnet ? 2 * R * H * (E + H) * s.commnet_rounds : 0.0;
  const double head = 2 * R * F * s.out;
  fwd = enc + wih + mem + chan + codec + comm + head;
  bwd = enc + 2 * (wih + mem + chan + codec + comm + head);  // no input gradient of the encoder
}

/// Seconds of the best of `reps` calls of fn (after one warm-up call).
template <typename F>
double bestTime(int reps, F&& fn) {
  std::vector<double> t;
  for (int rep = 0; rep < reps + 1; ++rep) {
    const auto t0 = Clock::now();
    fn();
    if (rep > 0) t.push_back(seconds(t0, Clock::now()));
  }
  return best(t);
}

/// Section 5: every product of one batched forward+backward of the default model at minibatch B,
/// our small kernel (weights packed once for C = A·W^T, as the forward does; packed on every call
/// for C = A·W, as gemmNN does) against Eigen's GEMM, 1 thread, interleaved per shape.
void kernelShapes(const ModelConfig& cfg, int B, int reps) {
  const int n = cfg.num_agents, R = B * n, H = cfg.hidden, G = 4 * H, cells = n + 1;
  const int F = (n + 1) * H, Ea = cfg.actor_embed, Ec = cfg.critic_embed;
  struct Shape {
    const char* name;
    bool nn;  // C = A·W (input gradient) instead of C = A·W^T
    int m, n, k;
    bool acc;
  };
  const Shape shapes[] = {
      {"actor encoder      fwd", false, R, Ea, cfg.actorInDim(), false},
      {"critic encoder     fwd", false, R, Ec, cfg.stateDim(), false},
      {"actor W_ih         fwd", false, R, cells * G, Ea, false},
      {"critic W_ih        fwd", false, R, cells * G, Ec, false},
      {"memory W_hh        fwd", false, R, G, H, true},
      {"channel W_hh       fwd", false, B, G, H, false},
      {"actor head         fwd", false, R, cfg.num_actions, F, false},
      {"critic head        fwd", false, R, 1, F, false},
      {"actor d head_in    bwd", true, R, F, cfg.num_actions, false},
      {"channel dh         bwd", true, B, H, G, false},
      {"memory d mem_h     bwd", true, R, H, G, false},
      {"actor dx           bwd", true, R, Ea, cells * G, false},
      {"critic dx          bwd", true, R, Ec, cells * G, false},
  };
  std::printf("\n== Product shapes of a batched forward+backward at minibatch %d, 1 thread ==\n",
              B);
  double sum_ours = 0, sum_eigen = 0;
  for (const Shape& s : shapes) {
    std::vector<float> a(size_t(s.m) * s.k), w(size_t(s.n) * s.k), wp(w.size()),
        c(size_t(s.m) * s.n);
    fill(a, 11);
    fill(w, 12);
    fill(c, 13);
    if (!s.nn) kernels::packWeights<float>(w.data(), s.n, s.k, wp.data());
    auto eigen = [&] {
      if (s.nn) {  // W [k][n]
        kernels::CMapS<float> am(a.data(), s.m, s.k, Eigen::OuterStride<>(s.k));
        kernels::CMapS<float> wm(w.data(), s.k, s.n, Eigen::OuterStride<>(s.n));
        kernels::MapS<float> cm(c.data(), s.m, s.n, Eigen::OuterStride<>(s.n));
        cm.noalias() = am * wm;
      } else {
        kernels::gemmNT<float>(s.m, s.n, s.k, a.data(), s.k, w.data(), s.k, c.data(), s.n, s.acc);
      }
    };
    auto ours = [&] {
      if (s.nn) kernels::packColumns<float>(w.data(), s.k, s.n, s.n, wp.data());
      kernels::gemmSmallT<float>(s.m, s.n, s.k, a.data(), s.k, wp.data(), c.data(), s.n, s.acc);
    };
    double te = 1e30, to = 1e30;
    for (int round = 0; round < 2; ++round) {  // interleaved: Eigen, ours, Eigen, ours
      te = std::min(te, bestTime(reps, eigen));
      to = std::min(to, bestTime(reps, ours));
    }
    const double flop = 2.0 * s.m * s.n * s.k;
    sum_ours += to;
    sum_eigen += te;
    std::printf(
        "%s  %6d x %4d -> %4d%s: Eigen %7.3f ms %5.1f GFLOP/s  ours %7.3f ms %5.1f GFLOP/s  "
        "ours/Eigen time %.2f\n",
        s.name, s.m, s.k, s.n, s.acc ? " (acc)" : "      ", te * 1e3, flop / te / 1e9, to * 1e3,
        flop / to / 1e9, to / te);
  }
  std::printf("all shapes: Eigen %.2f ms  ours %.2f ms  ours/Eigen time %.2f\n", sum_eigen * 1e3,
              sum_ours * 1e3, sum_ours / sum_eigen);
  std::printf("RESULT kernels_ours_over_eigen %.3f\n", sum_ours / sum_eigen);
}

const char* simdPath() {
#if defined(__AVX512F__)
  return "AVX-512";
#elif defined(__AVX2__) && defined(__FMA__)
  return "AVX2+FMA (no AVX-512)";
#else
  return "neither AVX-512 nor AVX2+FMA";
#endif
}

}  // namespace

int main(int argc, char** argv) {
  bool quick = false, fwdbwd_only = false, kernels_only = false;
  int batch = 4096, max_threads = 2;
  int flops_robots = 0;         // --flops N: only the FLOPs per sample of a team of N robots
  std::string critic = "same";  // --critic same|nocomm (with --flops): model.critic_variant
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--quick") {
      quick = true;
    } else if (a == "--fwdbwd-only") {
      fwdbwd_only = true;
    } else if (a == "--kernels") {
      kernels_only = true;
    } else if ((a == "--batch" || a == "--threads") && i + 1 < argc) {
      (a == "--batch" ? batch : max_threads) = std::atoi(argv[++i]);
    } else if (a == "--flops" && i + 1 < argc) {
      flops_robots = std::atoi(argv[++i]);
    } else if (a == "--critic" && i + 1 < argc) {
      critic = argv[++i];
    } else {
      std::fprintf(stderr,
                   "bench_model: unknown argument '%s' (known: --quick, --fwdbwd-only, --kernels, "
                   "--batch B, --threads T, --flops N, --critic same|nocomm)\n",
                   a.c_str());
      return 2;
    }
  }
  if (critic != "same" && critic != "nocomm") {
    std::fprintf(stderr, "bench_model: --critic '%s': must be same or nocomm\n", critic.c_str());
    return 2;
  }
  if (flops_robots != 0) {
    // The training loop's FLOPs per sample (one team step) at another team size, for bench/run's
    // FLOP limit of its n = 8 and n = 16 rows; the critic as model.critic_variant makes it.
    if (flops_robots < 2 || flops_robots > 16) {
      std::fprintf(stderr, "bench_model: --flops %d: the team size must be 2..16\n", flops_robots);
      return 2;
    }
    ModelConfig c;
    c.num_agents = flops_robots;
    c.validate();
    NetworkSpec as = actorSpec(c), cs = criticSpec(c);
    if (critic == "nocomm") cs.variant = Variant::kNocomm;
    double fa, ba, fc, bc;
    countFlops(as, 1, fa, ba);
    countFlops(cs, 1, fc, bc);
    std::printf("n=%d critic=%s: FLOPs per sample: fwd %.0f, fwd+bwd %.0f\n", flops_robots,
                critic.c_str(), fa + fc, fa + ba + fc + bc);
    std::printf("RESULT fwd_flop_per_sample %.1f\nRESULT fwdbwd_flop_per_sample %.1f\n", fa + fc,
                fa + ba + fc + bc);
    return 0;
  }
  if (batch < 1 || max_threads < 1 || max_threads > 2) {
    std::fprintf(stderr, "bench_model: --batch must be >= 1 and --threads 1 or 2\n");
    return 2;
  }
  const int reps = quick ? 2 : 4;
  std::printf("compiled for: %s\n", simdPath());
  if (kernels_only) {
    kernelShapes(ModelConfig{}, batch, reps);
    return 0;
  }
  std::printf("== GEMM roofline (Eigen float, C = A·W^T) ==\n");
  double roof[3] = {0, 0, 0};
  for (int threads = 1; threads <= max_threads; ++threads) {
    const double g1 = gemmRoofline(20480, 192, 256, threads, reps);
    const double g2 = gemmRoofline(20480, 320, 256, threads, reps);
    roof[threads] = 0.5 * (g1 + g2);
    std::printf("threads=%d  20480x192x256: %6.1f GFLOP/s  20480x320x256: %6.1f GFLOP/s\n", threads,
                g1, g2);
    std::printf("RESULT roofline_%dt_gflops %.2f\n", threads, roof[threads]);
    const double o1 = gemmRoofline(20480, 192, 256, threads, reps, true);
    const double o2 = gemmRoofline(20480, 320, 256, threads, reps, true);
    std::printf("threads=%d  our kernel (gemmSmallT): %6.1f / %6.1f GFLOP/s (%.2fx Eigen)\n",
                threads, o1, o2, 0.5 * (o1 + o2) / roof[threads]);
    std::printf("RESULT ours_roofline_%dt_gflops %.2f\n", threads, 0.5 * (o1 + o2));
  }

  ModelConfig cfg;
  if (!fwdbwd_only) {
    std::printf("\n== Team forward, n=%d, actor only, one sample ==\n", cfg.num_agents);
    {
      const NetworkSpec as = actorSpec(cfg);
      Parameters<float> p(as.layout());
      initParameters(as, p, 1);
      ActorModel model(cfg, std::move(p));
      TeamForward team(model);
      const int n = cfg.num_agents;
      std::vector<float> obs(n * cfg.obsDim());
      fill(obs, 3);
      const bench::StepTimes times =
          bench::timeTeamSteps(team, cfg, obs, (quick ? 2000 : 20000) / bench::kTeamBlock, 0);
      const std::vector<double>& tc = times.cpu;
      std::vector<double> s = times.wall;
      std::sort(s.begin(), s.end());
      double fwd, bwd;
      countFlops(as, 1, fwd, bwd);
      std::printf(
          "wall: median %.2f us  p10 %.2f us  p90 %.2f us (over blocks of %d steps);  thread CPU: "
          "median %.2f us  (%.2f MFLOP; target <= 30 us)\n",
          s[s.size() / 2] * 1e6, s[s.size() / 10] * 1e6, s[s.size() * 9 / 10] * 1e6,
          bench::kTeamBlock, median(tc) * 1e6, fwd / 1e6);
      const int cells = as.numCells() * 4 * as.hidden;
      const double small = smallGemm(n, as.embed, cells, quick ? 2000 : 10000);
      std::printf(
          "small-GEMM roofline (%dx%d -> %d, 1 thread): %.1f GFLOP/s; the team step's %.2f MFLOP "
          "at it: %.2f us\n",
          n, as.embed, cells, small, fwd / 1e6, fwd / small / 1e3);
      std::printf("RESULT team_cpu_us %.3f\nRESULT team_wall_us %.3f\nRESULT team_mflop %.4f\n",
                  median(tc) * 1e6, s[s.size() / 2] * 1e6, fwd / 1e6);
      std::printf("RESULT small_roofline_gflops %.2f\n", small);

      if (max_threads >= 2) {
        // The same steps with the cells split over two threads (TeamForward threads = 2): wall time
        // (the calling thread spins while the helper finishes, so its CPU time is about its wall).
        TeamForward team2(model, 2);
        const bench::StepTimes t2 =
            bench::timeTeamSteps(team2, cfg, obs, (quick ? 2000 : 20000) / bench::kTeamBlock, 2);
        std::printf(
            "2 threads (cells split): wall median %.2f us  p90 %.2f us;  calling thread CPU median "
            "%.2f us (target <= 30 us)\n",
            median(t2.wall) * 1e6, quantile(t2.wall, 0.9) * 1e6, median(t2.cpu) * 1e6);
        std::printf("RESULT team2_wall_us %.3f\nRESULT team2_cpu_us %.3f\n", median(t2.wall) * 1e6,
                    median(t2.cpu) * 1e6);
      }
    }

    std::printf("\n== Per-robot step (RobotStep: begin, 5 channels, finish), one robot ==\n");
    {
      const NetworkSpec as = actorSpec(cfg);
      Parameters<float> p(as.layout());
      initParameters(as, p, 1);
      ActorModel model(cfg, std::move(p));
      RobotStep robot(model, 2);
      std::vector<float> obs(cfg.obsDim());
      fill(obs, 3);
      WireMessage in;
      in.h.assign(cfg.hidden, 0.1f);
      in.c.assign(cfg.hidden, -0.1f);
      constexpr int kBlock = bench::kTeamBlock;  // blocks of steps, as the team step above
      std::vector<double> tc;
      for (int blk = 0; blk < (quick ? 2000 : 20000) / kBlock; ++blk) {
        const double c0 = threadCpu();
        for (int j = 0; j < kBlock; ++j) {
          robot.begin(obs.data(), {1, 1, uint64_t(blk * kBlock + j)});
          for (int k = 0; k < cfg.num_agents; ++k)
            robot.runChannel(k, robot.position(k) == 0 ? nullptr : &in);
          robot.finish(true);
        }
        tc.push_back((threadCpu() - c0) / kBlock);
      }
      std::printf("thread CPU: median %.2f us per robot step (compute only, no transport)\n",
                  median(tc) * 1e6);
      std::printf("RESULT robot_step_us %.3f\n", median(tc) * 1e6);
    }

  }  // !fwdbwd_only
  std::printf("\n== Batched forward+backward, minibatch %d x %d robots, actor + critic ==\n", batch,
              cfg.num_agents);
  const int B = batch;
  const NetworkSpec as = actorSpec(cfg), cs = criticSpec(cfg);
  Parameters<float> pa(as.layout()), pc(cs.layout());
  initParameters(as, pa, 1);
  initParameters(cs, pc, 2);
  const int n = cfg.num_agents, R = B * n, H = cfg.hidden;
  std::vector<float> obs(size_t(R) * cfg.obsDim()), st(size_t(R) * cfg.stateDim()),
      mh(size_t(R) * H), mc(size_t(R) * H), logits(size_t(R) * 5), values(R), dl(size_t(R) * 5),
      dv(R), ga(pa.size()), gc(pc.size());
  fill(obs, 4);
  fill(st, 5);
  fill(mh, 6);
  fill(mc, 7);
  fill(dl, 8);
  fill(dv, 9);
  std::vector<StepKey> keys(B);
  for (int b = 0; b < B; ++b) keys[b] = {1, uint64_t(b), uint64_t(b)};
  double fa, ba, fc, bc;
  countFlops(as, B, fa, ba);
  countFlops(cs, B, fc, bc);
  std::printf("FLOPs executed: actor fwd %.2f G, critic fwd %.2f G, fwd+bwd total %.2f G\n",
              fa / 1e9, fc / 1e9, (fa + ba + fc + bc) / 1e9);
  // Per sample (one team step of n robots), for bench/run's FLOP limit of the training loop:
  // an update runs fwd+bwd per sample and epoch, the rollout one forward per sample.
  std::printf("RESULT fwd_flop_per_sample %.1f\nRESULT fwdbwd_flop_per_sample %.1f\n",
              (fa + fc) / B, (fa + ba + fc + bc) / B);
  for (int threads = 1; threads <= max_threads; ++threads) {
    BatchRunner<float> ra(as, B, threads), rc(cs, B, threads);
    std::vector<double> tf, tb, tad;
    train::Adam adam_a(pa.size(), train::AdamOptions{}), adam_c(pc.size(), train::AdamOptions{});
    std::vector<float> pa2(pa.data(), pa.data() + pa.size()), pc2(pc.data(), pc.data() + pc.size());
    double roof_here = 0;  // the roofline re-measured between the model runs (shared machine)
    double ours_here = 0;  // the same with our kernel
    for (int rep = 0; rep < (quick ? 2 : 3) + 1; ++rep) {
      if (rep > 0) {
        roof_here = std::max(roof_here, 0.5 * (gemmRoofline(20480, 192, 256, threads, 1) +
                                               gemmRoofline(20480, 320, 256, threads, 1)));
        ours_here = std::max(ours_here, 0.5 * (gemmRoofline(20480, 192, 256, threads, 1, true) +
                                               gemmRoofline(20480, 320, 256, threads, 1, true)));
      }
      const auto t0 = Clock::now();
      ForwardArgs<float> a;
      a.batch = B;
      a.input = obs.data();
      a.mem_h = mh.data();
      a.mem_c = mc.data();
      a.keys = keys.data();
      a.head = logits.data();
      ra.forward(pa.data(), a);
      ForwardArgs<float> c = a;
      c.input = st.data();
      c.head = values.data();
      rc.forward(pc.data(), c);
      const auto t1 = Clock::now();
      BackwardArgs<float> g;
      g.d_head = dl.data();
      g.grad = ga.data();
      ra.backward(pa.data(), g);
      BackwardArgs<float> gv;
      gv.d_head = dv.data();
      gv.grad = gc.data();
      rc.backward(pc.data(), gv);
      const auto t2 = Clock::now();
      // Adam on copies (the model runs keep the same weights); lr tiny, gradients as computed.
      adam_a.step(pa2.data(), ga.data(), 1e-9);
      adam_c.step(pc2.data(), gc.data(), 1e-9);
      const auto t3 = Clock::now();
      if (rep > 0) {
        tf.push_back(seconds(t0, t1));
        tb.push_back(seconds(t1, t2));
        tad.push_back(seconds(t2, t3));
      }
    }
    const double f = best(tf), b = best(tb);  // best of the runs, as for the roofline
    const double gflops = (fa + ba + fc + bc) / (f + b) / 1e9;
    std::printf(
        "threads=%d  forward %.1f ms  backward %.1f ms  fwd+bwd %.1f ms  %.1f GFLOP/s  = %.0f%% of "
        "the roofline %.1f GFLOP/s measured between these runs (%.0f%% of the one above; "
        "target >= 90%%)\n",
        threads, f * 1e3, b * 1e3, (f + b) * 1e3, gflops, 100 * gflops / roof_here, roof_here,
        100 * gflops / roof[threads]);
    const double ad = best(tad);
    std::printf(
        "threads=%d  Adam (actor + critic, %zu params, single thread) %.2f ms; "
        "fwd+bwd+Adam %.1f ms\n",
        threads, pa.size() + pc.size(), ad * 1e3, (f + b + ad) * 1e3);
    std::printf("RESULT fwdbwd_%dt_s %.6f\nRESULT fwdbwd_%dt_gflops %.2f\n", threads, f + b,
                threads, gflops);
    std::printf(
        "threads=%d  against the faster of Eigen's GEMM and our kernel (%.1f GFLOP/s between "
        "the runs): %.0f%%\n",
        threads, std::max(roof_here, ours_here), 100 * gflops / std::max(roof_here, ours_here));
    std::printf("RESULT fwdbwd_%dt_roofline_here %.2f\n", threads, roof_here);
    std::printf("RESULT fwdbwd_%dt_best_roofline_here %.2f\n", threads,
                std::max(roof_here, ours_here));
    std::printf("RESULT adam_%dt_s %.6f\nRESULT update_%dt_s %.6f\n", threads, ad, threads,
                f + b + ad);
  }
  return 0;
}
