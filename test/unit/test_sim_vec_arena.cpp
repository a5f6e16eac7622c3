// Vectorized arenas: seeding seed + 100 r, buffers, auto-reset, records, threads.
#include <gtest/gtest.h>

#include <cstring>
#include <stdexcept>
#include <vector>

#include "fcmnet/core/random.h"
#include "fcmnet/sim/vec_arena.h"

namespace fcmnet::sim {
namespace {

std::vector<int> randomActions(Rng& rng, int count) {
  std::vector<int> a(count);
  for (auto& x : a) x = int(rng.uniformInt(kNumActions));
  return a;
}

// Arena r of VecArena(seed) behaves exactly like Arena(seed + 100 r); the buffers hold its
// observations, states and rewards in [E][n][dim] order.
TEST(VecArena, ArenaRIsSeededSeedPlus100R) {
  ArenaOptions o;
  o.max_steps = 40;  // resets inside the run
  o.goal_teleport_prob = 0.02;
  const int E = 3, n = o.num_agents, od = obsDim(n), sd = stateDim(n);
  VecArena vec(o, E, 7);
  std::vector<std::unique_ptr<Arena>> ref;
  for (int r = 0; r < E; ++r) ref.push_back(std::make_unique<Arena>(o, 7 + 100 * r));
  Rng rng(1);
  std::vector<float> obs(od), st(sd);
  for (int t = 0; t < 200; ++t) {
    const std::vector<int> a = randomActions(rng, E * n);
    vec.step(a.data());
    for (int r = 0; r < E; ++r) {
      const StepResult res = ref[r]->step(a.data() + r * n);
      ASSERT_EQ(vec.dones()[r], res.done);
      for (int i = 0; i < n; ++i) ASSERT_EQ(vec.rewards()[r * n + i], float(ref[r]->rewards()[i]));
      if (res.done) ref[r]->reset();
      for (int i = 0; i < n; ++i) {
        ref[r]->observation(i, obs.data());
        ref[r]->criticState(i, st.data());
        ASSERT_EQ(0, std::memcmp(obs.data(), vec.observations() + (r * n + i) * od, od * 4));
        ASSERT_EQ(0, std::memcmp(st.data(), vec.states() + (r * n + i) * sd, sd * 4));
      }
      ASSERT_EQ(vec.episodeId(r), (uint64_t(r) << 32) | ref[r]->episode());
      ASSERT_EQ(vec.stepCount(r), ref[r]->stepCount());
    }
  }
  EXPECT_EQ(vec.arena(2).seed(), 207u);
  EXPECT_EQ(vec.arena(0).episode(), 5u);  // 200 steps, time-outs at 40
}

// Episodes end together at max_steps: records, dones, ids, the new episode's observation, and
// the terminal observation of the old one.
TEST(VecArena, AutoResetAndRecords) {
  ArenaOptions o;
  o.max_steps = 5;
  o.goal_teleport_prob = 0.0;
  const int E = 4, n = o.num_agents, od = obsDim(n);
  VecArena vec(o, E, 11);
  const std::vector<int> noop(E * n, 0);
  for (int t = 0; t < 4; ++t) {
    vec.step(noop.data());
    EXPECT_TRUE(vec.finished().empty());
    for (int r = 0; r < E; ++r) EXPECT_EQ(vec.dones()[r], 0);
  }
  // Expected states at the end of episode 0 and the start of episode 1.
  std::vector<float> last(size_t(E) * n * od), first(size_t(E) * n * od);
  for (int r = 0; r < E; ++r) {
    Arena a(o, 11 + 100 * r);
    for (int t = 0; t < 5; ++t) a.step(noop.data());
    for (int i = 0; i < n; ++i) a.observation(i, &last[(r * n + i) * od]);
    a.reset();
    for (int i = 0; i < n; ++i) a.observation(i, &first[(r * n + i) * od]);
  }
  vec.step(noop.data());
  ASSERT_EQ(vec.finished().size(), size_t(E));
  for (int r = 0; r < E; ++r) {
    const auto& rec = vec.finished()[r];
    EXPECT_EQ(rec.arena, r);
    EXPECT_EQ(rec.episode, 0u);
    EXPECT_EQ(rec.length, 5);
    EXPECT_FALSE(rec.success);
    EXPECT_LT(rec.mean_return, 0.0);  // the step penalty alone makes it negative
    EXPECT_EQ(vec.dones()[r], 1);
    EXPECT_EQ(vec.timeouts()[r], 1);
    EXPECT_EQ(vec.stepCount(r), 0);
    EXPECT_EQ(vec.episodeId(r), (uint64_t(r) << 32) | 1u);
  }
  EXPECT_EQ(0, std::memcmp(first.data(), vec.observations(), first.size() * 4));
  EXPECT_EQ(0, std::memcmp(last.data(), vec.terminalObservations(), last.size() * 4));
  vec.step(noop.data());
  EXPECT_TRUE(vec.finished().empty());
  for (int r = 0; r < E; ++r) EXPECT_EQ(vec.dones()[r], 0);
}

// Mean return of a record = sum over steps of the mean reward, recomputed from the buffer.
TEST(VecArena, RecordReturnMatchesRewards) {
  ArenaOptions o;
  o.max_steps = 30;
  VecArena vec(o, 2, 3);
  const int n = o.num_agents;
  Rng rng(5);
  std::vector<double> ret(2, 0.0);
  for (int t = 0; t < 30; ++t) {
    vec.step(randomActions(rng, 2 * n).data());
    for (int r = 0; r < 2; ++r)
      for (int i = 0; i < n; ++i) ret[r] += vec.rewards()[r * n + i] / double(n);
  }
  ASSERT_EQ(vec.finished().size(), 2u);
  for (int r = 0; r < 2; ++r) EXPECT_NEAR(vec.finished()[r].mean_return, ret[r], 1e-4);
}

// Any number of threads gives bitwise the same results.
void threadsCase(const char* preset) {
  ArenaOptions o;
  o.preset = preset;
  o.max_steps = 50;
  o.goal_teleport_prob = 0.05;
  const int E = 13, n = o.num_agents;
  VecArena one(o, E, 99, 1), four(o, E, 99, 4), many(o, E, 99, 32);
  EXPECT_EQ(four.numThreads(), 4);
  EXPECT_EQ(many.numThreads(), E);
  Rng rng(8);
  size_t records = 0;
  for (int t = 0; t < 300; ++t) {
    const std::vector<int> a = randomActions(rng, E * n);
    one.step(a.data());
    four.step(a.data());
    many.step(a.data());
    for (const VecArena* v : {&four, &many}) {
      ASSERT_EQ(
          0, std::memcmp(one.observations(), v->observations(), size_t(E) * n * one.obsDim() * 4));
      ASSERT_EQ(0, std::memcmp(one.states(), v->states(), size_t(E) * n * one.stateDim() * 4));
      ASSERT_EQ(0, std::memcmp(one.rewards(), v->rewards(), size_t(E) * n * 4));
      ASSERT_EQ(0, std::memcmp(one.dones(), v->dones(), E));
      ASSERT_EQ(one.finished().size(), v->finished().size());
    }
    records += one.finished().size();
  }
  EXPECT_GT(records, size_t(E));
}

TEST(VecArena, ThreadsDoNotChangeResults) {
  for (const char* preset : {"reference", "bullet_contacts"}) {
    SCOPED_TRACE(preset);
    threadsCase(preset);
  }
}

TEST(VecArena, ResetAll) {
  VecArena vec(ArenaOptions(), 2, 1);
  Rng rng(1);
  for (int t = 0; t < 3; ++t) vec.step(randomActions(rng, 10).data());
  vec.resetAll();
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(vec.stepCount(r), 0);
    EXPECT_EQ(vec.arena(r).episode(), 1u);
    EXPECT_EQ(vec.dones()[r], 0);
  }
  std::vector<float> obs(obsDim(5));
  vec.arena(1).observation(3, obs.data());
  EXPECT_EQ(0, std::memcmp(obs.data(), vec.observations() + (5 + 3) * obsDim(5), obs.size() * 4));
}

TEST(VecArena, Validation) {
  EXPECT_THROW(VecArena(ArenaOptions(), 0, 1), std::invalid_argument);
  EXPECT_THROW(VecArena(ArenaOptions(), 2, 1, 0), std::invalid_argument);
  ArenaOptions bad;
  bad.num_agents = 20;
  EXPECT_THROW(VecArena(bad, 2, 1), std::invalid_argument);
  VecArena vec(ArenaOptions(), 3, 1, 2);
  std::vector<int> a(15, 0);
  a[2 * 5 + 4] = 9;
  try {
    vec.step(a.data());
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("arena 2 robot 4 = 9"), std::string::npos) << msg;
  }
  for (int r = 0; r < 3; ++r) EXPECT_EQ(vec.stepCount(r), 0);  // nothing moved
}

}  // namespace

// saveState / restoreState: a VecArena restored from another's state mid-run (episodes ending,
// goals teleporting) continues bit-exactly, into a VecArena built with another seed; bad bytes are
// rejected without a crash.
TEST(VecArena, RestoredStateContinuesBitExactly) {
  ArenaOptions o;
  o.max_steps = 30;
  o.goal_teleport_prob = 0.05;
  const int E = 3, n = o.num_agents, od = obsDim(n), sd = stateDim(n);
  VecArena a(o, E, 11);
  Rng rng(5);
  for (int t = 0; t < 47; ++t) a.step(randomActions(rng, E * n).data());
  const std::string state = a.saveState();
  VecArena b(o, E, 999);  // another seed: everything comes from the state
  b.restoreState(state);
  EXPECT_EQ(0, std::memcmp(a.observations(), b.observations(), sizeof(float) * E * n * od));
  EXPECT_EQ(0, std::memcmp(a.states(), b.states(), sizeof(float) * E * n * sd));
  int dones = 0;
  for (int t = 0; t < 80; ++t) {
    const auto act = randomActions(rng, E * n);
    a.step(act.data());
    b.step(act.data());
    ASSERT_EQ(0, std::memcmp(a.observations(), b.observations(), sizeof(float) * E * n * od))
        << "step " << t;
    ASSERT_EQ(0, std::memcmp(a.states(), b.states(), sizeof(float) * E * n * sd));
    ASSERT_EQ(0, std::memcmp(a.rewards(), b.rewards(), sizeof(float) * E * n));
    ASSERT_EQ(0, std::memcmp(a.dones(), b.dones(), E));
    for (int r = 0; r < E; ++r) {
      ASSERT_EQ(a.episodeId(r), b.episodeId(r));
      ASSERT_EQ(a.stepCount(r), b.stepCount(r));
      dones += a.dones()[r];
    }
  }
  EXPECT_GT(dones, 0) << "the run should cross episode ends";
  EXPECT_EQ(a.saveState(), b.saveState());
  // Rejections: truncated, wrong arena count, wrong team size, corrupted magic.
  EXPECT_THROW(b.restoreState(state.substr(0, state.size() - 1)), std::invalid_argument);
  EXPECT_THROW(b.restoreState(""), std::invalid_argument);
  VecArena two(o, 2, 1);
  EXPECT_THROW(two.restoreState(state), std::invalid_argument);
  ArenaOptions o3 = o;
  o3.num_agents = 3;
  VecArena small(o3, E, 1);
  EXPECT_THROW(small.restoreState(state), std::invalid_argument);
  std::string bad = state;
  bad[12] ^= 0x5a;  // inside arena 0's magic (after the 8-byte header and its 4-byte length)
  EXPECT_THROW(b.restoreState(bad), std::invalid_argument);
}

}  // namespace fcmnet::sim

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
