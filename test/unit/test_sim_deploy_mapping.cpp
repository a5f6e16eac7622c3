// Deploy mode's ROS-free math (deploy_mapping.h) against the arena: the observation built from
// world poses and goals is the arena's, the command is the arena's velocity update, clamping,
// frame rotation, the staleness rule and the team's step ids.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "fcmnet/core/random.h"
#include "fcmnet/sim/arena.h"
#include "fcmnet/sim/deploy_mapping.h"

namespace fcmnet::sim {
namespace {

ArenaOptions freeRun() {
  ArenaOptions o;
  o.max_steps = 100000000;
  o.success_radius_m = 1e-9;
  return o;
}

/// An arena a few random steps into an episode (robots moving, goals teleported sometimes).
void advance(Arena& a, Rng& rng, int steps) {
  std::vector<int> act(a.numAgents());
  for (int s = 0; s < steps; ++s) {
    for (auto& x : act) x = int(rng.uniformInt(kNumActions));
    a.step(act.data());
  }
}

DeployMappingOptions skewed() {
  DeployMappingOptions o;
  o.scale_m = 2.5;
  o.origin_x_m = 1.25;
  o.origin_y_m = -3.0;
  o.origin_yaw_rad = 0.7;
  o.max_speed_mps = 100.0;
  return o;
}

TEST(DeployMapping, ObservationIsTheArenasForTheSameState) {
  ArenaOptions ao = freeRun();
  ao.goal_teleport_prob = 0.2;
  Arena arena(ao, 11);
  Rng rng(5);
  const int n = arena.numAgents(), d = obsDim(n);
  for (const bool identity : {true, false}) {
    const DeployMapping map(identity ? DeployMappingOptions() : skewed());
    for (int round = 0; round < 20; ++round) {
      advance(arena, rng, 3);
      std::vector<Vec2> goals(n);
      for (int j = 0; j < n; ++j) goals[j] = map.arenaToWorld(arena.goal(j));
      for (int i = 0; i < n; ++i) {
        std::vector<float> want(d), got(d);
        arena.observation(i, want.data());
        map.observation(i, map.arenaToWorld(arena.position(i)),
                        map.arenaVelocityToWorld(arena.velocity(i)), goals, got.data());
        for (int k = 0; k < d; ++k) {
          if (identity)
            EXPECT_EQ(want[k], got[k]) << "robot " << i << " entry " << k;
          else
            EXPECT_NEAR(want[k], got[k], 2e-6f * (1 + std::fabs(want[k])))
                << "robot " << i << " entry " << k;
        }
      }
    }
  }
}

TEST(DeployMapping, ObservationNeverReadsTheOwnGoal) {
  const DeployMapping map{DeployMappingOptions()};
  std::vector<Vec2> goals = {{0.1, 0.2}, {0.3, 0.4}, {0.5, 0.6}};
  std::vector<float> a(obsDim(3)), b(obsDim(3));
  map.observation(1, Vec2(0, 0), Vec2(0, 0), goals, a.data());
  goals[1] = Vec2(std::nan(""), 99);
  map.observation(1, Vec2(0, 0), Vec2(0, 0), goals, b.data());
  EXPECT_EQ(a, b);
  EXPECT_FLOAT_EQ(a[4], 0.1f);
  EXPECT_FLOAT_EQ(a[6], 0.5f);
}

TEST(DeployMapping, CommandIsTheArenasVelocityAfterTheAction) {
  ArenaOptions ao = freeRun();
  ao.goal_teleport_prob = 0.0;
  Arena arena(ao, 3);
  Rng rng(9);
  const DeployMapping id{DeployMappingOptions()};
  DeployMappingOptions big;
  big.max_speed_mps = 100.0;
  const DeployMapping map(big);
  std::vector<int> act(arena.numAgents(), 0);
  for (int round = 0; round < 50; ++round) {
    const int i = int(rng.uniformInt(arena.numAgents()));
    const int a = int(rng.uniformInt(kNumActions));
    const Vec2 v(rng.uniform(-3, 3), rng.uniform(-3, 3));
    arena.setRobotState(i, Vec2(0.2, -0.1), v);
    const Vec2 v0 = arena.velocity(i);  // as Bullet holds it (float)
    std::fill(act.begin(), act.end(), 0);
    act[i] = a;
    arena.step(act.data());
    const Vec2 want = arena.velocity(i);
    const Vec2 u = id.nextArenaVelocity(v0, a);
    EXPECT_NEAR(u.x(), want.x(), 1e-6) << "action " << a;
    EXPECT_NEAR(u.y(), want.y(), 1e-6) << "action " << a;
    // At 10 Hz, scale 1, yaw 0 the command in m/s is that velocity.
    const Vec2 cmd = map.command(Pose2{}, v0, a);
    EXPECT_NEAR(cmd.x(), want.x(), 1e-6);
    EXPECT_NEAR(cmd.y(), want.y(), 1e-6);
  }
  // Closed form at the defaults: 0.75 v + 0.5 along the action's axis.
  const Vec2 u = id.nextArenaVelocity(Vec2(1.0, -2.0), 2);
  EXPECT_NEAR(u.x(), 1.25, 1e-6);
  EXPECT_NEAR(u.y(), -1.5, 1e-6);
  EXPECT_THROW(id.nextArenaVelocity(Vec2(0, 0), 5), std::invalid_argument);
}

TEST(DeployMapping, ScaleAndRateMapVelocities) {
  DeployMappingOptions o;
  o.scale_m = 3.0;
  o.rate_hz = 20.0;  // a period of 0.05 s is one arena step of 0.1 s: world time runs 2x
  o.max_speed_mps = 100.0;
  const DeployMapping map(o);
  const Vec2 w = map.arenaVelocityToWorld(Vec2(1.0, 0.5));
  EXPECT_NEAR(w.x(), 6.0, 1e-12);
  EXPECT_NEAR(w.y(), 3.0, 1e-12);
  const Vec2 back = map.worldVelocityToArena(w);
  EXPECT_NEAR(back.x(), 1.0, 1e-12);
  EXPECT_NEAR(back.y(), 0.5, 1e-12);
  // A command moves the base in one period as far as the arena robot moves in one step.
  const Vec2 u = map.nextArenaVelocity(Vec2(0, 0), 4);
  const Vec2 cmd = map.command(Pose2{}, Vec2(0, 0), 4);
  EXPECT_NEAR(cmd.y() * map.period(), u.y() * o.arena.dt_s * o.scale_m, 1e-7);
  // Positions: origin and yaw.
  const DeployMapping sk(skewed());
  const Vec2 p = sk.arenaToWorld(Vec2(1.0, 0.0));
  EXPECT_NEAR(p.x(), 1.25 + 2.5 * std::cos(0.7), 1e-12);
  EXPECT_NEAR(p.y(), -3.0 + 2.5 * std::sin(0.7), 1e-12);
  const Vec2 a = sk.worldToArena(p);
  EXPECT_NEAR(a.x(), 1.0, 1e-12);
  EXPECT_NEAR(a.y(), 0.0, 1e-12);
}

TEST(DeployMapping, CommandIsClampedKeepingItsDirection) {
  DeployMappingOptions o;
  o.max_speed_mps = 0.5;
  const DeployMapping map(o);
  const Vec2 c = map.command(Pose2{}, Vec2(3.0, 4.0), 0);  // 0.75 * (3, 4) = (2.25, 3)
  EXPECT_NEAR(c.norm(), 0.5, 1e-12);
  EXPECT_NEAR(c.x() / c.y(), 0.75, 1e-9);
  const Vec2 small = map.clamp(Vec2(0.1, -0.2));
  EXPECT_EQ(small, Vec2(0.1, -0.2));
  EXPECT_NEAR(map.clamp(Vec2(-10, 0)).x(), -0.5, 1e-12);
}

TEST(DeployMapping, CommandIsInTheBaseFrame) {
  DeployMappingOptions o;
  o.max_speed_mps = 100.0;
  const DeployMapping map(o);
  Pose2 pose;
  pose.yaw = M_PI / 2;  // base x points along world +y
  // At rest, action 2 (+x in the arena = +x in the world here): base -y.
  const Vec2 c = map.command(pose, Vec2(0, 0), 2);
  EXPECT_NEAR(c.x(), 0.0, 1e-9);
  EXPECT_NEAR(c.y(), -0.5, 1e-7);
  // Any yaw: rotated back to the world it is the yaw-0 command.
  Rng rng(1);
  for (int k = 0; k < 20; ++k) {
    pose.yaw = rng.uniform(-M_PI, M_PI);
    const Vec2 v(rng.uniform(-1, 1), rng.uniform(-1, 1));
    const int a = int(rng.uniformInt(kNumActions));
    const Vec2 w = DeployMapping::baseToWorld(map.command(pose, v, a), pose.yaw);
    const Vec2 ref = map.command(Pose2{}, v, a);
    EXPECT_NEAR(w.x(), ref.x(), 1e-9);
    EXPECT_NEAR(w.y(), ref.y(), 1e-9);
  }
  // An arena rotated in the world: arena +x is world (cos, sin) of the origin's yaw.
  DeployMappingOptions r = o;
  r.origin_yaw_rad = M_PI / 2;
  const Vec2 cw = DeployMapping(r).command(Pose2{}, Vec2(0, 0), 2);
  EXPECT_NEAR(cw.x(), 0.0, 1e-9);
  EXPECT_NEAR(cw.y(), 0.5, 1e-7);
}

TEST(DeployMapping, StalenessRule) {
  DeployMappingOptions o;
  o.stale_s = 0.5;
  const DeployMapping map(o);
  EXPECT_TRUE(map.poseStale(false, 10.0, 10.0));
  EXPECT_FALSE(map.poseStale(true, 10.0, 10.0));
  EXPECT_FALSE(map.poseStale(true, 10.0, 10.49));
  EXPECT_TRUE(map.poseStale(true, 10.0, 10.51));
  EXPECT_TRUE(map.poseStale(true, 11.0, 10.0));  // from the future: clocks disagree
  EXPECT_TRUE(map.poseStale(true, std::nan(""), 10.0));
  // Goals: latched goals never go stale unless goal_stale_s is set; absent ones always are.
  EXPECT_FALSE(map.goalStale(true, 0.0, 1e6));
  EXPECT_TRUE(map.goalStale(false, 0.0, 0.0));
  o.goal_stale_s = 2.0;
  const DeployMapping g(o);
  EXPECT_FALSE(g.goalStale(true, 10.0, 11.9));
  EXPECT_TRUE(g.goalStale(true, 10.0, 12.1));
}

TEST(DeployMapping, TeamStepsFromTicks) {
  EXPECT_EQ(tickAtOrBefore(12.3, 0.1), 123u);
  EXPECT_EQ(tickAtOrBefore(12.29999999, 0.1), 123u);  // an exact tick, rounded
  EXPECT_EQ(tickAtOrBefore(12.35, 0.1), 123u);
  EXPECT_EQ(tickAtOrAfter(12.35, 0.1), 124u);
  EXPECT_EQ(tickAtOrAfter(12.30000001, 0.1), 123u);
  EXPECT_EQ(tickAtOrBefore(-1.0, 0.1), 0u);
  const TeamStep s = teamStep(130, 123);
  EXPECT_EQ(s.episode, 123u);
  EXPECT_EQ(s.step, 7u);
  const uint64_t span = uint64_t(1) << 31;
  const TeamStep far = teamStep(5 + 2 * span + 9, 5);
  EXPECT_EQ(far.episode, 5 + 2 * span);
  EXPECT_EQ(far.step, 9u);
  // Wall-clock ticks (1.8e9 s at 10 Hz) stay exact.
  EXPECT_EQ(tickAtOrBefore(1.8e9 + 0.05, 0.1), 18000000000ull);
}

TEST(DeployMapping, OptionsAreValidated) {
  DeployMappingOptions o;
  o.scale_m = 0.0;
  try {
    DeployMapping m(o);
    FAIL() << "accepted scale_m = 0";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("scale_m = 0"), std::string::npos) << e.what();
  }
  o = DeployMappingOptions();
  o.rate_hz = -1;
  EXPECT_THROW(DeployMapping{o}, std::invalid_argument);
  o = DeployMappingOptions();
  o.max_speed_mps = std::nan("");
  EXPECT_THROW(DeployMapping{o}, std::invalid_argument);
}

}  // namespace
}  // namespace fcmnet::sim
