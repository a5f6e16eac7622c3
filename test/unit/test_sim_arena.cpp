// The Bullet arena (docs/design.md §3): dynamics against the closed form, rewards, layouts,
// termination, goal teleports, determinism, action and option validation, the contacts preset.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <vector>

#include "fcmnet/core/random.h"
#include "fcmnet/sim/arena.h"

namespace fcmnet::sim {
namespace {

const double kDir[kNumActions][2] = {{0, 0}, {-1, 0}, {1, 0}, {0, -1}, {0, 1}};

/// Options for long free runs: no success, no time-out, no teleports unless asked.
ArenaOptions freeRun(int n = 5) {
  ArenaOptions o;
  o.num_agents = n;
  o.max_steps = 100000000;
  o.success_radius_m = 1e-9;
  o.goal_teleport_prob = 0.0;
  return o;
}

std::vector<int> randomActions(Rng& rng, int n) {
  std::vector<int> a(n);
  for (auto& x : a) x = int(rng.uniformInt(kNumActions));
  return a;
}

struct Snapshot {
  std::vector<Vec2> pos, vel, goal;
};
Snapshot snapshot(const Arena& a) {
  Snapshot s;
  for (int i = 0; i < a.numAgents(); ++i) {
    s.pos.push_back(a.position(i));
    s.vel.push_back(a.velocity(i));
    s.goal.push_back(a.goal(i));
  }
  return s;
}

// Each Bullet step equals v' = 0.75 v + (F/m) dt, p' = p + v' dt applied to the previous state.
// (Damping after the impulse would be off by 0.25 * 0.5 = 0.125 in v; a second internal step or
// Bullet's (1 - d)^dt damping with d = 0.25 would be off by more than 1e-2.)
TEST(Arena, StepEqualsClosedFormFromPreviousState) {
  const ArenaOptions o = freeRun();
  Arena arena(o, 42);
  Rng rng(7);
  double worst = 0.0;
  for (int t = 0; t < 1000; ++t) {
    const Snapshot s = snapshot(arena);
    const std::vector<int> a = randomActions(rng, o.num_agents);
    arena.step(a.data());
    for (int i = 0; i < o.num_agents; ++i) {
      const Vec2 v = 0.75 * s.vel[i] + 5.0 / 1.0 * 0.1 * Vec2(kDir[a[i]][0], kDir[a[i]][1]);
      const Vec2 p = s.pos[i] + 0.1 * v;
      worst = std::max({worst, (arena.velocity(i) - v).cwiseAbs().maxCoeff(),
                        (arena.position(i) - p).cwiseAbs().maxCoeff()});
    }
  }
  EXPECT_LT(worst, 1e-5);
  EXPECT_EQ(arena.stepCount(), 1000);
}

// A whole trajectory against the closed form in double precision from the same initial state.
// btScalar is float here: every step rounds v' (|v| <= F dt / (m damping) = 2 m/s, 2 operations)
// and p' (2 operations) to float. The velocity error obeys e' <= 0.75 e + 2 u |v|max, so it stays
// below 8 u vmax; the position error grows by at most 2 u |p|max + dt (8 u vmax + u vmax) per step
// (u = 2^-24, unit roundoff). Summed over T steps that is the bound below (a worst case; the
// rounding errors mostly cancel, the observed error is ~100x smaller, which is checked loosely).
TEST(Arena, TrajectoryEqualsDoubleClosedFormWithinFloatRounding) {
  const ArenaOptions o = freeRun();
  Arena arena(o, 3);
  Rng rng(11);
  Snapshot ref = snapshot(arena);
  const double u = std::ldexp(1.0, -24), vmax = 2.0;
  double bound = 0.0, worst = 0.0, pmax = 0.0;
  const int T = 1000;
  for (int t = 0; t < T; ++t) {
    const std::vector<int> a = randomActions(rng, o.num_agents);
    arena.step(a.data());
    for (int i = 0; i < o.num_agents; ++i) {
      ref.vel[i] = 0.75 * ref.vel[i] + 0.5 * Vec2(kDir[a[i]][0], kDir[a[i]][1]);
      ref.pos[i] += 0.1 * ref.vel[i];
      pmax = std::max(pmax, ref.pos[i].cwiseAbs().maxCoeff());
      worst = std::max(worst, (arena.position(i) - ref.pos[i]).cwiseAbs().maxCoeff());
    }
    bound += 2 * u * pmax + 0.1 * 9 * u * vmax;
  }
  EXPECT_LT(worst, bound);
  EXPECT_LT(worst, 1e-4);  // observed: 5e-6 (random-walk accumulation of float rounding)
  RecordProperty("trajectory_error", std::to_string(worst));
  RecordProperty("trajectory_bound", std::to_string(bound));
}

// The velocity at rest stays exactly zero and a no-op keeps a robot in place.
TEST(Arena, NoopAtRestStaysPut) {
  Arena arena(freeRun(), 5);
  const Snapshot s = snapshot(arena);
  const std::vector<int> noop(5, 0);
  for (int t = 0; t < 10; ++t) arena.step(noop.data());
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(arena.position(i), s.pos[i]);
    EXPECT_EQ(arena.velocity(i), Vec2::Zero());
  }
}

// r_i = 0.8 (-(d_i(t) - d_i(t-1)) - 0.2) + 0.2 (-(1/n) sum_j d_j(t)), d_i(t-1) with the goal before
// this step's teleport; recomputed from the accessors, with frequent teleports.
TEST(Arena, RewardsEqualFormulaIncludingTeleportSteps) {
  for (int n : {2, 5, 7}) {
    ArenaOptions o = freeRun(n);
    o.goal_teleport_prob = 0.05;
    Arena arena(o, 100 + n);
    Rng rng(n);
    int teleport_steps = 0;
    for (int t = 0; t < 400; ++t) {
      const Snapshot s = snapshot(arena);
      const std::vector<int> a = randomActions(rng, n);
      arena.step(a.data());
      double sum = 0.0;
      std::vector<double> d(n);
      bool teleported = false;
      for (int i = 0; i < n; ++i) {
        d[i] = (arena.position(i) - arena.goal(i)).squaredNorm();
        sum += d[i];
        teleported = teleported || arena.goal(i) != s.goal[i];
        EXPECT_DOUBLE_EQ(arena.squaredDistance(i), d[i]);
      }
      teleport_steps += teleported;
      for (int i = 0; i < n; ++i) {
        const double d_prev = (s.pos[i] - s.goal[i]).squaredNorm();
        const double r = 0.8 * (-(d[i] - d_prev) - 0.2) + 0.2 * (-(sum / n));
        ASSERT_NEAR(arena.rewards()[i], r, 1e-12) << "n " << n << " step " << t << " robot " << i;
      }
    }
    EXPECT_GT(teleport_steps, 10);  // the old-goal convention was exercised
  }
}

TEST(Arena, RewardsAreZeroAfterReset) {
  Arena arena(freeRun(), 1);
  const std::vector<int> a(5, 2);
  arena.step(a.data());
  arena.reset();
  for (double r : arena.rewards()) EXPECT_EQ(r, 0.0);
  EXPECT_EQ(arena.episodeReturn(), 0.0);
}

// Observation: own position, own velocity, other goals in index order (own goal absent). Critic
// state: own position, own goal, own velocity, all positions, all goals, all velocities.
TEST(Arena, ObservationAndStateLayout) {
  const int n = 4;
  Arena arena(freeRun(n), 1);
  // Distinct values, exact in float: robot i position (i+1)/8 + {0, 1/32}, velocity -(i+1)/4 + ...
  auto P = [](int i) { return Vec2((i + 1) / 8.0, (i + 1) / 8.0 + 1 / 32.0); };
  auto V = [](int i) { return Vec2(-(i + 1) / 4.0, -(i + 1) / 4.0 - 1 / 64.0); };
  auto G = [](int i) { return Vec2(10 + i, 20 + i); };
  for (int i = 0; i < n; ++i) {
    arena.setRobotState(i, P(i), V(i));
    arena.setGoal(i, G(i));
  }
  ASSERT_EQ(obsDim(n), 10);
  ASSERT_EQ(stateDim(n), 30);
  ASSERT_EQ(obsDim(5), 12);
  ASSERT_EQ(stateDim(5), 36);
  for (int i = 0; i < n; ++i) {
    std::vector<float> obs(obsDim(n)), st(stateDim(n));
    arena.observation(i, obs.data());
    arena.criticState(i, st.data());
    std::vector<float> want = {float(P(i).x()), float(P(i).y()), float(V(i).x()), float(V(i).y())};
    for (int j = 0; j < n; ++j)
      if (j != i) want.insert(want.end(), {float(G(j).x()), float(G(j).y())});
    EXPECT_EQ(obs, want) << "robot " << i;
    for (float x : obs) EXPECT_NE(x, float(G(i).x())) << "own goal leaked into obs " << i;
    std::vector<float> ws = {float(P(i).x()), float(P(i).y()), float(G(i).x()),
                             float(G(i).y()), float(V(i).x()), float(V(i).y())};
    for (int j = 0; j < n; ++j) ws.insert(ws.end(), {float(P(j).x()), float(P(j).y())});
    for (int j = 0; j < n; ++j) ws.insert(ws.end(), {float(G(j).x()), float(G(j).y())});
    for (int j = 0; j < n; ++j) ws.insert(ws.end(), {float(V(j).x()), float(V(j).y())});
    EXPECT_EQ(st, ws) << "robot " << i;
  }
}

TEST(Arena, ResetStartsAtRestInsideSpawnSquare) {
  ArenaOptions o;
  Arena arena(o, 9);
  Rng rng(2);
  for (uint64_t e = 0; e < 20; ++e) {
    EXPECT_EQ(arena.episode(), e);
    EXPECT_EQ(arena.stepCount(), 0);
    for (int i = 0; i < 5; ++i) {
      EXPECT_EQ(arena.velocity(i), Vec2::Zero());
      EXPECT_LE(arena.position(i).cwiseAbs().maxCoeff(), 1.0);
      EXPECT_LE(arena.goal(i).cwiseAbs().maxCoeff(), 1.0);
      for (int j = 0; j < i; ++j) EXPECT_NE(arena.goal(i), arena.goal(j));
    }
    for (int t = 0; t < 5; ++t) arena.step(randomActions(rng, 5).data());
    arena.reset();
  }
}

// Episode e's start depends on (seed, e) only, not on what happened before.
TEST(Arena, EpisodeStartDependsOnSeedAndEpisodeOnly) {
  Arena a(ArenaOptions(), 77), b(ArenaOptions(), 77);
  Rng rng(1);
  for (int t = 0; t < 50; ++t) a.step(randomActions(rng, 5).data());
  a.reset();
  b.reset();
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(a.position(i), b.position(i));
    EXPECT_EQ(a.goal(i), b.goal(i));
  }
}

TEST(Arena, SuccessWhenAllWithinRadius) {
  ArenaOptions o;
  o.goal_teleport_prob = 0.0;
  Arena arena(o, 1);
  const std::vector<int> noop(5, 0);
  for (int i = 0; i < 5; ++i) {
    const Vec2 g(i / 4.0 - 0.5, 0.25);
    arena.setGoal(i, g);
    arena.setRobotState(i, g + Vec2(0.0625, 0.0625), Vec2::Zero());  // distance 0.088
  }
  // Robot 4 just outside: 0.1 + 1/1024 away.
  arena.setRobotState(4, arena.goal(4) + Vec2(0.1 + 1 / 1024.0, 0), Vec2::Zero());
  StepResult r = arena.step(noop.data());
  EXPECT_FALSE(r.done);
  EXPECT_FALSE(r.success);
  arena.setRobotState(4, arena.goal(4) + Vec2(0.1 - 1 / 1024.0, 0), Vec2::Zero());
  r = arena.step(noop.data());
  EXPECT_TRUE(r.done);
  EXPECT_TRUE(r.success);
  EXPECT_FALSE(r.timeout);
  EXPECT_EQ(arena.stepCount(), 2);
}

TEST(Arena, TimeoutAfterMaxSteps) {
  ArenaOptions o;
  o.goal_teleport_prob = 0.0;
  Arena arena(o, 1);
  for (int i = 0; i < 5; ++i) arena.setGoal(i, arena.position(i) + Vec2(0.5, 0));
  const std::vector<int> noop(5, 0);
  for (int t = 1; t < 1024; ++t) {
    const StepResult r = arena.step(noop.data());
    ASSERT_FALSE(r.done) << "step " << t;
  }
  const StepResult r = arena.step(noop.data());
  EXPECT_TRUE(r.done);
  EXPECT_TRUE(r.timeout);
  EXPECT_FALSE(r.success);
  EXPECT_EQ(arena.stepCount(), 1024);
}

// Each goal teleports with probability 0.005 per step: over N = n * steps goal-steps the count is
// Binomial(N, 0.005); accept within 5 standard deviations. Counted from the goals themselves.
TEST(Arena, GoalTeleportRate) {
  ArenaOptions o = freeRun(5);
  o.goal_teleport_prob = 0.005;
  Arena arena(o, 2024);
  const std::vector<int> noop(5, 0);
  const int steps = 40000;
  int count = 0;
  for (int t = 0; t < steps; ++t) {
    const Snapshot s = snapshot(arena);
    arena.step(noop.data());
    for (int i = 0; i < 5; ++i) {
      count += arena.goal(i) != s.goal[i];
      EXPECT_LE(arena.goal(i).cwiseAbs().maxCoeff(), 1.0);
    }
  }
  const double N = 5.0 * steps, p = 0.005;
  const double mean = N * p, sd = std::sqrt(N * p * (1 - p));
  EXPECT_NEAR(count, mean, 5 * sd) << "teleports " << count;
  EXPECT_EQ(arena.teleportCount(), count);
}

void runEpisodes(Arena& a, uint64_t action_seed, int steps, std::vector<float>& trace) {
  Rng rng(action_seed);
  const int n = a.numAgents();
  std::vector<float> obs(obsDim(n));
  for (int t = 0; t < steps; ++t) {
    const StepResult r = a.step(randomActions(rng, n).data());
    for (int i = 0; i < n; ++i) {
      a.observation(i, obs.data());
      trace.insert(trace.end(), obs.begin(), obs.end());
      trace.push_back(float(a.rewards()[i]));
    }
    if (r.done) a.reset();
  }
}

TEST(Arena, SameSeedSameTrajectoryDifferentSeedDiffers) {
  for (const char* preset : {"reference", "bullet_contacts"}) {
    ArenaOptions o;
    o.preset = preset;
    o.max_steps = 100;  // a few resets inside
    o.goal_teleport_prob = 0.02;
    Arena a(o, 5), b(o, 5), c(o, 6);
    std::vector<float> ta, tb, tc;
    runEpisodes(a, 1, 1000, ta);
    runEpisodes(b, 1, 1000, tb);
    runEpisodes(c, 1, 1000, tc);
    ASSERT_EQ(ta.size(), tb.size());
    EXPECT_EQ(0, std::memcmp(ta.data(), tb.data(), ta.size() * sizeof(float))) << preset;
    EXPECT_NE(ta, tc) << preset;
    EXPECT_EQ(a.episode(), 10u);  // 1000 steps, time-outs at 100
  }
}

TEST(Arena, RejectsOutOfRangeActionsAndStaysUnchanged) {
  Arena arena(ArenaOptions(), 1);
  const Snapshot s = snapshot(arena);
  for (int bad : {-1, 5, 100}) {
    std::vector<int> a = {0, 1, bad, 3, 4};
    try {
      arena.step(a.data());
      FAIL() << "no throw for " << bad;
    } catch (const std::invalid_argument& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("robot 2"), std::string::npos) << msg;
      EXPECT_NE(msg.find(std::to_string(bad)), std::string::npos) << msg;
    }
  }
  EXPECT_EQ(arena.stepCount(), 0);
  for (int i = 0; i < 5; ++i) EXPECT_EQ(arena.position(i), s.pos[i]);
}

void expectInvalid(const ArenaOptions& o, const std::string& field) {
  try {
    o.validate();
    ADD_FAILURE() << "no throw for " << field;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
  EXPECT_THROW(Arena(o, 0), std::invalid_argument) << field;
}

TEST(ArenaOptions, Validation) {
  EXPECT_NO_THROW(ArenaOptions().validate());
  ArenaOptions o;
  o.num_agents = 1;
  expectInvalid(o, "num_agents");
  o = ArenaOptions();
  o.num_agents = 17;
  expectInvalid(o, "num_agents");
  o = ArenaOptions();
  o.preset = "mujoco";
  expectInvalid(o, "preset");
  o = ArenaOptions();
  o.force_newtons = 0;
  expectInvalid(o, "force_newtons");
  o = ArenaOptions();
  o.mass_kg = -1;
  expectInvalid(o, "mass_kg");
  o = ArenaOptions();
  o.dt_s = std::numeric_limits<double>::quiet_NaN();
  expectInvalid(o, "dt_s");
  o = ArenaOptions();
  o.damping = 1.0;
  expectInvalid(o, "damping");
  o = ArenaOptions();
  o.goal_teleport_prob = 1.5;
  expectInvalid(o, "goal_teleport_prob");
  o = ArenaOptions();
  o.success_radius_m = 0;
  expectInvalid(o, "success_radius_m");
  o = ArenaOptions();
  o.max_steps = 0;
  expectInvalid(o, "max_steps");
  o = ArenaOptions();
  o.spawn_half_extent_m = std::numeric_limits<double>::infinity();
  expectInvalid(o, "spawn_half_extent_m");
  o = ArenaOptions();
  o.robot_radius_m = 0.6;
  expectInvalid(o, "robot_radius_m");
  o = ArenaOptions();
  o.preset = "bullet_contacts";
  o.num_agents = 16;
  o.robot_radius_m = 0.3;  // 16 discs of radius 0.6 do not fit in [-1, 1]^2
  expectInvalid(o, "robot_radius_m");
  o = ArenaOptions();
  o.preset = "bullet_contacts";
  o.walls = true;
  o.wall_half_extent_m = 1.0;  // inside the spawn square
  expectInvalid(o, "wall_half_extent_m");
  o = ArenaOptions();
  o.contact_substeps = 0;
  expectInvalid(o, "contact_substeps");
  // The message names value and range.
  o = ArenaOptions();
  o.num_agents = 1;
  try {
    o.validate();
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "ArenaOptions.num_agents = 1: must be in [2, 16]");
  }
}

// bullet_contacts: robots driven into a crowd around one point, then into a wall, never overlap by
// more than 15% of a diameter, and do touch (so contacts were really exercised). With contacts
// off (or one substep) the worst overlap is 0.07-0.09 m and this fails.
TEST(ArenaContacts, SpheresDoNotOverlap) {
  for (int n : {8, 16}) {
    ArenaOptions o;
    o.preset = "bullet_contacts";
    o.num_agents = n;
    o.walls = true;
    o.wall_half_extent_m = 1.2;
    o.goal_teleport_prob = 0.0;
    o.max_steps = 100000;
    Arena arena(o, 4);
    const double r = o.robot_radius_m, tol = 0.15 * 2 * r;
    double min_gap = 1e9, max_wall = 0.0;
    int touching = 0;
    Rng rng(3);
    std::vector<int> a(n);
    for (int t = 0; t < 600; ++t) {
      // Everyone pushes toward the centre, then toward the +x wall; 20% random actions.
      for (int i = 0; i < n; ++i) {
        const Vec2 d = (t < 300 ? Vec2(0, 0) : Vec2(2, 0)) - arena.position(i);
        if (rng.uniform() < 0.2)
          a[i] = int(rng.uniformInt(kNumActions));
        else if (std::abs(d.x()) > std::abs(d.y()))
          a[i] = d.x() > 0 ? 2 : 1;
        else
          a[i] = d.y() > 0 ? 4 : 3;
      }
      arena.step(a.data());
      for (int i = 0; i < n; ++i) {
        max_wall = std::max(max_wall, arena.position(i).cwiseAbs().maxCoeff());
        for (int j = 0; j < i; ++j) {
          const double gap = (arena.position(i) - arena.position(j)).norm() - 2 * r;
          min_gap = std::min(min_gap, gap);
          touching += gap < 0.01;
        }
      }
    }
    EXPECT_GT(min_gap, -tol) << "n " << n << " worst overlap " << -min_gap;
    EXPECT_GT(touching, 100) << n;
    EXPECT_LT(max_wall, o.wall_half_extent_m - r + tol) << n;
    EXPECT_GT(max_wall, o.wall_half_extent_m - r - 0.02) << n;  // someone reached the wall
    RecordProperty("worst_overlap_m_n" + std::to_string(n), std::to_string(-min_gap));
  }
}

// bullet_contacts, far apart: the substepped integration still equals the closed form.
TEST(ArenaContacts, FreeMotionEqualsClosedForm) {
  ArenaOptions o;
  o.preset = "bullet_contacts";
  o.num_agents = 2;
  o.goal_teleport_prob = 0.0;
  o.max_steps = 100000;
  Arena arena(o, 4);
  arena.setRobotState(0, Vec2(-0.5, 0), Vec2::Zero());
  arena.setRobotState(1, Vec2(0.5, 0), Vec2::Zero());
  // Robot 0 moves -y then -x, robot 1 +y then +x: they never come close.
  double worst = 0.0;
  for (int t = 0; t < 100; ++t) {
    const Snapshot s = snapshot(arena);
    const int a[2] = {t < 10 ? 3 : (t % 3 == 0 ? 1 : 0), t < 10 ? 4 : (t % 3 == 0 ? 2 : 0)};
    arena.step(a);
    for (int i = 0; i < 2; ++i) {
      const Vec2 v = 0.75 * s.vel[i] + 0.5 * Vec2(kDir[a[i]][0], kDir[a[i]][1]);
      const Vec2 p = s.pos[i] + 0.1 * v;
      worst = std::max({worst, (arena.velocity(i) - v).cwiseAbs().maxCoeff(),
                        (arena.position(i) - p).cwiseAbs().maxCoeff()});
    }
  }
  EXPECT_LT(worst, 1e-5);
}

}  // namespace
}  // namespace fcmnet::sim

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
