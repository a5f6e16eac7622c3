#include "fcmnet/sim/base_team.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace fcmnet::sim {

namespace {
void check(const char* field, double v, double lo, bool lo_open, double hi) {
  if (!(std::isfinite(v) && (lo_open ? v > lo : v >= lo) && v <= hi))
    throw std::invalid_argument(std::string("BaseTeamOptions.") + field + " = " +
                                std::to_string(v) + ": must be in " + (lo_open ? "(" : "[") +
                                std::to_string(lo) + ", " + std::to_string(hi) + "]");
}
}  // namespace

void BaseTeamOptions::validate() const {
  check("robots", robots, 1, false, 64);
  check("period_s", period_s, 0, true, 10);
  check("tau_s", tau_s, 0, false, 10);
  check("velocity_noise", velocity_noise, 0, false, 1);
  check("latency_steps", latency_steps, 0, false, 100);
}

BaseTeam::BaseTeam(const BaseTeamOptions& options)
    : opt_(options),
      rng_(counterHash(options.seed, 0x62617365ULL)),
      pose_(options.robots),
      vel_(options.robots, Vec2::Zero()),
      wz_(options.robots, 0.0),
      latest_(options.robots),
      queue_(options.robots) {
  opt_.validate();
}

void BaseTeam::place(int i, const Pose2& pose) {
  pose_.at(i) = pose;
  vel_[i] = Vec2::Zero();
  wz_[i] = 0.0;
  latest_[i] = Cmd{};
  queue_[i].clear();
}

void BaseTeam::command(int i, const Vec2& v_base, double yaw_rate) {
  latest_.at(i) = Cmd{v_base, yaw_rate};
}

void BaseTeam::step() {
  const double h = opt_.period_s;
  const double decay = opt_.tau_s > 0 ? std::exp(-h / opt_.tau_s) : 0.0;
  for (int i = 0; i < size(); ++i) {
    // Latency: the command applied now is the one that arrived latency_steps periods ago.
    // (None yet right after place(): the base stays at rest.)
    auto& q = queue_[i];
    q.push_back(latest_[i]);
    const size_t depth = static_cast<size_t>(opt_.latency_steps) + 1;
    while (q.size() > depth) q.pop_front();
    const Cmd c = q.size() == depth ? q.front() : Cmd{};
    Vec2 cw = DeployMapping::baseToWorld(c.v, pose_[i].yaw);
    if (opt_.velocity_noise > 0) {
      cw.x() *= 1.0 + opt_.velocity_noise * rng_.normal();
      cw.y() *= 1.0 + opt_.velocity_noise * rng_.normal();
    }
    const Vec2 v0 = vel_[i];
    const Vec2 moved =
        opt_.tau_s > 0 ? Vec2(cw * h + (v0 - cw) * opt_.tau_s * (1.0 - decay)) : Vec2(cw * h);
    pose_[i].p += moved;
    vel_[i] = cw + (v0 - cw) * decay;
    // The yaw follows its rate with the same lag.
    const double w0 = wz_[i];
    pose_[i].yaw += opt_.tau_s > 0 ? c.wz * h + (w0 - c.wz) * opt_.tau_s * (1.0 - decay) : c.wz * h;
    pose_[i].yaw = std::remainder(pose_[i].yaw, 2.0 * M_PI);
    wz_[i] = c.wz + (w0 - c.wz) * decay;
  }
}

}  // namespace fcmnet::sim
