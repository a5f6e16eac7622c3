// The simulated bases of deploy mode's tests (base_team.h): the first-order lag against its
// closed form, frames, command latency and velocity noise.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "fcmnet/sim/base_team.h"

namespace fcmnet::sim {
namespace {

TEST(BaseTeam, LagFollowsTheClosedForm) {
  BaseTeamOptions o;
  o.robots = 1;
  o.tau_s = 0.05;
  BaseTeam team(o);
  team.command(0, Vec2(1.0, -0.5), 0.0);
  double x = 0, v = 0;
  for (int k = 1; k <= 10; ++k) {
    team.step();
    const double t = 0.1 * k;
    v = 1.0 - std::exp(-t / 0.05);
    x = t - 0.05 * (1.0 - std::exp(-t / 0.05));
    EXPECT_NEAR(team.velocity(0).x(), v, 1e-12) << k;
    EXPECT_NEAR(team.velocity(0).y(), -0.5 * v, 1e-12) << k;
    EXPECT_NEAR(team.pose(0).p.x(), x, 1e-12) << k;
    EXPECT_NEAR(team.pose(0).p.y(), -0.5 * x, 1e-12) << k;
  }
}

TEST(BaseTeam, WithoutLagTheBaseMovesAtTheCommand) {
  BaseTeamOptions o;
  o.robots = 2;
  o.tau_s = 0.0;
  BaseTeam team(o);
  Pose2 start;
  start.p = Vec2(1.0, 2.0);
  start.yaw = M_PI / 2;  // base x = world +y
  team.place(1, start);
  team.command(1, Vec2(0.5, 0.0), 0.0);
  team.step();
  EXPECT_NEAR(team.velocity(1).x(), 0.0, 1e-12);
  EXPECT_NEAR(team.velocity(1).y(), 0.5, 1e-12);
  EXPECT_NEAR(team.pose(1).p.x(), 1.0, 1e-12);
  EXPECT_NEAR(team.pose(1).p.y(), 2.05, 1e-12);
  EXPECT_EQ(team.pose(0).p, Vec2(0, 0));  // robot 0 had no command
  // A yaw rate turns the base.
  team.command(1, Vec2(0, 0), 1.0);
  team.step();
  EXPECT_NEAR(team.pose(1).yaw, M_PI / 2 + 0.1, 1e-12);
}

TEST(BaseTeam, LatencyDelaysCommandsByWholePeriods) {
  BaseTeamOptions o;
  o.robots = 1;
  o.tau_s = 0.0;
  o.latency_steps = 2;
  BaseTeam team(o);
  team.command(0, Vec2(1.0, 0.0), 0.0);
  team.step();
  EXPECT_EQ(team.velocity(0).x(), 0.0);
  team.command(0, Vec2(2.0, 0.0), 0.0);
  team.step();
  EXPECT_EQ(team.velocity(0).x(), 0.0);
  team.step();
  EXPECT_NEAR(team.velocity(0).x(), 1.0, 1e-12);  // the first command, two periods late
  team.step();
  EXPECT_NEAR(team.velocity(0).x(), 2.0, 1e-12);
  team.place(0, Pose2{});  // forgets what was queued
  team.step();
  EXPECT_EQ(team.velocity(0).x(), 0.0);
}

TEST(BaseTeam, NoiseIsRelativeAndSeeded) {
  BaseTeamOptions o;
  o.robots = 1;
  o.tau_s = 0.0;
  o.velocity_noise = 0.05;
  o.seed = 7;
  BaseTeam a(o), b(o);
  double sum = 0, sq = 0;
  const int n = 4000;
  for (int k = 0; k < n; ++k) {
    a.command(0, Vec2(1.0, 0.0), 0.0);
    b.command(0, Vec2(1.0, 0.0), 0.0);
    a.step();
    b.step();
    EXPECT_EQ(a.velocity(0), b.velocity(0));
    EXPECT_EQ(a.velocity(0).y(), 0.0);  // relative: no noise on a zero component
    sum += a.velocity(0).x();
    sq += a.velocity(0).x() * a.velocity(0).x();
  }
  const double mean = sum / n, sd = std::sqrt(sq / n - mean * mean);
  EXPECT_NEAR(mean, 1.0, 0.005);
  EXPECT_NEAR(sd, 0.05, 0.005);
}

TEST(BaseTeam, OptionsAreValidated) {
  BaseTeamOptions o;
  o.tau_s = -1;
  EXPECT_THROW(BaseTeam{o}, std::invalid_argument);
  o = BaseTeamOptions();
  o.velocity_noise = 2;
  EXPECT_THROW(BaseTeam{o}, std::invalid_argument);
}

}  // namespace
}  // namespace fcmnet::sim
