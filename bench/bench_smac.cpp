// Micromanagement engine throughput (docs/smac.md): agent steps per second of one smac::Env on
// one thread, random legal actions, on each of the seven maps of the FCMNet paper.
//   cmake --build build --target bench_smac && build/devel/lib/fcmnet/bench_smac [seconds per map]
// Two loops per map, each run for the given CPU time (default 2 s): "step" draws every agent's
// action from its mask (availActions) and steps; "+obs+state" also writes every agent's
// observation and the state after each step, as a training loop would. Episodes restart on their
// end (reset() is timed too). Rates are per CPU second of the calling thread (the machine is
// shared: wall time would count the waits for a core) and, for comparison, per wall second.
#include <time.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "fcmnet/smac/data.h"
#include "fcmnet/smac/env.h"

namespace {

using namespace fcmnet::smac;

double threadCpu() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

struct Rate {
  double cpu_steps_per_s = 0, wall_steps_per_s = 0;
  long steps = 0, episodes = 0;
};

Rate run(Env& env, double seconds, bool with_obs, uint64_t seed) {
  Rng rng(seed);
  std::vector<uint8_t> mask(size_t(env.numAgents() * env.numActions()));
  std::vector<int> actions(size_t(env.numAgents()));
  std::vector<float> obs(size_t(env.numAgents() * env.obsDim())), state(size_t(env.stateDim()));
  env.reset(seed);
  Rate r;
  float sink = 0;
  const double c0 = threadCpu();
  const auto w0 = std::chrono::steady_clock::now();
  double c = c0;
  while (c - c0 < seconds) {
    for (int k = 0; k < 64; ++k) {
      if (env.ended()) {
        env.reset();
        ++r.episodes;
      }
      env.availActions(mask.data());
      for (int a = 0; a < env.numAgents(); ++a) {
        const uint8_t* m = &mask[size_t(a * env.numActions())];
        int n = 0;
        for (int i = 0; i < env.numActions(); ++i) n += m[i];
        int pick = int(rng.uniformInt(uint64_t(n)));
        for (int i = 0; i < env.numActions(); ++i)
          if (m[i] && pick-- == 0) actions[size_t(a)] = i;
      }
      env.step(actions.data());
      if (with_obs) {
        env.observations(obs.data());
        env.state(state.data());
        sink += obs[0] + state[0];
      }
      ++r.steps;
    }
    c = threadCpu();
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  r.cpu_steps_per_s = double(r.steps) / (c - c0);
  r.wall_steps_per_s = double(r.steps) / wall;
  if (sink == 12345.678f) std::printf(" ");  // keeps the writes alive
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  const double seconds = argc > 1 ? std::atof(argv[1]) : 2.0;
  if (!(seconds > 0)) {
    std::fprintf(stderr, "usage: bench_smac [seconds per map and loop, > 0]\n");
    return 2;
  }
  const std::string dir = "config/smac";  // run from the repository root
  UnitCatalog units;
  try {
    units = loadUnits(dir + "/units.json");
  } catch (const DataError& e) {
    std::fprintf(stderr, "bench_smac: %s (run from the repository root)\n", e.what());
    return 1;
  }
  std::printf("smac::Env, one thread, random legal actions, %.1f s CPU per map and loop\n",
              seconds);
  std::printf("%-11s %6s %6s %13s %13s %9s %13s %9s\n", "map", "agents", "enemy", "step/s (cpu)",
              "step/s (wall)", "us/step", "+obs+state/s", "us/step");
  for (const std::string& name : paperMaps()) {
    const MapSpec map = loadMap(mapPath(dir, name), units);
    Env env(map, units, 1);
    const Rate plain = run(env, seconds, false, 7);
    const Rate full = run(env, seconds, true, 7);
    std::printf("%-11s %6d %6d %13.0f %13.0f %9.1f %13.0f %9.1f\n", name.c_str(), env.numAgents(),
                env.numEnemies(), plain.cpu_steps_per_s, plain.wall_steps_per_s,
                1e6 / plain.cpu_steps_per_s, full.cpu_steps_per_s, 1e6 / full.cpu_steps_per_s);
  }
  return 0;
}
