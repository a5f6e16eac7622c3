// The environment: rules and sizes, episodes and placement, masks, the agent step, and the
// setters for tests. One tick's mechanics are env_tick.cpp, observations and state
// env_features.cpp.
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
