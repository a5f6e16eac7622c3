#pragma once
/// @file arena.h
/// The hidden-goal path-finding arena (docs/design.md §3) on Bullet (`btDiscreteDynamicsWorld`).
/// ROS-free.
///
/// n robots move in the plane; each has a goal that only the others observe. Per step, in order:
/// 1. actions: robot i gets a force of `force_newtons` along its action's axis
///    (0 no-op, 1 -x, 2 +x, 3 -y, 4 +y);
/// 2. integration (Bullet): `v <- (1 - damping) v + (F / m) dt;  p <- p + v dt`
///    (damping 0.25 per step, no speed cap; exact when no contact is active);
/// 3. goals: each goal independently teleports to a fresh uniform position with probability
///    `goal_teleport_prob`;
/// 4. rewards, with `d_i` the squared distance of robot i to its own goal:
///    `r_i = λ·(-(d_i(t) - d_i(t-1)) - penalty) + (1 - λ)·(-(1/n)·Σ_j d_j(t))`, λ = 0.8,
///    penalty = 0.2. `d_i(t-1)` is the distance at the end of the previous step (or at reset),
///    i.e. measured with the goal as it was *before* this step's teleport, as in the reference
///    (`marmotlab/FCMNet`, scenarios.py: `previous_distance` is the last `current_distance`); a
///    teleport therefore shows up in that step's reward;
/// 5. done: all `d_i < success_radius_m²` (success) or `max_steps` steps (time-out).
///
/// How Bullet's step maps onto that update (Bullet 3.24, `btDiscreteDynamicsWorld::
/// internalSingleStepSimulation`): `predictUnconstraintMotion` calls `btRigidBody::applyDamping`
/// (`v *= (1 - d_bt)^dt`), then the constraint solver adds the external-force impulse
/// `F·(1/m)·dt` to the damped velocity (`btSolverBody::m_externalForceImpulse`, written back in
/// `solveGroupCacheFriendlyFinish`), then `integrateTransforms` moves `p += v·dt` with the new
/// velocity. Damping before impulse before position is exactly the reference's order. Bullet's own
/// damping is set to zero and the arena multiplies the velocity by exactly `1 - damping` (0.75f,
/// exact in float) before each step, instead of `d_bt = 1 - 0.75^(1/dt)` whose `pow` would round.
/// Gravity is zero, bodies never sleep, the linear factor (1, 1, 0) keeps them in the plane and the
/// angular factor 0 keeps them from spinning. `stepSimulation(dt, 0)` runs exactly one internal
/// step of length dt.
///
/// Presets:
/// - `reference`: robots do not collide (collision mask 0: the broadphase never pairs them).
/// - `bullet_contacts` *(ours)*: sphere robots of `robot_radius_m` that collide (no friction, no
///   restitution), optional static walls at ±`wall_half_extent_m`; a step is split into
///   `contact_substeps` (k, default 10) internal steps of dt/k. The damping and the whole impulse
///   `F·dt` are applied before the first substep, so that free motion still equals the closed form
///   above; in contact it does not. Robots pushed into a crowd or a wall overlap by at most ~0.01 m
///   (10% of a diameter) at k = 10 (0.02 at k = 6, 0.09 at k = 1: Bullet detects a contact only
///   at the start of a substep).
///
/// Bullet here is single precision (btScalar = float): positions and velocities are float and are
/// reported as such (converted to double); goals, distances and rewards are double.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "fcmnet/core/random.h"

namespace fcmnet::sim {

/// Planar position / velocity [m], [m/s].
using Vec2 = Eigen::Vector2d;

/// Number of actions (0 no-op, 1 -x, 2 +x, 3 -y, 4 +y).
constexpr int kNumActions = 5;

/// Actor observation size for n robots: own position (2), own velocity (2), the other robots'
/// goals (2(n-1)).
inline int obsDim(int n) {
  return 4 + 2 * (n - 1);
}
/// Critic state size for n robots: own position, own goal, own velocity, all positions, all goals,
/// all velocities.
inline int stateDim(int n) {
  return 6 + 6 * n;
}

/// Writes robot i's actor observation, obsDim(n) floats: its position, its velocity, then the
/// other robots' goals in index order (`goals[i]` is not read). Arena::observation writes this
/// for its own state; deploy mode (deploy_mapping.h) builds it from measured poses and goals.
void writeObservation(int i, int n, const Vec2& position, const Vec2& velocity, const Vec2* goals,
                      float* out);

/// Arena parameters, SI units in the names. Checked by validate() (the Arena constructor calls it).
struct ArenaOptions {
  int num_agents = 5;                 ///< robots, [2, 16]
  std::string preset = "reference";   ///< "reference" | "bullet_contacts"
  double force_newtons = 5.0;         ///< action force [N], (0, 1000]
  double mass_kg = 1.0;               ///< robot mass [kg], (0, 1000]
  double dt_s = 0.1;                  ///< step length [s], (0, 1]
  double damping = 0.25;              ///< velocity lost per step (v <- (1 - damping) v), [0, 1)
  double goal_teleport_prob = 0.005;  ///< per goal and step, [0, 1]
  double success_radius_m = 0.1;      ///< done when every robot is closer than this, (0, 10]
  double spawn_half_extent_m = 1.0;   ///< robots and goals uniform in [-h, h]², (0, 100]
  int max_steps = 1024;               ///< time limit [steps], [1, 1e8]
  double reward_own_weight = 0.8;     ///< λ in the reward, [0, 1]
  double step_penalty = 0.2;          ///< per-step penalty in the own term, [0, 100]
  // bullet_contacts only:
  double robot_radius_m = 0.05;     ///< sphere radius [m], (0, 0.5]
  bool walls = false;               ///< static walls around the arena
  double wall_half_extent_m = 1.5;  ///< wall inner faces at ±this [m], > spawn + radius
  int contact_substeps = 10;        ///< internal Bullet steps per step, [1, 64]

  /// @throw std::invalid_argument naming the field, the value and the allowed range.
  void validate() const;
  bool contacts() const { return preset == "bullet_contacts"; }
};

struct StepResult {
  bool done = false;     ///< the episode ended at this step (success or time-out)
  bool success = false;  ///< every robot within success_radius_m of its goal
  bool timeout = false;  ///< max_steps reached without success
};

/// One arena: one Bullet world with n robots. Not copyable; movable only through a pointer.
class Arena {
 public:
  /// Builds the world and starts episode 0. Episode e's initial state and goal teleports are drawn
  /// from an `Rng` seeded with `counterHash(seed, e)`, so they depend on (seed, e) alone, never on
  /// the actions. @throw std::invalid_argument for invalid options.
  Arena(const ArenaOptions& options, uint64_t seed);
  ~Arena();
  Arena(const Arena&) = delete;
  Arena& operator=(const Arena&) = delete;

  /// Starts a new episode: robots at rest at uniform positions (bullet_contacts: not overlapping),
  /// goals uniform, one per robot.
  void reset();
  /// Advances one step. `actions`: n values in 0..4.
  /// @throw std::invalid_argument naming the robot and the value (the arena is then unchanged).
  StepResult step(const int* actions);

  /// Writes obsDim(n) floats: own position, own velocity, the other robots' goals in index order.
  void observation(int i, float* out) const;
  /// Writes stateDim(n) floats: own position, own goal, own velocity, then all positions, all
  /// goals, all velocities (index order, self included).
  void criticState(int i, float* out) const;
  /// Per-robot rewards of the last step (zeros right after reset).
  const std::vector<double>& rewards() const { return rewards_; }
  /// Sum over the episode's steps of the mean (over robots) reward.
  double episodeReturn() const { return episode_return_; }

  Vec2 position(int i) const { return pos_[i]; }  ///< [m]
  Vec2 velocity(int i) const { return vel_[i]; }  ///< [m/s]
  Vec2 goal(int i) const { return goal_[i]; }     ///< [m]
  /// Squared distance of robot i to its own goal [m²].
  double squaredDistance(int i) const { return dist_[i]; }
  /// Whether robot i is within the success radius of its goal (the episode succeeds when all are).
  bool atGoal(int i) const { return dist_[i] < opt_.success_radius_m * opt_.success_radius_m; }
  /// Steps taken in the current episode.
  int stepCount() const { return steps_; }
  /// Index of the current episode among those this arena started (0-based).
  uint64_t episode() const { return episode_; }
  /// Goal teleports in the current episode.
  int teleportCount() const { return teleports_; }
  int numAgents() const { return n_; }
  uint64_t seed() const { return seed_; }
  const ArenaOptions& options() const { return opt_; }

  /// Moves robot i to `p` at velocity `v` (tests, tools; the ROS world node's "set state").
  /// Distances are updated; rewards are not.
  void setRobotState(int i, const Vec2& p, const Vec2& v);
  /// Moves goal i to `g` (distances are updated).
  void setGoal(int i, const Vec2& g);

  /// The arena's complete dynamic state as bytes: episode index, the episode's RNG, every
  /// robot's position and velocity (Bullet's own values), goals, distances, last rewards and the
  /// episode's counters. restoreState() of these bytes into an arena with the same options (any
  /// seed: the seed is part of the state) continues bit-exactly, which makes a resumed training
  /// run equal to the uninterrupted one. Contact caches of the bullet_contacts preset (manifolds,
  /// warm-start impulses) are not part of it: they are cleared on restore, as at an episode start.
  std::string saveState() const;
  /// @throw std::invalid_argument when the bytes are not a state of an arena with n robots.
  void restoreState(const std::string& bytes);

  /// When on, step() accumulates the wall time spent inside btDiscreteDynamicsWorld::
  /// stepSimulation (benchmarks).
  void setProfiling(bool on) { profiling_ = on; }
  double bulletSeconds() const { return bullet_seconds_; }

 private:
  void readBack();
  /// Puts robot i's body at p with velocity v, at rest otherwise, no pending force; with contacts
  /// its manifolds are forgotten.
  void placeRobot(int i, const Vec2& p, const Vec2& v);
  void updateDistances();
  void startEpisode();

  struct Bullet;
  ArenaOptions opt_;
  int n_;
  uint64_t seed_;
  uint64_t episode_ = 0;
  Rng rng_;
  std::unique_ptr<Bullet> bt_;
  std::vector<Vec2> pos_, vel_, goal_;
  std::vector<double> dist_, rewards_;
  int steps_ = 0;
  int teleports_ = 0;
  double episode_return_ = 0.0;
  bool profiling_ = false;
  double bullet_seconds_ = 0.0;
};

}  // namespace fcmnet::sim
