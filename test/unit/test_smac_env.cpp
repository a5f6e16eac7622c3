// The micromanagement environment (docs/smac.md): SMAC's sizes, placement as SMAClite's, action
// masks, observation and state contents, the enemy's attack-move, truncation, the seven maps run
// to their end with random legal actions, and determinism from the seed.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "smac_test_util.h"

namespace fcmnet::smac {
namespace {

using test::allDo;
using test::openMap;
using test::randomLegalActions;
using test::shippedMap;
using test::shippedUnits;

// SMAC's get_obs_size / get_state_size / get_total_actions with its defaults (obs_all_health,
// obs_own_health, state_last_action; no unit-type bits on these maps). Per map, with s_a / s_e the
// ally / enemy shield bits (Protoss):
//   actions = 6 + n_e
//   obs     = 4 + n_e (5 + s_e) + (n_a - 1)(5 + s_a) + (1 + s_a)
//   state   = n_a (4 + s_a) + n_e (3 + s_e) + n_a x actions
// 2m_vs_1z  (2, 1, s_e):        obs 4 + 6 + 5 + 1 = 16;      state 8 + 4 + 14 = 26
// 3m        (3, 3):             obs 4 + 15 + 10 + 1 = 30;    state 12 + 9 + 27 = 48
// 2c_vs_64zg (2, 64, s_a):      obs 4 + 320 + 6 + 2 = 332;   state 10 + 192 + 140 = 342
// 3s_vs_3z  (3, 3, s_a, s_e):   obs 4 + 18 + 12 + 2 = 36;    state 15 + 12 + 27 = 54
// 3s_vs_4z  (3, 4, s_a, s_e):   obs 4 + 24 + 12 + 2 = 42;    state 15 + 16 + 30 = 61
// 10m_vs_11m (10, 11):          obs 4 + 55 + 45 + 1 = 105;   state 40 + 33 + 170 = 243
// 5m_vs_6m  (5, 6):             obs 4 + 30 + 20 + 1 = 55;    state 20 + 18 + 60 = 98
TEST(SmacEnv, SizesAreSmacs) {
  const UnitCatalog c = shippedUnits();
  struct Expect {
    const char* name;
    int actions, obs, state;
  };
  const Expect expect[] = {{"2m_vs_1z", 7, 16, 26},      {"3m", 9, 30, 48},
                           {"2c_vs_64zg", 70, 332, 342}, {"3s_vs_3z", 9, 36, 54},
                           {"3s_vs_4z", 10, 42, 61},     {"10m_vs_11m", 17, 105, 243},
                           {"5m_vs_6m", 12, 55, 98}};
  for (const Expect& e : expect) {
    SCOPED_TRACE(e.name);
    const MapSpec m = shippedMap(e.name, c);
    const Sizes s = sizesOf(m);
    EXPECT_EQ(s.n_actions, e.actions);
    EXPECT_EQ(s.obs_dim, e.obs);
    EXPECT_EQ(s.state_dim, e.state);
    // The general formula, SMAC's get_obs_size, term by term.
    const int sa = m.ally_has_shields, se = m.enemy_has_shields, na = m.num_agents,
              ne = m.num_enemies;
    EXPECT_EQ(s.obs_dim, 4 + ne * (5 + se) + (na - 1) * (5 + sa) + 1 + sa);
    EXPECT_EQ(s.state_dim, na * (4 + sa) + ne * (3 + se) + na * (6 + ne));
    Env env(m, c, 0);
    EXPECT_EQ(env.obsDim(), e.obs);
    EXPECT_EQ(env.stateDim(), e.state);
    EXPECT_EQ(env.numActions(), e.actions);
  }
  // With unit-type bits (SMAC 2s3z: 2 stalkers + 3 zealots a side, 2 bits): obs 80, state 120.
  MapSpec m = openMap(c, {{"stalker", 2}, {"zealot", 3}}, {{"stalker", 2}, {"zealot", 3}});
  m.unit_type_bits = 2;
  m.type_bit[size_t(c.find("stalker"))] = 0;
  m.type_bit[size_t(c.find("zealot"))] = 1;
  EXPECT_EQ(sizesOf(m).obs_dim, 80);
  EXPECT_EQ(sizesOf(m).state_dim, 120);
}

// SMAClite's __place_group for 3m: 3 marines (size 0.75) on a 2 x 2 grid, spacing 0.05; the
// group is 1.5 wide (its widest row) and 2 x 0.375 + 0.05 + 2 x 0.375 = 1.55 tall. Allies around
// (9, 16): x0 = 9 - 0.75 = 8.25, first row at y = 16 - 0.775 + 0.375 = 15.6: (8.625, 15.6),
// (8.625 + 0.375 + 0.05 + 0.375 = 9.425, 15.6); second row at 15.6 + 0.05 + 0.75 = 16.4:
// (8.625, 16.4). Enemies around (23, 16) mirrored: (23.375, 16.4), (22.575, 16.4), (23.375, 15.6).
// 2c_vs_64zg's colossi (size 2) around (16, 16): the grid is 2 x 2, 4 wide, 2 + 0.05 tall:
// (15, 15.975), (17.05, 15.975).
TEST(SmacEnv, PlacementAsSmaclite) {
  const UnitCatalog c = shippedUnits();
  Env env(shippedMap("3m", c), c, 0);
  const double expect[6][2] = {{8.625, 15.6},  {9.425, 15.6},  {8.625, 16.4},
                               {23.375, 16.4}, {22.575, 16.4}, {23.375, 15.6}};
  for (int u = 0; u < 6; ++u) {
    EXPECT_NEAR(env.unit(u).pos.x, expect[u][0], 1e-12) << u;
    EXPECT_NEAR(env.unit(u).pos.y, expect[u][1], 1e-12) << u;
    EXPECT_EQ(env.unit(u).ally, u < 3);
    EXPECT_EQ(env.unit(u).id_in_side, u % 3);
  }
  Env zg(shippedMap("2c_vs_64zg", c), c, 0);
  // The colossi (size 2) around (8, 16): the grid is 2 x 2, 4 wide, 2 + 0.05 tall.
  EXPECT_NEAR(zg.ally(0).pos.x, 7, 1e-12);
  EXPECT_NEAR(zg.ally(0).pos.y, 15.975, 1e-12);
  EXPECT_NEAR(zg.ally(1).pos.x, 9.05, 1e-12);
  // Four groups of 16 zerglings (size 0.75), 4 x 4 each, mirrored around their centres. SMAClite
  // centres a group on its widest row's sizes alone (4 x 0.75 = 3) and its full height (4 x 0.75 +
  // 3 x 0.05 = 3.15): the first group, around (22, 8), has x from 22 + 1.5 - 0.375 = 23.125 west in
  // steps of 0.8 to 20.725 and y from 8 + 1.575 - 0.375 = 9.2 south to 6.8; the last, around
  // (22, 24), reaches y = 25.2. Every zergling starts east of x = 20, the colossi west of x = 10.
  double lo_x = 1e9, hi_x = -1e9, lo_y = 1e9, hi_y = -1e9;
  for (int j = 0; j < 64; ++j) {
    lo_x = std::min(lo_x, zg.enemy(j).pos.x);
    hi_x = std::max(hi_x, zg.enemy(j).pos.x);
    lo_y = std::min(lo_y, zg.enemy(j).pos.y);
    hi_y = std::max(hi_y, zg.enemy(j).pos.y);
  }
  EXPECT_NEAR(lo_x, 20.725, 1e-9);
  EXPECT_NEAR(hi_x, 27.125, 1e-9);
  EXPECT_NEAR(lo_y, 6.8, 1e-9);
  EXPECT_NEAR(hi_y, 25.2, 1e-9);
  EXPECT_NEAR(zg.enemy(0).pos.x, 23.125, 1e-9);  // the first unit: its group's north-east corner
  EXPECT_NEAR(zg.enemy(0).pos.y, 9.2, 1e-9);
  EXPECT_NEAR(zg.enemy(16).pos.x, 27.125, 1e-9);  // the second group's, around (26, 13)
  EXPECT_NEAR(zg.enemy(16).pos.y, 14.2, 1e-9);
}

// SMAC's get_avail_agent_actions: dead -> only no-op; alive -> stop, the moves whose point 1 ahead
// is walkable and inside the map, attack j when j lives within 6 (centres).
TEST(SmacEnv, ActionMasks) {
  const UnitCatalog c = shippedUnits();
  Env env(shippedMap("3m", c), c, 0);
  std::vector<uint8_t> mask(size_t(env.numAgents() * env.numActions()));
  env.availActions(mask.data());
  for (int a = 0; a < 3; ++a) {
    const uint8_t* m = &mask[size_t(a * env.numActions())];
    EXPECT_EQ(m[kNoop], 0);
    EXPECT_EQ(m[kStop], 1);
    for (int d = kNorth; d <= kWest; ++d) EXPECT_EQ(m[d], 1);
    for (int j = 0; j < 3; ++j) EXPECT_EQ(m[kAttackFirst + j], 0) << "enemies 14 away";
  }
  // Shooting range: centre distance <= 6, alive.
  const Vec2 p = env.ally(0).pos;
  env.setPosition(3, p + Vec2(6, 0));
  EXPECT_TRUE(env.availAction(0, kAttackFirst));
  env.setPosition(3, p + Vec2(3.6, 4.8));  // exactly 6
  EXPECT_TRUE(env.availAction(0, kAttackFirst));
  env.setPosition(3, p + Vec2(6.0001, 0));
  EXPECT_FALSE(env.availAction(0, kAttackFirst));
  env.setPosition(3, p + Vec2(2, 0));
  env.setHealth(3, 0, 0);
  EXPECT_FALSE(env.availAction(0, kAttackFirst)) << "dead enemy";
  // Terrain: simple.slt blocks y >= 24; the map ends at x = 32.
  env.setPosition(0, Vec2(10, 23.5));
  EXPECT_FALSE(env.availAction(0, kNorth));  // (10, 24.5) blocked
  EXPECT_TRUE(env.availAction(0, kSouth));
  env.setPosition(0, Vec2(10, 22.9));
  EXPECT_TRUE(env.availAction(0, kNorth));  // (10, 23.9) walkable
  env.setPosition(0, Vec2(31.5, 16));
  EXPECT_FALSE(env.availAction(0, kEast));  // x = 32.5: outside
  EXPECT_TRUE(env.availAction(0, kWest));
  // Dead agent: only the no-op.
  env.setHealth(1, 0, 0);
  for (int k = 0; k < env.numActions(); ++k) EXPECT_EQ(env.availAction(1, k), k == kNoop) << k;
  // Out of range indices are never available.
  EXPECT_FALSE(env.availAction(0, env.numActions()));
  EXPECT_FALSE(env.availAction(3, kStop));
}

// Observation and state at the start of 3m (positions from PlacementAsSmaclite), with SMAC's
// normalisations: relative positions and distances / sight range 9; state positions relative to
// the map's centre / its size (32); health / max; cooldown / max cooldown.
TEST(SmacEnv, ObservationAndStateContents) {
  const UnitCatalog c = shippedUnits();
  Env env(shippedMap("3m", c), c, 0);
  std::vector<float> o(size_t(env.obsDim()));
  env.observation(0, o.data());
  // move (4) | 3 enemies x 5 | 2 allies x 5 | own 1
  for (int d = 0; d < 4; ++d) EXPECT_EQ(o[size_t(d)], 1.0f);
  for (int k = 4; k < 19; ++k) EXPECT_EQ(o[size_t(k)], 0.0f) << "enemies out of sight";
  const float ally1[5] = {1, 0.8f / 9, 0.8f / 9, 0, 1};  // agent 1 at (+0.8, 0)
  const float ally2[5] = {1, 0.8f / 9, 0, 0.8f / 9, 1};  // agent 2 at (0, +0.8)
  for (int k = 0; k < 5; ++k) {
    EXPECT_NEAR(o[size_t(19 + k)], ally1[k], 1e-6) << k;
    EXPECT_NEAR(o[size_t(24 + k)], ally2[k], 1e-6) << k;
  }
  EXPECT_EQ(o[29], 1.0f);  // own health

  // An enemy brought within sight (5 east) and hurt; agent 0 is hurt too.
  env.setPosition(3, env.ally(0).pos + Vec2(5, 0));
  env.setHealth(3, 30, 0);
  env.setHealth(0, 9, 0);
  env.observation(0, o.data());
  const float enemy0[5] = {1, 5.0f / 9, 5.0f / 9, 0, 30.0f / 45};
  for (int k = 0; k < 5; ++k) EXPECT_NEAR(o[size_t(4 + k)], enemy0[k], 1e-6) << k;
  EXPECT_NEAR(o[29], 9.0f / 45, 1e-7);
  // Agent 1 sees agent 0 as its first ally (index 0 < 1).
  env.observation(1, o.data());
  EXPECT_NEAR(o[19 + 4], 9.0f / 45, 1e-7);

  std::vector<float> s(size_t(env.stateDim()));
  env.state(s.data());
  // allies 3 x 4 | enemies 3 x 3 | last actions 3 x 9
  EXPECT_NEAR(s[0], 9.0f / 45, 1e-7);
  EXPECT_EQ(s[1], 0.0f);  // cooldown
  EXPECT_NEAR(s[2], (8.625 - 16) / 32, 1e-7);
  EXPECT_NEAR(s[3], (15.6 - 16) / 32, 1e-7);
  EXPECT_NEAR(s[12], 30.0f / 45, 1e-7);
  EXPECT_NEAR(s[13], (env.enemy(0).pos.x - 16) / 32, 1e-7);
  for (int k = 21; k < 48; ++k) EXPECT_EQ(s[size_t(k)], 0.0f) << "no last actions yet";

  // After a step: the last actions one-hot; agent 0's weapon cooling down after its shot.
  const int actions[3] = {kAttackFirst, kStop, kWest};
  env.step(actions);
  env.state(s.data());
  EXPECT_EQ(s[21 + kAttackFirst], 1.0f);
  EXPECT_EQ(s[30 + kStop], 1.0f);
  EXPECT_EQ(s[39 + kWest], 1.0f);
  float ones = 0;
  for (int k = 21; k < 48; ++k) ones += s[size_t(k)];
  EXPECT_EQ(ones, 3.0f);
  // Shot at tick 1 (0.61 s), 7 ticks counted down: (0.61 - 7/16) / 0.61.
  EXPECT_NEAR(s[1], (0.61 - 7.0 / 16) / 0.61, 1e-6);

  // A dead agent observes zeros and is zero in the state.
  env.setHealth(2, 0, 0);
  env.observation(2, o.data());
  for (float v : o) EXPECT_EQ(v, 0.0f);
  env.state(s.data());
  for (int k = 8; k < 12; ++k) EXPECT_EQ(s[size_t(k)], 0.0f);
}

// Shields and unit types in observations and state (3s_vs_3z-like; 2 bits: stalker 0, zealot 1).
TEST(SmacEnv, ShieldAndTypeFeatures) {
  const UnitCatalog c = shippedUnits();
  MapSpec m = openMap(c, {{"stalker", 1}, {"zealot", 1}}, {{"zealot", 1}});
  m.unit_type_bits = 2;
  m.type_bit[size_t(c.find("stalker"))] = 0;
  m.type_bit[size_t(c.find("zealot"))] = 1;
  Env env(m, c, 0);
  env.setPosition(0, Vec2(10, 16));
  env.setPosition(1, Vec2(10, 18));
  env.setPosition(2, Vec2(14, 16));
  env.hit(2, 10);  // zealot's shield 40 / 50
  env.hit(1, 25);  // ally zealot's shield 25 / 50
  // obs: move 4 | enemy (5 + 1 + 2) | ally (5 + 1 + 2) | own (1 + 1 + 2)
  ASSERT_EQ(env.obsDim(), 4 + 8 + 8 + 4);
  std::vector<float> o(size_t(env.obsDim()));
  env.observation(0, o.data());
  EXPECT_NEAR(o[4 + 5], 0.8f, 1e-7);  // enemy shield
  EXPECT_EQ(o[4 + 6], 0.0f);
  EXPECT_EQ(o[4 + 7], 1.0f);  // enemy is a zealot
  EXPECT_NEAR(o[12 + 5], 0.5f, 1e-7);
  EXPECT_EQ(o[12 + 7], 1.0f);
  EXPECT_EQ(o[20 + 1], 1.0f);  // own shield full
  EXPECT_EQ(o[20 + 2], 1.0f);  // own type: stalker
  EXPECT_EQ(o[20 + 3], 0.0f);
  // state: ally (4 + 1 + 2) x 2 | enemy (3 + 1 + 2) | 2 x 7 last actions
  ASSERT_EQ(env.stateDim(), 14 + 6 + 14);
  std::vector<float> s(size_t(env.stateDim()));
  env.state(s.data());
  EXPECT_NEAR(s[7 + 4], 0.5f, 1e-7);
  EXPECT_EQ(s[7 + 6], 1.0f);
  EXPECT_NEAR(s[14 + 3], 0.8f, 1e-7);
  EXPECT_EQ(s[14 + 5], 1.0f);
}

// The enemy's built-in behaviour (SMAClite: attack-move to the attack point): on 3m with allies
// that only stop (they never shoot back), the enemies walk west towards (9, 16), pick the allies
// up within their scan range, stand within attack range and kill them all, unhurt, well before
// the limit. Nothing is dealt to an enemy: the return is 0.
TEST(SmacEnv, EnemyAttackMovesTowardsAndKillsTheAllies) {
  const UnitCatalog c = shippedUnits();
  Env env(shippedMap("3m", c), c, 11);
  double prev_x = 1e9;
  int first_hurt = -1;
  StepResult r;
  for (int s = 0; s < 60 && !env.ended(); ++s) {
    double mean_x = 0;
    for (int j = 0; j < 3; ++j) mean_x += env.enemy(j).pos.x / 3;
    if (first_hurt < 0) {
      EXPECT_LT(mean_x, prev_x) << "step " << s << ": enemies approach";
    }
    prev_x = mean_x;
    const std::vector<int> a = allDo(env, kStop);
    r = env.step(a.data());
    bool hurt = false;
    for (int i = 0; i < 3; ++i) hurt = hurt || env.ally(i).hp < 45;
    if (hurt && first_hurt < 0) first_hurt = s;
  }
  ASSERT_TRUE(env.ended());
  EXPECT_TRUE(r.terminated);
  EXPECT_FALSE(r.won);
  EXPECT_EQ(env.aliveAllies(), 0);
  EXPECT_EQ(env.aliveEnemies(), 3);
  for (int j = 0; j < 3; ++j) EXPECT_DOUBLE_EQ(env.enemy(j).hp, 45);
  EXPECT_EQ(env.episodeReturn(), 0.0);
  // 14 apart, 1.575 a step (3.15 x 0.5 s), engaging 5.375 away: the first hits in step 5 or 6.
  EXPECT_GE(first_hurt, 4);
  EXPECT_LE(first_hurt, 6);
  EXPECT_LT(env.episodeStep(), 30);
}

// Truncation at the episode limit: far apart units that never meet.
TEST(SmacEnv, TruncatesAtTheEpisodeLimit) {
  const UnitCatalog c = shippedUnits();
  MapSpec m = openMap(c, {{"marine", 1}}, {{"marine", 1}}, 5, Vec2(31, 31));
  Env env(m, c, 0);
  env.setPosition(0, Vec2(1, 1));
  const int stop = kStop;
  for (int s = 1; s <= 4; ++s) {
    const StepResult r = env.step(&stop);
    EXPECT_FALSE(r.truncated);
    EXPECT_FALSE(r.terminated);
  }
  const StepResult r = env.step(&stop);
  EXPECT_TRUE(r.truncated);
  EXPECT_FALSE(r.terminated);
  EXPECT_FALSE(r.won);
  EXPECT_TRUE(env.ended());
  EXPECT_EQ(env.episodeStep(), 5);
  EXPECT_THROW(env.step(&stop), std::logic_error);
  env.reset();
  EXPECT_EQ(env.episode(), 1u);
  EXPECT_FALSE(env.ended());
  EXPECT_EQ(env.episodeStep(), 0);
  EXPECT_FALSE(env.step(&stop).truncated);
}

// An unavailable action is refused, naming the agent and the action, and changes nothing.
TEST(SmacEnv, RefusesUnavailableActions) {
  const UnitCatalog c = shippedUnits();
  Env env(shippedMap("3m", c), c, 0);
  std::vector<float> before(size_t(env.stateDim())), after(before.size());
  env.state(before.data());
  const int noop_alive[3] = {kStop, kNoop, kStop};
  try {
    env.step(noop_alive);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("agent 1: action 0 is not available"), std::string::npos)
        << e.what();
  }
  const int out_of_range[3] = {kStop, kStop, kAttackFirst};
  EXPECT_THROW(env.step(out_of_range), std::invalid_argument);
  const int too_big[3] = {kStop, 9, kStop};
  EXPECT_THROW(env.step(too_big), std::invalid_argument);
  env.state(after.data());
  EXPECT_EQ(before, after);
  EXPECT_EQ(env.episodeStep(), 0);
  EXPECT_EQ(env.tick(), 0);
  Rules bad;
  bad.step_mul = 0;
  EXPECT_THROW(Env(shippedMap("3m", c), c, 0, bad), std::invalid_argument);
}

/// FNV-1a over bytes.
struct Hash {
  uint64_t h = 1469598103934665603ULL;
  void add(const void* p, size_t n) {
    const auto* b = static_cast<const uint8_t*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ULL;
  }
};

struct Episode {
  uint64_t hash = 0;
  int steps = 0;
  bool won = false, truncated = false;
  double ret = 0;
};

/// One episode with random legal actions (drawn from `action_seed`), hashing every observation,
/// state, mask, reward and unit position, and checking each step's invariants.
Episode runEpisode(Env& env, uint64_t action_seed) {
  Rng rng(action_seed);
  Hash h;
  Episode e;
  std::vector<float> obs(size_t(env.numAgents() * env.obsDim())), st(size_t(env.stateDim()));
  std::vector<uint8_t> mask(size_t(env.numAgents() * env.numActions()));
  const MapSpec& m = env.map();
  while (!env.ended()) {
    env.observations(obs.data());
    env.state(st.data());
    env.availActions(mask.data());
    h.add(obs.data(), obs.size() * sizeof(float));
    h.add(st.data(), st.size() * sizeof(float));
    h.add(mask.data(), mask.size());
    for (float v : obs) EXPECT_TRUE(std::isfinite(v) && std::fabs(v) <= 1.0f) << v;
    for (int a = 0; a < env.numAgents(); ++a) {
      int n = 0;
      for (int k = 0; k < env.numActions(); ++k) n += mask[size_t(a * env.numActions() + k)];
      EXPECT_GE(n, 1);
      EXPECT_EQ(mask[size_t(a * env.numActions())], env.ally(a).alive() ? 0 : 1);
    }
    const std::vector<int> a = randomLegalActions(env, rng);
    const StepResult r = env.step(a.data());
    h.add(&r.reward, sizeof r.reward);
    EXPECT_GE(r.reward, 0.0);
    for (int u = 0; u < env.numUnits(); ++u) {
      const Vec2 p = env.unit(u).pos;
      h.add(&p, sizeof p);
      EXPECT_TRUE(std::isfinite(p.x) && std::isfinite(p.y));
      // Collision avoidance keeps ground units out of blocked terrain (centres at least).
      if (env.unit(u).alive() && p.x >= 0 && p.y >= 0 && p.x < m.width && p.y < m.height) {
        EXPECT_TRUE(m.isWalkable(int(p.x), int(p.y)))
            << "unit " << u << " at " << p.x << ", " << p.y << " step " << env.episodeStep();
      }
    }
    e.won = r.won;
    e.truncated = r.truncated;
    EXPECT_EQ(r.terminated, env.aliveAllies() == 0 || env.aliveEnemies() == 0);
    EXPECT_EQ(r.won, env.aliveEnemies() == 0);
    ++e.steps;
  }
  e.ret = env.episodeReturn();
  e.hash = h.h;
  return e;
}

// Every map runs episodes of random legal actions to their end (a side dead, or the limit).
TEST(SmacEnv, SevenMapsRunRandomEpisodesToTheEnd) {
  const UnitCatalog c = shippedUnits();
  for (const std::string& name : paperMaps()) {
    SCOPED_TRACE(name);
    Env env(shippedMap(name, c), c, 17);
    const int episodes = name == "2c_vs_64zg" ? 1 : 3;
    for (int k = 0; k < episodes; ++k) {
      if (k > 0) env.reset();
      const Episode e = runEpisode(env, 100 + k);
      EXPECT_GE(e.steps, 1);
      EXPECT_LE(e.steps, env.episodeLimit());
      EXPECT_EQ(e.truncated, e.steps == env.episodeLimit() && !env.won());
      // At most 20 plus what regeneration (shields, zergling hit points) put back to be taken.
      EXPECT_LE(e.ret, 30.0);
      if (e.won) {
        EXPECT_GE(e.ret, 200 * 20.0 / env.maxReward());
      }
      std::printf("[ smac     ] %-10s episode %d: %3d steps, %s, return %.3f\n", name.c_str(), k,
                  e.steps, e.won ? "won" : (e.truncated ? "truncated" : "lost"), e.ret);
    }
  }
}

// 2c_vs_64zg is not won by chance: colossi taking random legal actions lose to the 64 zerglings
// (with SMAClite's layout, zerglings piled against the ravine's wall, they won 20 of 20).
TEST(SmacEnv, RandomPlayRarelyWinsTwoColossiAgainstSixtyFourZerglings) {
  const UnitCatalog c = shippedUnits();
  Env env(shippedMap("2c_vs_64zg", c), c, 5);
  int won = 0, lost = 0;
  const int episodes = 20;
  for (int k = 0; k < episodes; ++k) {
    if (k > 0) env.reset();
    const Episode e = runEpisode(env, 700 + k);
    won += e.won ? 1 : 0;
    lost += (!e.won && !e.truncated) ? 1 : 0;
  }
  std::printf("[ smac     ] 2c_vs_64zg, random legal play: %d won, %d lost of %d\n", won, lost,
              episodes);
  EXPECT_LE(won, episodes / 4);
}

// Same seed (and actions) -> bitwise-identical trajectories, on every map. The seed draws only
// the order in which the units act within a tick (as SMAClite's shuffle), so it shows where two
// units' acts in one tick depend on each other: a unit that would kill another that would also
// fire that tick. The marine and zergling crowds have such ties in every fight; the stalkers'
// fights need not have any (3s_vs_4z's first episode here has none).
TEST(SmacEnv, DeterministicFromTheSeed) {
  const UnitCatalog c = shippedUnits();
  for (const std::string& name : paperMaps()) {
    SCOPED_TRACE(name);
    const MapSpec m = shippedMap(name, c);
    Env a(m, c, 5), b(m, c, 5);
    const Episode ea = runEpisode(a, 9), eb = runEpisode(b, 9);
    EXPECT_EQ(ea.hash, eb.hash);
    EXPECT_EQ(ea.steps, eb.steps);
    EXPECT_EQ(ea.ret, eb.ret);
    // reset(seed) restarts the stream: the same episode again.
    a.reset(5);
    EXPECT_EQ(runEpisode(a, 9).hash, ea.hash);
    if (name != "10m_vs_11m" && name != "2c_vs_64zg") continue;
    // Another seed, same actions: a different trajectory; so is the seed's next episode.
    Env d(m, c, 6);
    EXPECT_NE(runEpisode(d, 9).hash, ea.hash);
    a.reset();
    EXPECT_NE(runEpisode(a, 9).hash, ea.hash);
  }
}

}  // namespace
}  // namespace fcmnet::smac
