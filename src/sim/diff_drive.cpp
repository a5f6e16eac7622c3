#include "fcmnet/sim/diff_drive.h"

#include <cmath>
#include <stdexcept>

#include "range_check.h"

namespace fcmnet::sim {

Pose2 lookaheadPoint(const Pose2& base, double L) {
  Pose2 p = base;
  p.p += L * Vec2(std::cos(base.yaw), std::sin(base.yaw));
  return p;
}

Vec2 lookaheadVelocity(double yaw, const Vec2& v_base, double omega, double L) {
  return DeployMapping::baseToWorld(Vec2(v_base.x(), v_base.y() + omega * L), yaw);
}

DiffDriveCommand diffDriveCommand(const Vec2& v_point_base, double L) {
  detail::checkRange("diffDriveCommand", "lookahead_m", L, 0, true, 1e4, false);
  return DiffDriveCommand{v_point_base.x(), v_point_base.y() / L};
}

}  // namespace fcmnet::sim
