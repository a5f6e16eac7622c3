#pragma once
/// @file smac_test_util.h
/// Shared by the test_smac_* tests: the shipped data, small open maps for hand-worked fights, a
/// target dummy, random legal actions, and a tick-by-tick driver.
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "fcmnet/smac/data.h"
#include "fcmnet/smac/env.h"

namespace fcmnet::smac::test {

inline const char* kConfigDir = "config/smac";

inline UnitCatalog shippedUnits() {
  return loadUnits(std::string(kConfigDir) + "/units.json");
}

inline MapSpec shippedMap(const std::string& name, const UnitCatalog& units) {
  return loadMap(mapPath(kConfigDir, name), units);
}

/// The shipped catalog plus two target dummies that stand still and never fight back: "dummy"
/// (10000 hp, no shield, no armour, no attributes, size 1) and "armored_dummy" (the same with the
/// armored attribute). They can only attack air units and there are none, so an attack on them is
/// never answered.
inline UnitCatalog unitsWithDummies() {
  UnitCatalog c = shippedUnits();
  UnitType d;
  d.name = "dummy";
  d.hp = 10000;
  d.damage = 0;
  d.cooldown_s = 1;
  d.attack_range = 0.1;
  d.minimum_scan_range = 0;
  d.speed = 0;
  d.size = 1;
  d.plane = Plane::kGround;
  d.valid_targets = 1u << int(Plane::kAir);
  c.types.push_back(d);
  d.name = "armored_dummy";
  d.attributes = 1u << int(Attribute::kArmored);
  c.types.push_back(d);
  return c;
}

/// A 32 x 32 map, all walkable, one group per listed unit type and count: allies around (8, 16),
/// enemies around (24, 16); the enemies attack-move to `attack`.
inline MapSpec openMap(const UnitCatalog& c, const std::vector<std::pair<std::string, int>>& allies,
                       const std::vector<std::pair<std::string, int>>& enemies,
                       int episode_limit = 100000, Vec2 attack = Vec2(8, 16)) {
  MapSpec m;
  m.name = "open";
  m.width = m.height = 32;
  m.walkable.assign(32 * 32, 1);
  m.episode_limit = episode_limit;
  m.attack_x = attack.x;
  m.attack_y = attack.y;
  m.type_bit.assign(c.types.size(), -1);
  auto add = [&](bool ally, const std::vector<std::pair<std::string, int>>& list, double x) {
    for (const auto& [name, count] : list) {
      GroupSpec g;
      g.ally = ally;
      g.x = x;
      g.y = 16;
      const int t = c.find(name);
      if (t < 0) throw std::invalid_argument("openMap: no unit type " + name);
      g.units.emplace_back(t, count);
      m.groups.push_back(g);
      (ally ? m.num_agents : m.num_enemies) += count;
      (ally ? m.ally_has_shields : m.enemy_has_shields) |= c.types[size_t(t)].shield > 0;
      x += ally ? -3 : 3;
    }
  };
  add(true, allies, 8);
  add(false, enemies, 24);
  return m;
}

/// Rules with one tick per agent step (to follow a fight tick by tick).
inline Rules tickRules() {
  Rules r;
  r.step_mul = 1;
  return r;
}

/// A uniformly random available action per agent.
inline std::vector<int> randomLegalActions(const Env& env, Rng& rng) {
  std::vector<int> a(size_t(env.numAgents()));
  std::vector<int> legal;
  for (int i = 0; i < env.numAgents(); ++i) {
    legal.clear();
    for (int k = 0; k < env.numActions(); ++k)
      if (env.availAction(i, k)) legal.push_back(k);
    a[size_t(i)] = legal[size_t(rng.uniformInt(legal.size()))];
  }
  return a;
}

/// The same action for every live agent (no-op for the dead).
inline std::vector<int> allDo(const Env& env, int action) {
  std::vector<int> a(size_t(env.numAgents()));
  for (int i = 0; i < env.numAgents(); ++i) a[size_t(i)] = env.ally(i).alive() ? action : kNoop;
  return a;
}

}  // namespace fcmnet::smac::test
