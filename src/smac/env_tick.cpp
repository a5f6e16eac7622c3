// One game tick of the environment (SMAClite smaclite.py: SMACliteEnv.__world_step): targets,
// intents, velocities (ORCA), every unit acting in a random order, damage and deaths.
#include <algorithm>
#include <cmath>

#include "fcmnet/smac/env.h"

namespace fcmnet::smac {

namespace {
/// SMAClite's distance for an attacker that is attacked from beyond the scan radius (smaclite.py:
/// `potential_targets.append((unit, 2e9))`).
constexpr double kFarAttacker = 2e9;
}  // namespace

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
  shuffle(rng_, order_.data(), k);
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

}  // namespace fcmnet::smac
