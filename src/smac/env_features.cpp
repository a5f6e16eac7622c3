// The environment's observations and state (SMAC get_obs_agent / get_state with its defaults;
// docs/smac.md lists the features).
#include <algorithm>
#include <string>

#include "fcmnet/smac/env.h"

namespace fcmnet::smac {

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

}  // namespace fcmnet::smac
