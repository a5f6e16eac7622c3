#pragma once
/// @file env.h
/// A StarCraft-style micromanagement environment: SMAC's task (`oxwhirl/smac`) on SMAClite's
/// mechanics (`uoe-agents/smaclite`), without the game. ROS-free. docs/smac.md has the rules,
/// where each comes from, and what differs from SMAClite and from SMAC.
///
/// One agent step (Env::step) = Rules::step_mul = 8 game ticks of 1/16 s (SMAC's step_mul 8;
/// SMAClite's STEP_MUL 8 ticks at TICKS_PER_SECOND 16), i.e. 0.5 s of game time. The agents'
/// actions are SMAC's: 0 no-op (dead only), 1 stop, 2..5 move 2 units north/south/east/west,
/// 6 + j attack enemy j. The enemies attack-move towards the map's attack point. One tick, in
/// SMAClite's order (smaclite.py: SMACliteEnv.__world_step):
///  1. targets: an ally attacking j keeps j while j lives; an attack-moving enemy drops a dead
///     target, and a live one that is out of attack range unless that one is attacking it;
///  2. intents: an attack-moving enemy without a target picks the nearest ally whose edge is
///     within its minimum_scan_range, or else the nearest ally attacking it; a unit whose target
///     is within attack range stands and attacks, otherwise it walks towards the target (or the
///     attack point, or its move order's point) at full speed;
///  3. velocities: ORCA (orca.h) turns each unit's preferred velocity into a collision-free one;
///  4. the units act one by one in a fresh random order (the only randomness; Env's seed): each
///     moves, counts its cooldowns down by a tick, regenerates shield (once 10 s passed since its
///     last hit, 2 per second) and hit points, and attacks if it stands in range with its weapon
///     ready (then its cooldown restarts); a unit killed earlier in the tick does nothing;
///  5. units at 0 hit points are dead.
/// A hit does `damage + bonus` (per hit, `attacks` hits); the shield absorbs first, the rest loses
/// `armor` and comes off the hit points.
///
/// Reward (SMAC's defaults, computed the way SMAClite does): the hit points and shield taken off
/// enemies, +10 per enemy killed, +200 when the last enemy dies, nothing for the allies' losses,
/// all divided by max_reward / 20 with max_reward = 10 n_enemies + 200 + Σ enemies' (hp + shield),
/// so that a won episode without shield regeneration returns 20. Terminated: a side is dead.
/// Truncated: SMAC's episode limit reached first.
///
/// Observation and state: SMAC's defaults (obs_all_health, obs_own_health, no last actions, no
/// pathing grid, no terrain height, no time step; state_last_action on, no time step):
///   obs   = move (4) | enemies (n_e x (5 + shield_e + bits)) | allies ((n_a - 1) x (5 + shield_a
///           + bits)) | own (1 + shield_a + bits)
///   state = allies (n_a x (4 + shield_a + bits)) | enemies (n_e x (3 + shield_e + bits)) |
///           last actions (n_a x n_actions, one-hot)
/// (shield_x: 1 if that side has shields; bits: the map's unit_type_bits). Dead units' features
/// are zeros; a dead agent's observation is all zeros.
///
/// Deterministic: every trajectory is a function of (map, units, rules, seed, episode index,
/// actions); the same inputs give bitwise-identical observations, states and rewards. step()
/// does not allocate.

#include <cstdint>
#include <string>
#include <vector>

#include "fcmnet/smac/data.h"
#include "fcmnet/smac/orca.h"
#include "fcmnet/smac/shuffle.h"

namespace fcmnet::smac {

/// The environment's constants, SMAC's and SMAClite's (docs/smac.md cites each).
struct Rules {
  int step_mul = 8;           ///< game ticks per agent step (SMAC step_mul, SMAClite STEP_MUL)
  int ticks_per_second = 16;  ///< SMAClite unit.py: TICKS_PER_SECOND
  double move_amount = 2;     ///< how far a move order points (SMAC move_amount, MOVE_AMOUNT)
  double sight_range = 9;     ///< observation radius (SMAC unit_sight_range)
  double shoot_range = 6;     ///< centre distance for the attack actions (SMAC unit_shoot_range)
  double reward_death = 10;   ///< per enemy killed (SMAC reward_death_value)
  double reward_win = 200;    ///< when the last enemy dies (SMAC reward_win)
  bool reward_scale = true;   ///< divide by max_reward / reward_scale_rate (SMAC reward_scale)
  double reward_scale_rate = 20;      ///< (SMAC reward_scale_rate)
  double group_spacing = 0.05;        ///< gap between placed units (SMAClite GROUP_BUFFER)
  double orca_time_horizon = 1;       ///< [s] (SMAClite rvo2.py: TAU)
  double orca_time_horizon_obst = 1;  ///< [s] (TAU_OBST)
  /// Ours: added to the ORCA neighbour radius (max_radius + own radius, SMAClite's). 0, SMAClite's
  /// choice, sees a neighbour only once the two touch, so two units closing fast may overlap by up
  /// to a tick of closing before they part; a margin sees them coming.
  double orca_neighbour_margin = 0;

  /// @throw std::invalid_argument naming the field, the value and the allowed range.
  void validate() const;
};

/// Sizes of a map's vectors, as SMAC's get_obs_size / get_state_size / get_total_actions.
struct Sizes {
  int n_agents = 0, n_enemies = 0;
  int n_actions = 0;    ///< 6 + n_enemies
  int move_feats = 4;   ///< can move north, south, east, west
  int enemy_feats = 0;  ///< per enemy: attackable, distance, dx, dy, health, [shield], [type]
  int ally_feats = 0;   ///< per other ally: visible, distance, dx, dy, health, [shield], [type]
  int own_feats = 0;    ///< health, [shield], [type]
  int obs_dim = 0;      ///< move + n_enemies enemy + (n_agents - 1) ally + own
  int ally_state_feats = 0;   ///< health, cooldown, x, y, [shield], [type]
  int enemy_state_feats = 0;  ///< health, x, y, [shield], [type]
  int state_dim = 0;          ///< n_agents ally + n_enemies enemy + n_agents x n_actions
};
Sizes sizesOf(const MapSpec& map);

/// Action indices (SMAC): 0 no-op, 1 stop, 2 north (+y), 3 south, 4 east (+x), 5 west, 6 + j.
enum Action : int {
  kNoop = 0,
  kStop = 1,
  kNorth = 2,
  kSouth = 3,
  kEast = 4,
  kWest = 5,
  kAttackFirst = 6
};

/// A unit's standing order.
enum class Order : uint8_t {
  kNone,        ///< dead
  kStop,        ///< stand still, attack nothing (SMAClite StopCommand; allies before a step)
  kMove,        ///< walk to `order_pos` (SMAClite MoveCommand)
  kAttackUnit,  ///< attack `order_target`, walking into range first (AttackUnitCommand)
  kAttackMove,  ///< walk to `order_pos`, fighting what comes in range (AttackMoveCommand)
};

/// One unit's state. Units are numbered allies first (0..n_agents), then enemies.
struct Unit {
  int type = 0;  ///< index in the catalog
  bool ally = true;
  int id_in_side = 0;  ///< agent index / enemy index
  Vec2 pos, vel;       ///< [units], [units/s]
  double hp = 0, shield = 0;
  double cooldown = 0;         ///< seconds until the weapon is ready
  double shield_cooldown = 0;  ///< seconds until the shield regenerates
  Order order = Order::kStop;
  Vec2 order_pos;
  int order_target = -1;   ///< unit index (kAttackUnit)
  int target = -1;         ///< the unit it is attacking this tick, or -1
  bool attacking = false;  ///< stands in range of its target this tick
  Vec2 pref_vel, next_vel;
  bool alive() const { return hp > 0; }
};

struct StepResult {
  double reward = 0;        ///< the team's reward (scaled when Rules::reward_scale)
  bool terminated = false;  ///< a side is dead
  bool truncated = false;   ///< the episode limit was reached and no side is dead
  bool won = false;         ///< all enemies are dead
};

class Env {
 public:
  /// Builds the environment and starts episode 0. Episode e's tick orders are drawn from an
  /// Rng seeded with `episodeSeed(seed, e)`. @throw std::invalid_argument for bad rules.
  Env(const MapSpec& map, const UnitCatalog& units, uint64_t seed, const Rules& rules = Rules());

  /// Starts the next episode (units at their places, full health, enemies attack-moving).
  void reset();
  /// Starts episode 0 of `seed`.
  void reset(uint64_t seed);

  /// One agent step. `actions`: n_agents values, each available (availAction).
  /// @throw std::invalid_argument naming the agent and the action (the env is then unchanged);
  /// std::logic_error after the episode ended (terminated or truncated) until reset().
  StepResult step(const int* actions);

  /// Whether agent `a` may take `action` now: dead -> only no-op; alive -> stop, the moves whose
  /// point move_amount / 2 ahead is a walkable cell inside the map, attack j when enemy j is
  /// alive within shoot_range (centre distance, <=) (SMAC get_avail_agent_actions).
  bool availAction(int a, int action) const;
  /// n_agents x n_actions, row-major, 1 = available.
  void availActions(uint8_t* out) const;
  /// Agent a's observation, sizes().obs_dim floats.
  void observation(int a, float* out) const;
  /// All agents' observations, n_agents x obs_dim.
  void observations(float* out) const;
  /// The global state, sizes().state_dim floats.
  void state(float* out) const;

  const Sizes& sizes() const { return sizes_; }
  int numAgents() const { return sizes_.n_agents; }
  int numEnemies() const { return sizes_.n_enemies; }
  int numActions() const { return sizes_.n_actions; }
  int obsDim() const { return sizes_.obs_dim; }
  int stateDim() const { return sizes_.state_dim; }
  int episodeLimit() const { return map_.episode_limit; }

  /// Agent steps taken in this episode.
  int episodeStep() const { return steps_; }
  /// Game ticks run in this episode.
  int64_t tick() const { return ticks_; }
  bool ended() const { return ended_; }
  bool won() const { return won_; }
  int aliveAllies() const;
  int aliveEnemies() const;
  /// The reward's divisor before scaling: 10 n_enemies + 200 + Σ enemies' max (hp + shield).
  double maxReward() const { return max_reward_; }
  /// Sum of this episode's (scaled) rewards.
  double episodeReturn() const { return episode_return_; }

  const Unit& unit(int u) const { return units_[u]; }
  const Unit& ally(int a) const { return units_[a]; }
  const Unit& enemy(int j) const { return units_[sizes_.n_agents + j]; }
  int numUnits() const { return int(units_.size()); }
  const UnitType& typeOf(int u) const { return catalog_.types[units_[u].type]; }
  const MapSpec& map() const { return map_; }
  const UnitCatalog& catalog() const { return catalog_; }
  const Rules& rules() const { return rules_; }
  uint64_t seed() const { return seed_; }
  uint64_t episode() const { return episode_; }

  /// Tests and tools. Moves unit u (velocity zero).
  void setPosition(int u, Vec2 p);
  /// Sets unit u's hit points and shield (0 hit points kills it), leaving its shield delay.
  void setHealth(int u, double hp, double shield);
  /// Gives enemy j (or ally) an order: kStop, kMove to p, kAttackMove to p, kAttackUnit on unit
  /// `target`. Allies' orders are replaced by every step().
  void setOrder(int u, Order order, Vec2 p = Vec2(), int target = -1);
  /// Hits unit u once for `amount` as an attack would (shield, armour, shield delay); returns the
  /// reward it would count (unscaled; 0 for allies).
  double hit(int u, double amount);

  /// The seed of episode e's Rng (a pure function of both).
  static uint64_t episodeSeed(uint64_t seed, uint64_t episode);

 private:
  void startEpisode();
  void placeGroup(const GroupSpec& g);
  double runTick();
  void cleanUpTarget(Unit& u);
  void prepareVelocity(Unit& u);
  void prepareAttack(Unit& u, int target);
  void moveTowards(Unit& u, Vec2 p);
  int pickTarget(int u) const;
  void computeVelocities();
  double actUnit(Unit& u);
  double attack(Unit& u, int target);
  double takeDamage(Unit& v, double amount);
  bool withinAttackRange(const Unit& u, const Unit& t) const;
  bool canMove(const Unit& u, int direction) const;
  void writeObservation(int a, float* out) const;

  MapSpec map_;
  UnitCatalog catalog_;
  Rules rules_;
  Sizes sizes_;
  uint64_t seed_ = 0, episode_ = 0;
  Rng rng_;
  double dt_ = 1.0 / 16;
  double max_radius_ = 0;
  double max_reward_ = 1;
  Orca orca_;
  std::vector<Unit> units_;
  std::vector<int> last_actions_;
  std::vector<int> order_;                       ///< scratch: the tick's acting order
  std::vector<OrcaNeighbour> neighbours_;        ///< scratch
  std::vector<std::pair<double, int>> nb_dist_;  ///< scratch
  int steps_ = 0;
  int64_t ticks_ = 0;
  bool ended_ = false, won_ = false;
  double episode_return_ = 0;
};

}  // namespace fcmnet::smac
