#include "fcmnet/smac/env.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>
#include <stdexcept>

namespace fcmnet::smac {

namespace {

/// Directions of the move actions 2..5 (SMAC Direction, SMAClite direction.py).
const Vec2 kDirection[4] = {{0, 1}, {0, -1}, {1, 0}, {-1, 0}};  // north, south, east, west

/// SMAClite's distance for an attacker that is attacked from beyond the scan radius (smaclite.py:
/// `potential_targets.append((unit, 2e9))`).
constexpr double kFarAttacker = 2e9;

std::string fmt(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

void checkRange(const char* field, double v, double lo, bool lo_open, double hi) {
  const bool ok = std::isfinite(v) && (lo_open ? v > lo : v >= lo) && v <= hi;
  if (!ok)
    throw std::invalid_argument(std::string("smac::Rules.") + field + " = " + fmt(v) +
                                ": must be in " + (lo_open ? "(" : "[") + fmt(lo) + ", " + fmt(hi) +
                                "]");
}

const Rules& validated(const Rules& r) {
  r.validate();
  return r;
}

}  // namespace

void Rules::validate() const {
  checkRange("step_mul", step_mul, 1, false, 1000);
  checkRange("ticks_per_second", ticks_per_second, 1, false, 1000);
  checkRange("move_amount", move_amount, 0, true, 100);
  checkRange("sight_range", sight_range, 0, true, 1000);
  checkRange("shoot_range", shoot_range, 0, true, 1000);
  checkRange("reward_death", reward_death, 0, false, 1e6);
  checkRange("reward_win", reward_win, 0, false, 1e6);
  checkRange("reward_scale_rate", reward_scale_rate, 0, true, 1e6);
  checkRange("group_spacing", group_spacing, 0, false, 10);
  checkRange("orca_time_horizon", orca_time_horizon, 0, true, 100);
  checkRange("orca_time_horizon_obst", orca_time_horizon_obst, 0, true, 100);
  checkRange("orca_neighbour_margin", orca_neighbour_margin, 0, false, 100);
}

Sizes sizesOf(const MapSpec& map) {
  Sizes s;
  const int bits = map.unit_type_bits;
  const int sa = map.ally_has_shields ? 1 : 0, se = map.enemy_has_shields ? 1 : 0;
  s.n_agents = map.num_agents;
  s.n_enemies = map.num_enemies;
  s.n_actions = kAttackFirst + map.num_enemies;
  s.move_feats = 4;
  s.enemy_feats = 4 + bits + 1 + se;  // SMAC get_obs_enemy_feats_size with obs_all_health
  s.ally_feats = 4 + bits + 1 + sa;   // get_obs_ally_feats_size, no obs_last_action
  s.own_feats = bits + 1 + sa;        // get_obs_own_feats_size with obs_own_health
  s.obs_dim =
      s.move_feats + s.n_enemies * s.enemy_feats + (s.n_agents - 1) * s.ally_feats + s.own_feats;
  s.ally_state_feats = 4 + sa + bits;   // get_state_size: nf_al
  s.enemy_state_feats = 3 + se + bits;  // nf_en
  s.state_dim = s.n_agents * s.ally_state_feats + s.n_enemies * s.enemy_state_feats +
                s.n_agents * s.n_actions;  // state_last_action
  return s;
}

uint64_t Env::episodeSeed(uint64_t seed, uint64_t episode) {
  return splitmix64(splitmix64(seed ^ 0x736D6163ULL) ^ episode);  // "smac"
}

Env::Env(const MapSpec& map, const UnitCatalog& units, uint64_t seed, const Rules& rules)
    : map_(map),
      catalog_(units),
      rules_(validated(rules)),
      sizes_(sizesOf(map)),
      seed_(seed),
      dt_(1.0 / rules.ticks_per_second),
      orca_(obstacleVertices(terrainRectangles(map)), map.num_agents + map.num_enemies,
            rules.orca_time_horizon, rules.orca_time_horizon_obst, 1.0 / rules.ticks_per_second) {
  if (map_.walkable.size() != size_t(map_.width) * size_t(map_.height))
    throw std::invalid_argument("smac::Env: map " + map_.name + ": walkable has " +
                                std::to_string(map_.walkable.size()) +
                                " cells, not width x height");
  int agents = 0, enemies = 0;
  bool seen_enemy = false;
  for (const GroupSpec& g : map_.groups) {
    if (g.ally && seen_enemy)
      throw std::invalid_argument("smac::Env: map " + map_.name +
                                  ": an ally group follows an enemy group");
    seen_enemy = seen_enemy || !g.ally;
    for (const auto& [type, count] : g.units) {
      if (type < 0 || type >= int(catalog_.types.size()))
        throw std::invalid_argument("smac::Env: map " + map_.name + ": unit type index " +
                                    std::to_string(type) + " is not in the catalog");
      (g.ally ? agents : enemies) += count;
      max_radius_ = std::max(max_radius_, catalog_.types[size_t(type)].radius());
    }
  }
  if (agents != map_.num_agents || enemies != map_.num_enemies || agents < 1 || enemies < 1)
    throw std::invalid_argument("smac::Env: map " + map_.name + ": group counts (" +
                                std::to_string(agents) + " allies, " + std::to_string(enemies) +
                                " enemies) disagree with num_agents / num_enemies");
  if (map_.unit_type_bits > 0 && map_.type_bit.size() != catalog_.types.size())
    throw std::invalid_argument("smac::Env: map " + map_.name +
                                ": type_bit does not match the catalog");
  const size_t n = size_t(agents + enemies);
  units_.reserve(n);
  order_.assign(n, 0);
  neighbours_.resize(n);
  nb_dist_.resize(n);
  last_actions_.assign(size_t(agents), -1);
  startEpisode();
}

void Env::reset() {
  ++episode_;
  startEpisode();
}

void Env::reset(uint64_t seed) {
  seed_ = seed;
  episode_ = 0;
  startEpisode();
}

void Env::startEpisode() {
  rng_.reseed(episodeSeed(seed_, episode_));
  units_.clear();
  for (const GroupSpec& g : map_.groups) placeGroup(g);
  max_reward_ = rules_.reward_death * sizes_.n_enemies + rules_.reward_win;
  for (Unit& u : units_) {
    if (u.ally) {
      u.order = Order::kStop;
    } else {
      // SMAClite reset: every enemy attack-moves to the attack point.
      u.order = Order::kAttackMove;
      u.order_pos = Vec2(map_.attack_x, map_.attack_y);
      max_reward_ += u.hp + u.shield;
    }
  }
  std::fill(last_actions_.begin(), last_actions_.end(), -1);
  steps_ = 0;
  ticks_ = 0;
  ended_ = won_ = false;
  episode_return_ = 0;
}

// SMAClite smaclite.py: SMACliteEnv.__place_group. The group's units fill a square grid of side
// ceil(sqrt(n)) row by row; units of a row touch edge to edge with group_spacing between them, a
// row is as tall as its largest unit, and the grid is centred on (x, y) by its widest row and its
// total height (empty rows included). Enemy groups are mirrored through their centre (rows go
// south and west), so that equal groups face each other.
void Env::placeGroup(const GroupSpec& g) {
  int n = 0;
  for (const auto& tc : g.units) n += tc.second;
  int side = 0;
  while (side * side < n) ++side;
  auto typeAt = [&](int k) {  // the k-th unit of the group, in file order
    for (const auto& [type, count] : g.units) {
      if (k < count) return type;
      k -= count;
    }
    return -1;
  };
  double height = (side - 1) * rules_.group_spacing, width = 0;
  for (int r = 0; r < side; ++r) {
    double row_radius = 0, row_width = 0;
    for (int c = 0; c < side && r * side + c < n; ++c) {
      const UnitType& t = catalog_.types[size_t(typeAt(r * side + c))];
      row_radius = std::max(row_radius, t.radius());
      row_width += t.size;
    }
    height += 2 * row_radius;
    width = std::max(width, row_width);
  }
  const double m = g.ally ? 1.0 : -1.0;
  const double x0 = g.x - m * width / 2;
  double y = g.y - m * height / 2, prev_row_radius = 0;
  for (int r = 0; r < side; ++r) {
    double row_radius = 0;
    for (int c = 0; c < side && r * side + c < n; ++c)
      row_radius = std::max(row_radius, catalog_.types[size_t(typeAt(r * side + c))].radius());
    y += m * (prev_row_radius + row_radius);
    prev_row_radius = row_radius;
    double x = x0, prev_unit_radius = 0;
    for (int c = 0; c < side && r * side + c < n; ++c) {
      const int type = typeAt(r * side + c);
      const UnitType& t = catalog_.types[size_t(type)];
      x += m * (prev_unit_radius + t.radius());
      prev_unit_radius = t.radius();
      Unit u;
      u.type = type;
      u.ally = g.ally;
      u.id_in_side = 0;
      for (const Unit& o : units_) u.id_in_side += o.ally == g.ally;
      u.pos = Vec2(x, y);
      u.hp = t.hp;
      u.shield = t.shield;
      units_.push_back(u);
      x += m * rules_.group_spacing;
    }
    y += m * rules_.group_spacing;
  }
}

int Env::aliveAllies() const {
  int k = 0;
  for (int a = 0; a < sizes_.n_agents; ++a) k += units_[size_t(a)].alive();
  return k;
}

int Env::aliveEnemies() const {
  int k = 0;
  for (int u = sizes_.n_agents; u < int(units_.size()); ++u) k += units_[size_t(u)].alive();
  return k;
}

bool Env::canMove(const Unit& u, int direction) const {
  // SMAC can_move / SMAClite __can_move: the cell move_amount / 2 ahead is inside and walkable.
  const Vec2 p = u.pos + kDirection[direction] * (rules_.move_amount / 2);
  if (!(p.x >= 0 && p.y >= 0 && p.x < map_.width && p.y < map_.height)) return false;
  return map_.isWalkable(int(p.x), int(p.y));
}

bool Env::availAction(int a, int action) const {
  if (a < 0 || a >= sizes_.n_agents || action < 0 || action >= sizes_.n_actions) return false;
  const Unit& u = units_[size_t(a)];
  if (!u.alive()) return action == kNoop;
  if (action == kNoop) return false;
  if (action == kStop) return true;
  if (action < kAttackFirst) return canMove(u, action - kNorth);
  const Unit& e = units_[size_t(sizes_.n_agents + action - kAttackFirst)];
  return e.alive() && absSq(e.pos - u.pos) <= rules_.shoot_range * rules_.shoot_range;
}

void Env::availActions(uint8_t* out) const {
  for (int a = 0; a < sizes_.n_agents; ++a)
    for (int k = 0; k < sizes_.n_actions; ++k)
      out[size_t(a) * sizes_.n_actions + k] = availAction(a, k) ? 1 : 0;
}

StepResult Env::step(const int* actions) {
  if (ended_)
    throw std::logic_error("smac::Env::step: the episode of map " + map_.name +
                           " has ended; call reset()");
  const int na = sizes_.n_agents;
  for (int a = 0; a < na; ++a) {
    if (!availAction(a, actions[a]))
      throw std::invalid_argument(
          "smac::Env::step: agent " + std::to_string(a) + ": action " + std::to_string(actions[a]) +
          " is not available (" +
          (units_[size_t(a)].alive() ? "alive: stop, open moves, attacks on live enemies within " +
                                           fmt(rules_.shoot_range)
                                     : std::string("dead: only no-op (0)")) +
          "; " + std::to_string(sizes_.n_actions) + " actions)");
  }
  for (int a = 0; a < na; ++a) {
    last_actions_[size_t(a)] = actions[a];
    Unit& u = units_[size_t(a)];
    if (!u.alive()) continue;
    const int act = actions[a];
    if (act == kStop) {
      u.order = Order::kStop;
    } else if (act < kAttackFirst) {
      u.order = Order::kMove;
      u.order_pos = u.pos + kDirection[act - kNorth] * rules_.move_amount;
    } else {
      u.order = Order::kAttackUnit;
      u.order_target = na + act - kAttackFirst;
    }
  }

  StepResult r;
  double reward = 0;
  for (int k = 0; k < rules_.step_mul; ++k) reward += runTick();
  r.won = aliveEnemies() == 0;
  if (r.won) reward += rules_.reward_win;
  r.terminated = r.won || aliveAllies() == 0;
  ++steps_;
  r.truncated = !r.terminated && steps_ >= map_.episode_limit;
  if (rules_.reward_scale) reward /= max_reward_ / rules_.reward_scale_rate;
  r.reward = reward;
  won_ = r.won;
  ended_ = r.terminated || r.truncated;
  episode_return_ += reward;
  return r;
}

double Env::runTick() {
  const int n = int(units_.size());
  // 1. Targets.
  for (int i = 0; i < n; ++i)
    if (units_[size_t(i)].alive()) cleanUpTarget(units_[size_t(i)]);
  // 2. Intents: targets picked, preferred velocities.
  for (int i = 0; i < n; ++i)
    if (units_[size_t(i)].alive()) prepareVelocity(units_[size_t(i)]);
  // 3. Collision avoidance.
  computeVelocities();
  // 4. The units act in a random order.
  int k = 0;
  for (int i = 0; i < n; ++i)
    if (units_[size_t(i)].alive()) order_[size_t(k++)] = i;
  rng_.shuffle(order_.data(), k);
  double reward = 0;
  for (int i = 0; i < k; ++i) {
    Unit& u = units_[size_t(order_[size_t(i)])];
    if (u.alive()) reward += actUnit(u);  // killed earlier in this tick: does nothing
  }
  // 5. Deaths.
  for (Unit& u : units_) {
    if (u.alive() || u.order == Order::kNone) continue;
    u.order = Order::kNone;
    u.target = -1;
    u.attacking = false;
    u.vel = u.pref_vel = u.next_vel = Vec2();
  }
  ++ticks_;
  return reward;
}

bool Env::withinAttackRange(const Unit& u, const Unit& t) const {
  // SMAClite unit.py: has_within_attack_range: edge-to-edge distance <= attack_range.
  const double reach = catalog_.types[size_t(u.type)].attack_range +
                       catalog_.types[size_t(t.type)].radius() +
                       catalog_.types[size_t(u.type)].radius();
  return absSq(t.pos - u.pos) <= reach * reach;
}

void Env::cleanUpTarget(Unit& u) {
  const int self = int(&u - units_.data());
  switch (u.order) {
    case Order::kAttackUnit:  // AttackUnitCommand: the ordered target while it lives
      u.target = units_[size_t(u.order_target)].alive() ? u.order_target : -1;
      break;
    case Order::kAttackMove: {  // AttackMoveCommand.clean_up_target
      if (u.target < 0) break;
      const Unit& t = units_[size_t(u.target)];
      if (!t.alive())
        u.target = -1;
      else if (t.target == self)
        break;  // never lose a live target that is attacking you
      else if (!withinAttackRange(u, t))
        u.target = -1;
      break;
    }
    default:
      u.target = -1;
  }
}

void Env::moveTowards(Unit& u, Vec2 p) {
  // SMAClite MoveCommand.prepare_velocity: full speed straight at the point.
  const double speed = catalog_.types[size_t(u.type)].speed;
  const Vec2 d = p - u.pos;
  const double dist = norm(d);
  u.pref_vel = (speed == 0 || dist == 0) ? Vec2() : d * (speed / dist);
}

void Env::prepareAttack(Unit& u, int target) {
  // SMAClite AttackUnitCommand.prepare_velocity: walk until in range, then stand and attack.
  const Unit& t = units_[size_t(target)];
  if (!withinAttackRange(u, t) ||
      !catalog_.types[size_t(u.type)].canTarget(catalog_.types[size_t(t.type)].plane)) {
    moveTowards(u, t.pos);
    return;
  }
  u.attacking = true;
  u.pref_vel = Vec2();
}

void Env::prepareVelocity(Unit& u) {
  u.attacking = false;
  u.pref_vel = Vec2();
  switch (u.order) {
    case Order::kMove:
      moveTowards(u, u.order_pos);
      break;
    case Order::kAttackUnit:
      // As SMAClite: an ordered target that died this agent step is still walked to and shot at
      // (no damage), until the next order.
      prepareAttack(u, u.order_target);
      break;
    case Order::kAttackMove:
      if (u.target < 0) {
        u.target = pickTarget(int(&u - units_.data()));
        if (u.target < 0) {
          moveTowards(u, u.order_pos);
          break;
        }
      }
      prepareAttack(u, u.target);
      break;
    default:
      break;
  }
}

// SMAClite AttackMoveCommand.__pick_target_damage over the candidates smaclite.py gathers: the
// opposing units within minimum_scan_range + max_radius (centres), kept when their edge is within
// minimum_scan_range or they are attacking this unit; plus every unit attacking this unit, at
// distance 2e9. The nearest wins (ties: the lowest index).
int Env::pickTarget(int self) const {
  const Unit& u = units_[size_t(self)];
  const UnitType& ut = catalog_.types[size_t(u.type)];
  const double scan = ut.minimum_scan_range;
  const double query_sq = (scan + max_radius_) * (scan + max_radius_);
  const int begin = u.ally ? sizes_.n_agents : 0;
  const int end = u.ally ? int(units_.size()) : sizes_.n_agents;
  int best = -1;
  double best_key = 0;
  for (int i = begin; i < end; ++i) {
    const Unit& v = units_[size_t(i)];
    if (!v.alive()) continue;
    const UnitType& vt = catalog_.types[size_t(v.type)];
    if (!ut.canTarget(vt.plane)) continue;
    const bool attacking_me = v.target == self;
    const double d_sq = absSq(v.pos - u.pos);
    double key;
    if (d_sq <= query_sq) {
      const double d = std::sqrt(d_sq);
      if (d < scan + vt.radius() || attacking_me)
        key = d;
      else
        continue;
    } else if (attacking_me) {
      key = kFarAttacker;
    } else {
      continue;
    }
    if (best < 0 || key < best_key) {
      best = i;
      best_key = key;
    }
  }
  return best;
}

void Env::computeVelocities() {
  const int n = int(units_.size());
  for (int i = 0; i < n; ++i) {
    Unit& u = units_[size_t(i)];
    if (!u.alive()) continue;
    if (u.pref_vel.isZero()) {
      u.next_vel = Vec2();
      continue;
    }
    const UnitType& ut = catalog_.types[size_t(u.type)];
    // Neighbours: same plane, centres within max_radius + own radius (+ margin), nearest first.
    const double reach = max_radius_ + ut.radius() + rules_.orca_neighbour_margin;
    int k = 0;
    for (int j = 0; j < n; ++j) {
      const Unit& v = units_[size_t(j)];
      if (j == i || !v.alive() || catalog_.types[size_t(v.type)].plane != ut.plane) continue;
      const double d_sq = absSq(v.pos - u.pos);
      if (d_sq > reach * reach) continue;
      nb_dist_[size_t(k)] = {d_sq, j};
      for (int q = k; q > 0 && nb_dist_[size_t(q)].first < nb_dist_[size_t(q - 1)].first; --q)
        std::swap(nb_dist_[size_t(q)], nb_dist_[size_t(q - 1)]);
      ++k;
    }
    for (int q = 0; q < k; ++q) {
      const Unit& v = units_[size_t(nb_dist_[size_t(q)].second)];
      OrcaNeighbour& o = neighbours_[size_t(q)];
      o.pos = v.pos;
      o.vel = v.vel;
      o.radius = catalog_.types[size_t(v.type)].radius();
      o.moving = !v.pref_vel.isZero();
    }
    OrcaAgent self;
    self.pos = u.pos;
    self.vel = u.vel;
    self.pref_vel = u.pref_vel;
    self.radius = ut.radius();
    self.max_speed = ut.speed;
    self.avoid_obstacles = ut.plane == Plane::kGround;
    u.next_vel = orca_.newVelocity(self, neighbours_.data(), k);
  }
}

// SMAClite unit.py: Unit.game_step, then the order's execute().
double Env::actUnit(Unit& u) {
  const UnitType& t = catalog_.types[size_t(u.type)];
  u.vel = u.next_vel;
  u.pos += u.vel * dt_;
  if (u.cooldown > 0) u.cooldown = std::max(0.0, u.cooldown - dt_);
  if (u.shield_cooldown > 0) u.shield_cooldown = std::max(0.0, u.shield_cooldown - dt_);
  if (u.shield_cooldown == 0 && u.shield < t.shield)
    u.shield = std::min(u.shield + catalog_.shield_regen_per_s * dt_, t.shield);
  if (t.hp_regen_per_s > 0 && u.hp < t.hp) u.hp = std::min(u.hp + t.hp_regen_per_s * dt_, t.hp);

  int target = -1;
  switch (u.order) {
    case Order::kAttackUnit:
      target = u.order_target;
      break;
    case Order::kAttackMove:
      target = u.target;
      break;
    case Order::kStop:
      u.target = -1;
      return 0;
    default:
      return 0;
  }
  if (target < 0 || !u.attacking) return 0;
  u.attacking = false;
  if (u.cooldown > 0) return 0;
  u.cooldown = t.cooldown_s;
  return attack(u, target);
}

double Env::attack(Unit& u, int target) {
  const UnitType& ut = catalog_.types[size_t(u.type)];
  const Unit& tu = units_[size_t(target)];
  auto hitAll = [&](Unit& v) {
    const double amount = ut.hitDamage(catalog_.types[size_t(v.type)]);
    double r = 0;
    for (int k = 0; k < ut.attacks; ++k) r += takeDamage(v, amount);
    return r;
  };
  if (ut.targeter == Targeter::kStandard) return hitAll(units_[size_t(target)]);

  // kLaserBeam (SMAClite LaserBeamTargeter): a beam_width x beam_height rectangle centred on the
  // target, its width across the line of fire; every opposing unit whose circle touches it is hit
  // (those with centres within half the rectangle's diagonal of the target's, as SMAClite's
  // neighbour query).
  const Vec2 fire = tu.pos - u.pos;
  const double len = norm(fire);
  const Vec2 along = len > 0 ? fire / len : Vec2(0, 1);
  const Vec2 across(-along.y, along.x);
  const double hw = ut.beam_width / 2, hh = ut.beam_height / 2;
  const double reach_sq = hw * hw + hh * hh;
  const Vec2 centre = tu.pos;
  const int begin = u.ally ? sizes_.n_agents : 0;
  const int end = u.ally ? int(units_.size()) : sizes_.n_agents;
  double r = 0;
  for (int i = begin; i < end; ++i) {
    Unit& v = units_[size_t(i)];
    if (!v.alive()) continue;
    const Vec2 rel = v.pos - centre;
    if (absSq(rel) > reach_sq) continue;
    const double a = std::max(0.0, std::fabs(dot(rel, across)) - hw);
    const double b = std::max(0.0, std::fabs(dot(rel, along)) - hh);
    const double rv = catalog_.types[size_t(v.type)].radius();
    if (a * a + b * b <= rv * rv) r += hitAll(v);
  }
  return r;
}

// SMAClite unit.py: Unit.take_damage. Returns the reward: what the hit took off an enemy's shield
// and hit points, + reward_death if it killed it; 0 for allies.
double Env::takeDamage(Unit& v, double amount) {
  if (!v.alive()) return 0;
  const UnitType& t = catalog_.types[size_t(v.type)];
  if (t.shield > 0) v.shield_cooldown = catalog_.shield_regen_delay_s;
  double reward = 0;
  if (v.shield > 0) {
    const double absorbed = std::min(amount, v.shield);
    v.shield -= absorbed;
    amount -= absorbed;
    reward += absorbed;
  }
  const double dealt = std::max(0.0, std::min(amount - t.armor, v.hp));
  v.hp -= dealt;
  reward += dealt;
  if (v.ally) return 0;
  if (v.hp == 0) reward += rules_.reward_death;
  return reward;
}

void Env::writeObservation(int a, float* out) const {
  const Sizes& s = sizes_;
  std::fill(out, out + s.obs_dim, 0.0f);
  const Unit& u = units_[size_t(a)];
  if (!u.alive()) return;
  const double sight = rules_.sight_range;
  for (int d = 0; d < 4; ++d) out[d] = canMove(u, d) ? 1.0f : 0.0f;
  auto writeUnit = [&](float* f, const Unit& v, float first, double dist, bool shields) {
    const UnitType& vt = catalog_.types[size_t(v.type)];
    f[0] = first;
    f[1] = float(dist / sight);
    f[2] = float((v.pos.x - u.pos.x) / sight);
    f[3] = float((v.pos.y - u.pos.y) / sight);
    f[4] = float(v.hp / vt.hp);
    int k = 5;
    if (shields) f[k++] = vt.shield > 0 ? float(v.shield / vt.shield) : 0.0f;
    if (map_.unit_type_bits > 0) f[k + map_.type_bit[size_t(v.type)]] = 1.0f;
  };
  float* enemies = out + s.move_feats;
  for (int j = 0; j < s.n_enemies; ++j) {
    const Unit& e = units_[size_t(s.n_agents + j)];
    if (!e.alive()) continue;
    const double dist = norm(e.pos - u.pos);
    if (!(dist < sight)) continue;
    writeUnit(enemies + size_t(j) * s.enemy_feats, e,
              availAction(a, kAttackFirst + j) ? 1.0f : 0.0f, dist, map_.enemy_has_shields);
  }
  float* allies = enemies + size_t(s.n_enemies) * s.enemy_feats;
  for (int b = 0; b < s.n_agents; ++b) {
    if (b == a) continue;
    const Unit& v = units_[size_t(b)];
    if (!v.alive()) continue;
    const double dist = norm(v.pos - u.pos);
    if (!(dist < sight)) continue;
    writeUnit(allies + size_t(b - (b > a)) * s.ally_feats, v, 1.0f, dist, map_.ally_has_shields);
  }
  float* own = allies + size_t(s.n_agents - 1) * s.ally_feats;
  const UnitType& ut = catalog_.types[size_t(u.type)];
  own[0] = float(u.hp / ut.hp);
  int k = 1;
  if (map_.ally_has_shields) own[k++] = ut.shield > 0 ? float(u.shield / ut.shield) : 0.0f;
  if (map_.unit_type_bits > 0) own[k + map_.type_bit[size_t(u.type)]] = 1.0f;
}

void Env::observation(int a, float* out) const {
  if (a < 0 || a >= sizes_.n_agents)
    throw std::out_of_range("smac::Env::observation: agent " + std::to_string(a) + " of " +
                            std::to_string(sizes_.n_agents));
  writeObservation(a, out);
}

void Env::observations(float* out) const {
  for (int a = 0; a < sizes_.n_agents; ++a) writeObservation(a, out + size_t(a) * sizes_.obs_dim);
}

void Env::state(float* out) const {
  const Sizes& s = sizes_;
  std::fill(out, out + s.state_dim, 0.0f);
  const double cx = map_.width / 2.0, cy = map_.height / 2.0;
  for (int i = 0; i < int(units_.size()); ++i) {
    const Unit& u = units_[size_t(i)];
    if (!u.alive()) continue;
    const UnitType& t = catalog_.types[size_t(u.type)];
    float* f = u.ally ? out + size_t(i) * s.ally_state_feats
                      : out + size_t(s.n_agents) * s.ally_state_feats +
                            size_t(u.id_in_side) * s.enemy_state_feats;
    int k = 0;
    f[k++] = float(u.hp / t.hp);
    if (u.ally) f[k++] = float(u.cooldown / t.cooldown_s);  // SMAClite: cooldown / max_cooldown
    f[k++] = float((u.pos.x - cx) / map_.width);
    f[k++] = float((u.pos.y - cy) / map_.height);
    if (u.ally ? map_.ally_has_shields : map_.enemy_has_shields)
      f[k++] = t.shield > 0 ? float(u.shield / t.shield) : 0.0f;
    if (map_.unit_type_bits > 0) f[k + map_.type_bit[size_t(u.type)]] = 1.0f;
  }
  float* last =
      out + size_t(s.n_agents) * s.ally_state_feats + size_t(s.n_enemies) * s.enemy_state_feats;
  for (int a = 0; a < s.n_agents; ++a)
    if (last_actions_[size_t(a)] >= 0) last[size_t(a) * s.n_actions + last_actions_[size_t(a)]] = 1;
}

void Env::setPosition(int u, Vec2 p) {
  Unit& x = units_.at(size_t(u));
  x.pos = p;
  x.vel = Vec2();
}

void Env::setHealth(int u, double hp, double shield) {
  Unit& x = units_.at(size_t(u));
  const UnitType& t = catalog_.types[size_t(x.type)];
  x.hp = std::clamp(hp, 0.0, t.hp);
  x.shield = std::clamp(shield, 0.0, t.shield);
  if (!x.alive()) {
    x.order = Order::kNone;
    x.target = -1;
    x.attacking = false;
    x.vel = Vec2();
  }
}

void Env::setOrder(int u, Order order, Vec2 p, int target) {
  Unit& x = units_.at(size_t(u));
  if (!x.alive())
    throw std::invalid_argument("smac::Env::setOrder: unit " + std::to_string(u) + " is dead");
  if (order == Order::kAttackUnit && (target < 0 || target >= int(units_.size())))
    throw std::invalid_argument("smac::Env::setOrder: kAttackUnit needs a target unit, got " +
                                std::to_string(target));
  x.order = order;
  x.order_pos = p;
  x.order_target = target;
  x.target = -1;
}

double Env::hit(int u, double amount) {
  return takeDamage(units_.at(size_t(u)), amount);
}

}  // namespace fcmnet::smac
