#include "fcmnet/sim/deploy_mapping.h"

#include <cmath>
#include <stdexcept>
#include <string>

#include "range_check.h"

namespace fcmnet::sim {

namespace {

void checkRange(const char* field, double value, double lo, bool lo_open, double hi) {
  detail::checkRange("DeployMappingOptions", field, value, lo, lo_open, hi, false);
}

}  // namespace

void DeployMappingOptions::validate() const {
  checkRange("scale_m", scale_m, 0, true, 1e4);
  checkRange("origin_x_m", origin_x_m, -1e7, false, 1e7);
  checkRange("origin_y_m", origin_y_m, -1e7, false, 1e7);
  checkRange("origin_yaw_rad", origin_yaw_rad, -M_PI, false, M_PI);
  checkRange("rate_hz", rate_hz, 0, true, 1000);
  checkRange("max_speed_mps", max_speed_mps, 0, true, 100);
  checkRange("stale_s", stale_s, 0, true, 60);
  checkRange("goal_stale_s", goal_stale_s, 0, false, 3600);
  arena.validate();
}

DeployMapping::DeployMapping(const DeployMappingOptions& options) : opt_(options) {
  opt_.validate();
  c_ = std::cos(opt_.origin_yaw_rad);
  s_ = std::sin(opt_.origin_yaw_rad);
  vel_factor_ = opt_.scale_m * opt_.arena.dt_s * opt_.rate_hz;
}

Vec2 DeployMapping::worldToArena(const Vec2& p) const {
  const Vec2 d = p - Vec2(opt_.origin_x_m, opt_.origin_y_m);
  return Vec2(c_ * d.x() + s_ * d.y(), -s_ * d.x() + c_ * d.y()) / opt_.scale_m;
}

Vec2 DeployMapping::arenaToWorld(const Vec2& a) const {
  const Vec2 d = a * opt_.scale_m;
  return Vec2(opt_.origin_x_m + c_ * d.x() - s_ * d.y(), opt_.origin_y_m + s_ * d.x() + c_ * d.y());
}

Vec2 DeployMapping::worldVelocityToArena(const Vec2& v) const {
  return Vec2(c_ * v.x() + s_ * v.y(), -s_ * v.x() + c_ * v.y()) / vel_factor_;
}

Vec2 DeployMapping::arenaVelocityToWorld(const Vec2& u) const {
  const Vec2 d = u * vel_factor_;
  return Vec2(c_ * d.x() - s_ * d.y(), s_ * d.x() + c_ * d.y());
}

void DeployMapping::observation(int i, const Vec2& p_world, const Vec2& v_world,
                                const std::vector<Vec2>& goals_world, float* out) const {
  const int n = static_cast<int>(goals_world.size());
  if (i < 0 || i >= n)
    throw std::invalid_argument("DeployMapping::observation: robot " + std::to_string(i) + " of " +
                                std::to_string(n));
  std::vector<Vec2> goals(n);
  for (int j = 0; j < n; ++j) goals[j] = j == i ? Vec2::Zero() : worldToArena(goals_world[j]);
  writeObservation(i, n, worldToArena(p_world), worldVelocityToArena(v_world), goals.data(), out);
}

Vec2 DeployMapping::nextArenaVelocity(const Vec2& u, int action) const {
  if (action < 0 || action >= kNumActions)
    throw std::invalid_argument("DeployMapping: action " + std::to_string(action) +
                                ": must be in 0..4");
  // As Arena::step in single precision: v * (1 - damping), then the impulse F * (1/m) * dt.
  static const float kDir[kNumActions][2] = {{0, 0}, {-1, 0}, {1, 0}, {0, -1}, {0, 1}};
  const float keep = float(1.0 - opt_.arena.damping);
  const float impulse =
      float(opt_.arena.force_newtons) * (1.0f / float(opt_.arena.mass_kg)) * float(opt_.arena.dt_s);
  const float x = float(u.x()) * keep + kDir[action][0] * impulse;
  const float y = float(u.y()) * keep + kDir[action][1] * impulse;
  return Vec2(x, y);
}

Vec2 DeployMapping::worldToBase(const Vec2& v, double yaw) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  return Vec2(c * v.x() + s * v.y(), -s * v.x() + c * v.y());
}

Vec2 DeployMapping::baseToWorld(const Vec2& v, double yaw) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  return Vec2(c * v.x() - s * v.y(), s * v.x() + c * v.y());
}

Vec2 DeployMapping::clamp(const Vec2& v) const {
  const double norm = v.norm();
  if (!(norm > opt_.max_speed_mps)) return v;
  return v * (opt_.max_speed_mps / norm);
}

Vec2 DeployMapping::command(const Pose2& pose, const Vec2& v_world, int action) const {
  const Vec2 u = nextArenaVelocity(worldVelocityToArena(v_world), action);
  return clamp(worldToBase(arenaVelocityToWorld(u), pose.yaw));
}

bool DeployMapping::stale(bool have, double stamp_s, double now_s, double max_age_s) {
  if (!have) return true;
  const double age = now_s - stamp_s;
  return !(std::fabs(age) <= max_age_s);  // NaN is stale too
}

TeamStep teamStep(uint64_t tick, uint64_t episode_tick) {
  constexpr uint64_t kSpan = uint64_t(1) << 31;
  const uint64_t since = tick >= episode_tick ? tick - episode_tick : 0;
  TeamStep s;
  s.episode = episode_tick + (since / kSpan) * kSpan;
  s.step = static_cast<uint32_t>(since % kSpan);
  return s;
}

uint64_t tickAtOrBefore(double t_s, double period_s) {
  const double k = t_s / period_s;
  if (!(k > 0)) return 0;
  return static_cast<uint64_t>(std::floor(k + 1e-6));
}

uint64_t tickAtOrAfter(double t_s, double period_s) {
  const double k = t_s / period_s;
  if (!(k > 0)) return 0;
  return static_cast<uint64_t>(std::ceil(k - 1e-6));
}

}  // namespace fcmnet::sim
