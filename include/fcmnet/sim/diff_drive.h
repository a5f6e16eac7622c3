#pragma once
/// @file diff_drive.h
/// Deploy mode on differential-drive bases (deploy_node `~drive: diff`), ROS-free: the team steers
/// a look-ahead point P, `lookahead_m` = L ahead of the base along its heading, which a unicycle
/// can move in any direction: for a base at yaw θ driving at speed v with yaw rate ω,
/// Ṗ = R(θ) (v, L ω). So P stands in for the arena robot: its position and velocity go into the
/// observation, and the command for P (the arena's next velocity, in the base frame, u) becomes
/// v = u_x, ω = u_y / L, which gives Ṗ = u at once; over a period the heading turns by ω T, so P's
/// velocity turns with it (an error of order ω T, small for L well above the distance per period).

#include "fcmnet/sim/deploy_mapping.h"

namespace fcmnet::sim {

/// The look-ahead point of a base at `base` (world frame): L ahead along its heading, same yaw.
Pose2 lookaheadPoint(const Pose2& base, double lookahead_m);
/// P's world velocity for a base at yaw with base-frame velocity v_base and yaw rate omega:
/// R(yaw) (v_x, v_y + omega L) (v_y is 0 on a differential drive; odometry may report it).
Vec2 lookaheadVelocity(double yaw, const Vec2& v_base, double omega, double lookahead_m);

/// A differential drive's command: forward speed [m/s] and yaw rate [rad/s].
struct DiffDriveCommand {
  double v = 0.0;
  double omega = 0.0;
};
/// The command that moves P at `v_point_base` (P's velocity in the base frame, e.g.
/// DeployMapping::command for P): v = x, omega = y / L.
/// @throw std::invalid_argument unless lookahead_m > 0.
DiffDriveCommand diffDriveCommand(const Vec2& v_point_base, double lookahead_m);

}  // namespace fcmnet::sim
