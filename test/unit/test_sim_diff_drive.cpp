// Deploy mode on differential-drive bases (sim/diff_drive.h): the look-ahead point's command,
// integrated through unicycle kinematics, moves the point as commanded (to first order in the
// period), its velocity from odometry matches its finite-difference velocity, and the point
// reaches a goal a unicycle could not reach sideways.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "fcmnet/sim/diff_drive.h"

using fcmnet::sim::DeployMapping;
using fcmnet::sim::diffDriveCommand;
using fcmnet::sim::lookaheadPoint;
using fcmnet::sim::lookaheadVelocity;
using fcmnet::sim::Pose2;
using fcmnet::sim::Vec2;

namespace {

/// Unicycle kinematics, integrated in small sub-steps: x' = v cos θ, y' = v sin θ, θ' = ω.
Pose2 drive(Pose2 b, double v, double omega, double t) {
  const int steps = 10000;
  const double h = t / steps;
  for (int k = 0; k < steps; ++k) {
    const double mid = b.yaw + 0.5 * h * omega;
    b.p += h * v * Vec2(std::cos(mid), std::sin(mid));
    b.yaw += h * omega;
  }
  return b;
}

}  // namespace

TEST(DiffDrive, TheLookaheadPointMovesAsCommanded) {
  const double L = 0.2;
  for (double yaw : {0.0, 0.7, -2.5, 3.0})
    for (const Vec2& u_world : {Vec2(0.5, 0.0), Vec2(0.0, 0.5), Vec2(-0.3, 0.4), Vec2(0.2, -0.6)}) {
      Pose2 base;
      base.p = Vec2(1.0, -2.0);
      base.yaw = yaw;
      const Vec2 u_base = DeployMapping::worldToBase(u_world, yaw);
      const auto c = diffDriveCommand(u_base, L);
      // At once: P's velocity is the command.
      const Vec2 pdot = lookaheadVelocity(yaw, Vec2(c.v, 0.0), c.omega, L);
      EXPECT_NEAR(pdot.x(), u_world.x(), 1e-12) << yaw;
      EXPECT_NEAR(pdot.y(), u_world.y(), 1e-12) << yaw;
      // Over a short time t the point moves by u t, up to O(t²).
      for (double t : {1e-2, 1e-3}) {
        const Pose2 after = drive(base, c.v, c.omega, t);
        const Vec2 moved = lookaheadPoint(after, L).p - lookaheadPoint(base, L).p;
        EXPECT_LT((moved - u_world * t).norm(), 5.0 * t * t) << "yaw " << yaw << " t " << t;
        EXPECT_GT(moved.norm(), 0.5 * u_world.norm() * t);
      }
    }
}

TEST(DiffDrive, TheOdometryVelocityOfThePointIsItsFiniteDifference) {
  const double L = 0.3, v = 0.4, omega = -0.9, t = 1e-4;
  Pose2 base;
  base.yaw = 1.2;
  const Pose2 after = drive(base, v, omega, t);
  const Vec2 fd = (lookaheadPoint(after, L).p - lookaheadPoint(base, L).p) / t;
  const Vec2 odom = lookaheadVelocity(base.yaw, Vec2(v, 0.0), omega, L);
  EXPECT_LT((fd - odom).norm(), 1e-3);
  // P is L ahead along the heading.
  const Pose2 p = lookaheadPoint(base, L);
  EXPECT_NEAR(p.p.x(), L * std::cos(1.2), 1e-12);
  EXPECT_NEAR(p.p.y(), L * std::sin(1.2), 1e-12);
  EXPECT_EQ(p.yaw, base.yaw);
}

TEST(DiffDrive, AUnicycleSteeredByItsPointReachesASidewaysGoal) {
  // A goal straight to the left of the base: a proportional command for P gets P there.
  const double L = 0.15, T = 0.1;
  Pose2 base;
  const Vec2 goal(0.0, 1.0);
  for (int k = 0; k < 200; ++k) {
    const Pose2 p = lookaheadPoint(base, L);
    Vec2 u = 1.5 * (goal - p.p);
    if (u.norm() > 0.5) u *= 0.5 / u.norm();
    const auto c = diffDriveCommand(DeployMapping::worldToBase(u, base.yaw), L);
    base = drive(base, c.v, c.omega, T);
  }
  EXPECT_LT((lookaheadPoint(base, L).p - goal).norm(), 0.01);
}

TEST(DiffDrive, TheLookaheadMustBePositive) {
  EXPECT_THROW(diffDriveCommand(Vec2(1, 0), 0.0), std::invalid_argument);
  EXPECT_THROW(diffDriveCommand(Vec2(1, 0), -0.1), std::invalid_argument);
  EXPECT_THROW(diffDriveCommand(Vec2(1, 0), NAN), std::invalid_argument);
}
