// Arena throughput: steps/s of one Arena and of VecArena with 1, 16 and 256 arenas (n = 5), and
// the share of the time spent inside Bullet's btDiscreteDynamicsWorld::stepSimulation.
//   cmake --build build --target bench_arena && build/devel/lib/fcmnet/bench_arena
// Counters: arena_steps/s (one arena advancing one step), robot_steps/s (x n), per CPU second of
// the calling thread (per wall-clock second for the 2-thread run, UseRealTime); bullet_share (wall
// time inside stepSimulation / wall time of the loop, x threads; with the arena's profiling switch
// on, which adds two clock reads per arena step). On a shared machine compare CPU time columns too.
#include <benchmark/benchmark.h>

#include <btBulletDynamicsCommon.h>

#include <chrono>
#include <memory>
#include <vector>

#include "fcmnet/core/random.h"
#include "fcmnet/sim/oracle.h"
#include "fcmnet/sim/vec_arena.h"

namespace {

using fcmnet::Rng;
using fcmnet::sim::ArenaOptions;
using fcmnet::sim::VecArena;

/// A fixed table of random joint actions, cycled through (no RNG cost inside the timed loop).
std::vector<int> actionTable(int rows, int width, uint64_t seed) {
  Rng rng(seed);
  std::vector<int> t(size_t(rows) * width);
  for (auto& a : t) a = int(rng.uniformInt(fcmnet::sim::kNumActions));
  return t;
}

ArenaOptions options(const std::string& preset, int n) {
  ArenaOptions o;
  o.preset = preset;
  o.num_agents = n;
  return o;
}

void runVec(benchmark::State& state, const std::string& preset, int n, bool profile) {
  const int E = int(state.range(0)), threads = int(state.range(1));
  VecArena vec(options(preset, n), E, 1, threads);
  for (int r = 0; r < E; ++r) vec.arena(r).setProfiling(profile);
  const int rows = 256;
  const std::vector<int> table = actionTable(rows, E * n, 7);
  int64_t k = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (auto _ : state) {
    vec.step(&table[size_t(k % rows) * E * n]);
    benchmark::DoNotOptimize(vec.observations());
    ++k;
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  state.counters["arena_steps/s"] = benchmark::Counter(double(k) * E, benchmark::Counter::kIsRate);
  state.counters["robot_steps/s"] =
      benchmark::Counter(double(k) * E * n, benchmark::Counter::kIsRate);
  if (profile) {
    double bullet = 0;
    for (int r = 0; r < E; ++r) bullet += vec.arena(r).bulletSeconds();
    // Bullet wall time summed over arenas, over the loop's wall time x threads.
    state.counters["bullet_share"] = bullet / (wall * threads);
  }
}

void BM_VecArena(benchmark::State& state) {
  runVec(state, "reference", 5, false);
}
void BM_VecArenaProfiled(benchmark::State& state) {
  runVec(state, "reference", 5, true);
}
void BM_VecArenaContacts(benchmark::State& state) {
  runVec(state, "bullet_contacts", 5, false);
}
void BM_VecArenaContactsProfiled(benchmark::State& state) {
  runVec(state, "bullet_contacts", 5, true);
}

// One Arena without the VecArena buffers: step + observations + states of all robots.
void BM_ArenaStepObs(benchmark::State& state) {
  const int n = int(state.range(0));
  fcmnet::sim::Arena arena(options("reference", n), 1);
  const int rows = 256;
  const std::vector<int> table = actionTable(rows, n, 7);
  std::vector<float> obs(fcmnet::sim::obsDim(n) * n), st(fcmnet::sim::stateDim(n) * n);
  int64_t k = 0;
  for (auto _ : state) {
    const auto r = arena.step(&table[size_t(k % rows) * n]);
    if (r.done) arena.reset();
    for (int i = 0; i < n; ++i) {
      arena.observation(i, &obs[i * fcmnet::sim::obsDim(n)]);
      arena.criticState(i, &st[i * fcmnet::sim::stateDim(n)]);
    }
    benchmark::DoNotOptimize(obs.data());
    ++k;
  }
  state.counters["arena_steps/s"] = benchmark::Counter(double(k), benchmark::Counter::kIsRate);
}

// The oracle's decision for a team (n robots).
void BM_OracleActions(benchmark::State& state) {
  const int n = int(state.range(0));
  fcmnet::sim::Arena arena(options("reference", n), 1);
  std::vector<int> a(n);
  for (auto _ : state) {
    fcmnet::sim::oracleActions(arena, a.data());
    benchmark::DoNotOptimize(a.data());
  }
}

// The docs/design.md §8 anchor: a plain btDiscreteDynamicsWorld with n default sphere bodies (no
// gravity, default pools and flags, collision detection on), one stepSimulation(0.1, 0) per
// iteration.
void BM_BareBulletWorld(benchmark::State& state) {
  const int n = int(state.range(0));
  btDefaultCollisionConfiguration config;
  btCollisionDispatcher dispatcher(&config);
  btDbvtBroadphase broadphase;
  btSequentialImpulseConstraintSolver solver;
  btDiscreteDynamicsWorld world(&dispatcher, &broadphase, &solver, &config);
  world.setGravity(btVector3(0, 0, 0));
  btSphereShape sphere(0.05f);
  std::vector<std::unique_ptr<btRigidBody>> bodies;
  for (int i = 0; i < n; ++i) {
    btVector3 inertia;
    sphere.calculateLocalInertia(1, inertia);
    bodies.push_back(std::make_unique<btRigidBody>(
        btRigidBody::btRigidBodyConstructionInfo(1, nullptr, &sphere, inertia)));
    btTransform t;
    t.setIdentity();
    t.setOrigin(btVector3(0.3f * i, 0, 0));
    bodies.back()->setWorldTransform(t);
    bodies.back()->setActivationState(DISABLE_DEACTIVATION);
    world.addRigidBody(bodies.back().get());
  }
  int64_t k = 0;
  for (auto _ : state) {
    for (auto& b : bodies) b->applyCentralForce(btVector3((k & 1) ? 5.f : -5.f, 0, 0));
    world.stepSimulation(0.1f, 0);
    ++k;
  }
  for (auto& b : bodies) world.removeRigidBody(b.get());
  state.counters["steps/s"] = benchmark::Counter(double(k), benchmark::Counter::kIsRate);
}

// Construction of one arena (a Bullet world with n bodies).
void BM_ArenaConstruct(benchmark::State& state) {
  for (auto _ : state) {
    fcmnet::sim::Arena arena(options("reference", 5), 1);
    benchmark::DoNotOptimize(&arena);
  }
}

}  // namespace

BENCHMARK(BM_VecArena)
    ->ArgNames({"E", "threads"})
    ->Args({1, 1})
    ->Args({16, 1})
    ->Args({256, 1})
    ->Args({256, 2});
BENCHMARK(BM_VecArenaProfiled)
    ->ArgNames({"E", "threads"})
    ->Args({1, 1})
    ->Args({16, 1})
    ->Args({256, 1});
BENCHMARK(BM_VecArena)->ArgNames({"E", "threads"})->Args({256, 2})->UseRealTime();
BENCHMARK(BM_VecArenaContacts)->ArgNames({"E", "threads"})->Args({16, 1});
BENCHMARK(BM_VecArenaContactsProfiled)->ArgNames({"E", "threads"})->Args({16, 1});
BENCHMARK(BM_ArenaStepObs)->ArgName("n")->Arg(2)->Arg(5)->Arg(8)->Arg(16);
BENCHMARK(BM_OracleActions)->ArgName("n")->Arg(5);
BENCHMARK(BM_BareBulletWorld)->ArgName("n")->Arg(5);
BENCHMARK(BM_ArenaConstruct);
BENCHMARK_MAIN();
