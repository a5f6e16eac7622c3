#pragma once
/// @file deploy_mapping.h
/// Deploy mode's math (docs/design.md §5, "Deploy mode"), ROS-free: the map between a robot's world
/// frame (metres, seconds, REP 103/105) and the arena the policy was trained in (arena units, the
/// arena's step dt), the observation built from measured poses and goals exactly as the arena
/// builds it (writeObservation), the velocity command that the arena's dynamics give after an
/// action, and the staleness rule.
///
/// The map: an arena point a is the world point `origin + R(origin_yaw) · scale_m · a`. One
/// control period (1/rate_hz of world time) is one arena step of `arena.dt_s`, so world time runs
/// `time_scale = period / arena.dt_s` times the arena's (1 at the defaults, 10 Hz and dt 0.1 s):
/// an arena velocity u [units/s] is the world velocity `R(origin_yaw) · u · scale_m / time_scale`.
///
/// The command after action a, from the arena velocity u now (the robot's measured velocity
/// mapped into the arena): the arena's update `u' = (1 - damping) u + (F/m) dt e_a` (arena.h;
/// 0.75 u + 0.5 e_a at the defaults), mapped back to the world, rotated into the base frame
/// (the robot's yaw in the world frame), and clamped to `max_speed_mps` (direction kept). A base
/// that follows the command within the period moves as the arena robot would: the arena moves a
/// robot by u' dt in the step.

#include <vector>

#include "fcmnet/sim/arena.h"

namespace fcmnet::sim {

/// Checked by validate() (DeployMapping's constructor calls it).
struct DeployMappingOptions {
  double scale_m = 1.0;         ///< metres per arena unit, (0, 1e4]
  double origin_x_m = 0.0;      ///< the arena's origin in the world frame [m]
  double origin_y_m = 0.0;      ///< [m]
  double origin_yaw_rad = 0.0;  ///< the arena's x axis in the world frame [rad], [-pi, pi]
  double rate_hz = 10.0;        ///< control rate: one arena step per period [Hz], (0, 1000]
  double max_speed_mps = 2.0;   ///< command speed limit [m/s], (0, 100]
  double stale_s = 0.5;         ///< a pose older than this is stale [s], (0, 60]
  /// A goal not received again within this is stale [s]; 0: goals never go stale (latched goals
  /// hold until replaced). [0, 3600]
  double goal_stale_s = 0.0;
  /// The dynamics the policy was trained with (force_newtons, mass_kg, damping, dt_s).
  ArenaOptions arena;

  /// @throw std::invalid_argument naming the field, the value and the allowed range.
  void validate() const;
};

/// A robot's planar pose in the world frame: position [m] and yaw [rad].
struct Pose2 {
  Vec2 p = Vec2::Zero();
  double yaw = 0.0;
};

class DeployMapping {
 public:
  /// @throw std::invalid_argument for invalid options.
  explicit DeployMapping(const DeployMappingOptions& options);
  const DeployMappingOptions& options() const { return opt_; }
  double period() const { return 1.0 / opt_.rate_hz; }  ///< [s]

  Vec2 worldToArena(const Vec2& p_world) const;
  Vec2 arenaToWorld(const Vec2& p_arena) const;
  /// World velocity [m/s] -> arena velocity [units per arena second].
  Vec2 worldVelocityToArena(const Vec2& v_world) const;
  Vec2 arenaVelocityToWorld(const Vec2& v_arena) const;

  /// Robot i's observation (obsDim(n) floats, as Arena::observation): its world position and
  /// velocity, and all n goals in the world frame (`goals_world[i]`, its own, is not read).
  void observation(int i, const Vec2& p_world, const Vec2& v_world,
                   const std::vector<Vec2>& goals_world, float* out) const;
  /// The arena's velocity after `action` (0..4) from arena velocity u: (1 - damping) u + (F/m) dt
  /// e_a, in float as the arena computes it. @throw std::invalid_argument for a bad action.
  Vec2 nextArenaVelocity(const Vec2& u, int action) const;
  /// The command after `action` for a robot at `pose` moving at `v_world`: the world velocity of
  /// nextArenaVelocity, in the base frame (rotated by -pose.yaw), clamped to max_speed_mps [m/s].
  Vec2 command(const Pose2& pose, const Vec2& v_world, int action) const;
  /// `v` with its norm limited to max_speed_mps (direction kept).
  Vec2 clamp(const Vec2& v) const;
  /// A world velocity in the base frame of a robot at yaw, and back.
  static Vec2 worldToBase(const Vec2& v_world, double yaw);
  static Vec2 baseToWorld(const Vec2& v_base, double yaw);

  /// The staleness rule: data stamped `stamp_s` is stale at `now_s` when it is more than
  /// `max_age_s` old, or stamped more than `max_age_s` in the future (a clock that disagrees), or
  /// absent.
  static bool stale(bool have, double stamp_s, double now_s, double max_age_s);
  bool poseStale(bool have, double stamp_s, double now_s) const {
    return stale(have, stamp_s, now_s, opt_.stale_s);
  }
  /// A goal last received at `received_s`: stale when absent, or when goal_stale_s > 0 and it is
  /// older than that.
  bool goalStale(bool have, double received_s, double now_s) const {
    return !have || (opt_.goal_stale_s > 0 && stale(true, received_s, now_s, opt_.goal_stale_s));
  }

 private:
  DeployMappingOptions opt_;
  double c_, s_;       ///< cos, sin of origin_yaw
  double vel_factor_;  ///< world m/s per arena unit/s: scale_m · dt / period
};

/// The team's step id for control tick k (k = the control time / period, an integer; all robots
/// of a team share the clock) in the episode that began at tick `episode_tick` (<= k): episode =
/// `episode_tick`, step = k - episode_tick. Steps past 2^31 start a new episode id every 2^31
/// steps (the message's step is 32 bits), the same on every robot.
struct TeamStep {
  uint64_t episode = 0;
  uint32_t step = 0;
};
TeamStep teamStep(uint64_t tick, uint64_t episode_tick);
/// The control tick of time t_s >= 0: the last tick at or before t (a time within 1e-6 periods of
/// a tick counts as that tick, so exact tick stamps survive rounding).
uint64_t tickAtOrBefore(double t_s, double period_s);
/// The first tick at or after t_s >= 0 (same tolerance): where an episode stamped t_s begins.
uint64_t tickAtOrAfter(double t_s, double period_s);

}  // namespace fcmnet::sim
