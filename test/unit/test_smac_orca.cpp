// Collision avoidance of the micromanagement engine (orca.h): ORCA as RVO2 computes it, with
// SMAClite's choices (still units stay still, a still neighbour is avoided fully), against
// terrain obstacles, and in the engine's crowds.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "fcmnet/smac/orca.h"
#include "smac_test_util.h"

namespace fcmnet::smac {
namespace {

constexpr double kDt = 1.0 / 16;
constexpr double kR = 0.375, kSpeed = 3.15;  // a marine

OrcaAgent agent(Vec2 pos, Vec2 vel, Vec2 pref) {
  OrcaAgent a;
  a.pos = pos;
  a.vel = vel;
  a.pref_vel = pref;
  a.radius = kR;
  a.max_speed = kSpeed;
  return a;
}

Vec2 towards(Vec2 from, Vec2 to) {
  const Vec2 d = to - from;
  const double n = norm(d);
  return n > 0 ? d * (kSpeed / n) : Vec2();
}

TEST(SmacOrca, FreeUnitKeepsItsPreferredVelocityUpToItsSpeed) {
  Orca orca({}, 4, 1, 1, kDt);
  EXPECT_EQ(orca.newVelocity(agent({5, 5}, {}, {3, 0}), nullptr, 0), Vec2(3, 0));
  const Vec2 v = orca.newVelocity(agent({5, 5}, {}, {30, 40}), nullptr, 0);
  EXPECT_NEAR(v.x, kSpeed * 0.6, 1e-12);
  EXPECT_NEAR(v.y, kSpeed * 0.8, 1e-12);
  // A still unit stays still, even touching a neighbour (SMAClite).
  OrcaNeighbour n;
  n.pos = {5.3, 5};
  n.radius = kR;
  n.moving = true;
  EXPECT_EQ(orca.newVelocity(agent({5, 5}, {}, {}), &n, 1), Vec2());
}

// Two units walking at each other, slightly off axis, each seeing the other: they pass without
// ever overlapping (each takes half of the avoidance), and both get past.
TEST(SmacOrca, HeadOnPairPassesWithoutOverlap) {
  Orca orca({}, 4, 1, 1, kDt);
  Vec2 p[2] = {{10, 16}, {14, 16.05}}, v[2];
  const Vec2 goal[2] = {{18, 16}, {6, 16.05}};
  double closest = 1e9;
  for (int t = 0; t < 48; ++t) {
    Vec2 next[2];
    for (int i = 0; i < 2; ++i) {
      OrcaNeighbour o;
      o.pos = p[1 - i];
      o.vel = v[1 - i];
      o.radius = kR;
      o.moving = true;
      next[i] = orca.newVelocity(agent(p[i], v[i], towards(p[i], goal[i])), &o, 1);
      EXPECT_LE(norm(next[i]), kSpeed + 1e-9);
    }
    for (int i = 0; i < 2; ++i) {
      v[i] = next[i];
      p[i] += v[i] * kDt;
    }
    closest = std::min(closest, norm(p[0] - p[1]));
  }
  EXPECT_GE(closest, 2 * kR - 1e-6);
  EXPECT_GT(p[0].x, 14);
  EXPECT_LT(p[1].x, 10);
}

// A still neighbour takes no part in the avoidance: the mover goes around it alone.
TEST(SmacOrca, MoverGoesAroundAStillUnit) {
  Orca orca({}, 4, 1, 1, kDt);
  Vec2 p(10, 16), v;
  OrcaNeighbour still;
  still.pos = {12, 16.1};
  still.radius = kR;
  still.moving = false;
  double closest = 1e9;
  for (int t = 0; t < 40; ++t) {
    v = orca.newVelocity(agent(p, v, towards(p, {16, 16})), &still, 1);
    p += v * kDt;
    closest = std::min(closest, norm(p - still.pos));
  }
  EXPECT_GE(closest, 2 * kR - 1e-6);
  EXPECT_GT(p.x, 13.5);
}

// Terrain: simple.slt's southern block (y < 8). Walking straight into it, a unit stops with its
// edge on the wall; walking into it diagonally, it slides along it.
TEST(SmacOrca, WallsAreNotEntered) {
  const UnitCatalog c = test::shippedUnits();
  const MapSpec m = test::shippedMap("3m", c);
  Orca orca(obstacleVertices(terrainRectangles(m)), 4, 1, 1, kDt);
  ASSERT_EQ(orca.obstacles().size(), 8u);
  // The obstacle's velocity obstacle with a 1 s horizon lets it close at most the gap per second:
  // the gap shrinks by 1/16 a tick, 0.625 x (15/16)^100 = 0.0010 after 100 ticks.
  Vec2 p(10, 9), v;
  for (int t = 0; t < 100; ++t) {
    v = orca.newVelocity(agent(p, v, {0, -kSpeed}), nullptr, 0);
    p += v * kDt;
    ASSERT_GE(p.y, 8 + kR - 1e-9) << "tick " << t;
  }
  EXPECT_LT(p.y, 8 + kR + 0.002) << "it gets to the wall";
  EXPECT_NEAR(p.x, 10, 1e-9);
  p = Vec2(10, 9);
  v = Vec2();
  for (int t = 0; t < 32; ++t) {
    v = orca.newVelocity(agent(p, v, Vec2(-1, -1) * (kSpeed / std::sqrt(2.0))), nullptr, 0);
    p += v * kDt;
    ASSERT_GE(p.y, 8 + kR - 1e-9) << "tick " << t;
  }
  EXPECT_LT(p.x, 10 - 1.2) << "it slides west along the wall";
  // Air units ignore the terrain.
  OrcaAgent air = agent({10, 8.5}, {}, {0, -kSpeed});
  air.avoid_obstacles = false;
  EXPECT_EQ(orca.newVelocity(air, nullptr, 0), Vec2(0, -kSpeed));
}

// In the engine's crowds, five episodes of random legal actions on each map. With SMAClite's
// neighbour radius (max_radius + own radius: a unit sees another only once they touch), two units
// closing fast overlap for a tick before they part: never by more than about a tick of closing
// (their two speeds x 1/16 s), never centre on centre. A neighbour margin (ours,
// Rules::orca_neighbour_margin) sees them coming: overlaps become rare and shallow.
struct Overlaps {
  double worst = 0;        // the deepest overlap, as a fraction of the two radii
  double worst_ticks = 0;  // the deepest, in ticks of the pair's closing speed
  double share = 0;        // pairs of live units overlapping by more than 1% of their radii
};
Overlaps crowd(const std::string& name, double margin) {
  const UnitCatalog c = test::shippedUnits();
  Rules rules;
  rules.orca_neighbour_margin = margin;
  Env env(test::shippedMap(name, c), c, 3, rules);
  Rng rng(4);
  Overlaps o;
  long pairs = 0, overlapping = 0;
  for (int episode = 0; episode < 5; ++episode) {
    if (episode > 0) env.reset();
    while (!env.ended()) {
      const std::vector<int> a = test::randomLegalActions(env, rng);
      env.step(a.data());
      for (int i = 0; i < env.numUnits(); ++i)
        for (int j = i + 1; j < env.numUnits(); ++j) {
          if (!env.unit(i).alive() || !env.unit(j).alive()) continue;
          const double r = env.typeOf(i).radius() + env.typeOf(j).radius();
          const double depth = r - norm(env.unit(i).pos - env.unit(j).pos);
          const double closing = (env.typeOf(i).speed + env.typeOf(j).speed) * kDt;
          o.worst = std::max(o.worst, depth / r);
          o.worst_ticks = std::max(o.worst_ticks, depth / closing);
          ++pairs;
          overlapping += depth > 0.01 * r;
        }
    }
  }
  o.share = double(overlapping) / double(pairs);
  return o;
}

TEST(SmacOrca, CrowdsStayApart) {
  for (const char* name : {"2c_vs_64zg", "10m_vs_11m", "5m_vs_6m", "3s_vs_4z"}) {
    SCOPED_TRACE(name);
    const Overlaps smaclite = crowd(name, 0), margin = crowd(name, 1);
    std::printf(
        "[ smac     ] %-10s overlaps: SMAClite's radius: deepest %.3f of the radii (%.2f "
        "ticks of closing), %.2f%% of pairs; margin 1: %.3f, %.2f%%\n",
        name, smaclite.worst, smaclite.worst_ticks, 100 * smaclite.share, margin.worst,
        100 * margin.share);
    EXPECT_LT(smaclite.worst, 1.0);
    EXPECT_LT(smaclite.worst_ticks, 2.0);
    // The margin sees closing units coming. Where four zergling groups converge on the colossi
    // (2c_vs_64zg) the crowd presses from every side, and it halves the overlapping pairs
    // nearly, not quite (0.55 % against 1.08 %), with a deepest overlap of 0.44 of the radii.
    const bool converging = std::string(name) == "2c_vs_64zg";
    EXPECT_LT(margin.worst, converging ? 0.5 : 0.35);
    EXPECT_LT(margin.share, converging ? smaclite.share * 0.6 : smaclite.share / 2);
  }
}

}  // namespace
}  // namespace fcmnet::smac
