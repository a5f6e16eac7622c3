#pragma once
/// @file base_team.h
/// n simulated holonomic bases for deploy mode's tests (base_sim_node), ROS-free. Each follows
/// its velocity command (base frame: x forward, y left, yaw rate) with a first-order lag: over a
/// period h with the command c held (in the world frame), v(t) = c + (v0 - c) e^(-t/tau), and the
/// position moves by the exact integral, c h + (v0 - c) tau (1 - e^(-h/tau)) (tau = 0: v = c at
/// once). Optional velocity noise (the applied command is c ⊙ (1 + sigma ε), ε ~ N(0, 1) per axis
/// and period) and command latency (a command takes effect `latency_steps` periods after it
/// arrived).

#include <cstdint>
#include <deque>
#include <vector>

#include "fcmnet/core/random.h"
#include "fcmnet/sim/deploy_mapping.h"

namespace fcmnet::sim {

struct BaseTeamOptions {
  int robots = 5;             ///< [1, 64]
  double period_s = 0.1;      ///< (0, 10]
  double tau_s = 0.05;        ///< lag time constant [s], [0, 10]
  double velocity_noise = 0;  ///< relative noise sigma, [0, 1]
  int latency_steps = 0;      ///< [0, 100]
  uint64_t seed = 0;          ///< noise
  /// @throw std::invalid_argument naming the field, the value and the allowed range.
  void validate() const;
};

class BaseTeam {
 public:
  explicit BaseTeam(const BaseTeamOptions& options);
  int size() const { return static_cast<int>(pose_.size()); }
  /// Puts base i at `pose`, at rest, forgetting its queued commands.
  void place(int i, const Pose2& pose);
  /// Base i's command from now on (base frame, m/s and rad/s); it stays until replaced.
  void command(int i, const Vec2& v_base, double yaw_rate);
  /// Advances every base by one period.
  void step();
  const Pose2& pose(int i) const { return pose_[i]; }
  Vec2 velocity(int i) const { return vel_[i]; }  ///< world frame [m/s]
  double yawRate(int i) const { return wz_[i]; }

 private:
  struct Cmd {
    Vec2 v = Vec2::Zero();
    double wz = 0.0;
  };
  BaseTeamOptions opt_;
  Rng rng_;
  std::vector<Pose2> pose_;
  std::vector<Vec2> vel_;
  std::vector<double> wz_;
  std::vector<Cmd> latest_;
  std::vector<std::deque<Cmd>> queue_;  ///< commands waiting out the latency
};

}  // namespace fcmnet::sim
