// The micromanagement engine's combat rules (docs/smac.md), each against a fight worked out by
// hand from config/smac/units.json: hits, shields and armour, damage bonuses, cooldowns, shield
// regeneration, the colossus' beam, kills and wins and their scaled rewards.
//
// Timing facts used throughout (a tick is 1/16 s = 0.0625 s; a unit counts its cooldown down by a
// tick before it acts, and fires when it is 0):
//   marine   cooldown 0.61 s  -> 0.61 / 0.0625 = 9.76  -> fires every 10 ticks
//   zealot            0.86 s  -> 13.76 -> every 14 ticks
//   stalker           1.34 s  -> 21.44 -> every 22 ticks
//   colossus          1.07 s  -> 17.12 -> every 18 ticks
//   zergling          0.497 s -> 7.95  -> every 8 ticks
// and the first attack of a unit standing in range comes at tick 1.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "smac_test_util.h"

namespace fcmnet::smac {
namespace {

using test::allDo;
using test::openMap;
using test::tickRules;
using test::unitsWithDummies;

// One hit goes to the shield first; what is left loses the armour and comes off the hit points
// (SMAClite Unit.take_damage). A zealot: 100 hp, 50 shield, armour 1.
TEST(SmacCombat, ShieldAbsorbsFirstThenArmourApplies) {
  const UnitCatalog c = unitsWithDummies();
  Env env(openMap(c, {{"marine", 1}}, {{"zealot", 1}}), c, 1);
  const int z = env.numAgents();
  // 8 marine shots of 6: 48 of the 50 shield, the hit points untouched.
  for (int k = 0; k < 8; ++k) EXPECT_DOUBLE_EQ(env.hit(z, 6), 6);
  EXPECT_DOUBLE_EQ(env.unit(z).shield, 2);
  EXPECT_DOUBLE_EQ(env.unit(z).hp, 100);
  // The 9th: 2 into the shield, 4 - 1 armour = 3 off the hit points; reward 2 + 3.
  EXPECT_DOUBLE_EQ(env.hit(z, 6), 5);
  EXPECT_DOUBLE_EQ(env.unit(z).shield, 0);
  EXPECT_DOUBLE_EQ(env.unit(z).hp, 97);
  // Then 6 - 1 = 5 per shot; a hit of 1 does nothing (armour 1), and counts nothing.
  EXPECT_DOUBLE_EQ(env.hit(z, 6), 5);
  EXPECT_DOUBLE_EQ(env.unit(z).hp, 92);
  EXPECT_DOUBLE_EQ(env.hit(z, 1), 0);
  EXPECT_DOUBLE_EQ(env.unit(z).hp, 92);
  // Allies' losses count nothing (reward_only_positive): the marine (no armour) loses 6.
  EXPECT_DOUBLE_EQ(env.hit(0, 6), 0);
  EXPECT_DOUBLE_EQ(env.ally(0).hp, 39);
}

// Damage bonuses by attribute (SMAClite Unit.deal_damage): stalker 13 + 5 vs armored; colossus
// 10 + 5 vs light; a marine has no bonus.
TEST(SmacCombat, DamageBonusesByAttribute) {
  const UnitCatalog c = unitsWithDummies();
  auto type = [&](const char* n) -> const UnitType& { return c.types[size_t(c.find(n))]; };
  EXPECT_DOUBLE_EQ(type("stalker").hitDamage(type("stalker")), 18);  // stalker is armored
  EXPECT_DOUBLE_EQ(type("stalker").hitDamage(type("zealot")), 13);   // zealot is light
  EXPECT_DOUBLE_EQ(type("colossus").hitDamage(type("zergling")), 15);
  EXPECT_DOUBLE_EQ(type("colossus").hitDamage(type("stalker")), 10);
  EXPECT_DOUBLE_EQ(type("marine").hitDamage(type("colossus")), 6);
}

// Each unit type attacking a dummy that never fights back: the dummy's hit points drop at ticks
// 1, 1 + P, 1 + 2P, ... by damage x attacks. Every attacker stands within its attack range of
// the dummy (edge to edge: marine 5, stalker 6, colossus 7, melee 0.1; the dummy's radius is
// 0.5) and within the attack action's 6 (centres), without overlapping it.
TEST(SmacCombat, CooldownsAndDamagePerAttack) {
  const UnitCatalog c = unitsWithDummies();
  struct Case {
    const char* type;
    const char* dummy;
    double distance;    // between centres
    double per_attack;  // damage x attacks
    int period;         // ticks
  };
  const Case cases[] = {
      {"marine", "dummy", 5.0, 6, 10},           {"stalker", "dummy", 6.0, 13, 22},
      {"stalker", "armored_dummy", 6.0, 18, 22},  // +5 vs armored
      {"zealot", "dummy", 1.05, 16, 14},          // 2 x 8
      {"zergling", "dummy", 0.9, 5, 8},          {"colossus", "dummy", 6.0, 20, 18},  // 2 x 10
  };
  for (const Case& k : cases) {
    SCOPED_TRACE(std::string(k.type) + " vs " + k.dummy);
    Env env(openMap(c, {{k.type, 1}}, {{k.dummy, 1}}), c, 3, tickRules());
    const int d = env.numAgents();
    env.setPosition(0, Vec2(10, 16));
    env.setPosition(d, Vec2(10 + k.distance, 16));
    std::vector<int> hits;
    double prev = env.unit(d).hp;
    for (int t = 1; t <= 100; ++t) {
      const int attack = kAttackFirst;
      ASSERT_TRUE(env.availAction(0, attack));
      env.step(&attack);
      const double hp = env.unit(d).hp;
      if (hp < prev) {
        hits.push_back(t);
        EXPECT_DOUBLE_EQ(prev - hp, k.per_attack) << "tick " << t;
      }
      prev = hp;
      EXPECT_DOUBLE_EQ(env.ally(0).pos.x, 10) << "an attacker in range stands still";
    }
    ASSERT_EQ(int(hits.size()), 1 + 99 / k.period);
    for (size_t i = 0; i < hits.size(); ++i) EXPECT_EQ(hits[i], 1 + int(i) * k.period);
  }
}

// Marine against marine, 5 apart: both in range (5 <= 5 + 2 x 0.375), the enemy picks the ally
// up (5 < minimum_scan_range 5 + radius 0.375). Both fire at ticks 1, 11, ..., 71; 45 hp / 6 =
// 7.5, so the 8th shot, at tick 71, kills. Both shoot at tick 71: whoever acts first in that
// tick's random order kills the other, who then does not fire; the survivor has 45 - 7 x 6 = 3.
// With SMAC's 8 ticks a step, tick 71 falls in step 9 (ticks 65..72), whose reward for the ally's
// win is (the last 3 hp + 10 kill + 200 win) x 20 / 255; the episode's return is (45 damage + 10
// kill + 200 win) / (max_reward 255 / 20) = 20.
TEST(SmacCombat, MarineDuelWorkedByHand) {
  const UnitCatalog c = unitsWithDummies();
  int ally_wins = 0, enemy_wins = 0;
  for (uint64_t seed = 0; seed < 16; ++seed) {
    Env env(openMap(c, {{"marine", 1}}, {{"marine", 1}}), c, seed);
    env.setPosition(0, Vec2(10, 16));
    env.setPosition(1, Vec2(15, 16));
    EXPECT_DOUBLE_EQ(env.maxReward(), 255);
    const int attack = kAttackFirst;
    double first_reward = 0;
    for (int s = 1; s <= 8; ++s) {
      const StepResult r = env.step(&attack);
      if (s == 1) first_reward = r.reward;
      ASSERT_FALSE(r.terminated) << "step " << s;
    }
    EXPECT_DOUBLE_EQ(first_reward, 6 * 20.0 / 255);  // one shot in ticks 1..8
    EXPECT_DOUBLE_EQ(env.ally(0).hp, 3);             // 7 shots each (ticks 1..61)
    EXPECT_DOUBLE_EQ(env.enemy(0).hp, 3);
    EXPECT_EQ(env.tick(), 64);
    const int a = env.ally(0).alive() ? attack : kNoop;
    const StepResult r = env.step(&a);
    ASSERT_TRUE(r.terminated);
    EXPECT_FALSE(r.truncated);
    ASSERT_NE(env.ally(0).alive(), env.enemy(0).alive()) << "exactly one survives";
    if (r.won) {
      ++ally_wins;
      EXPECT_DOUBLE_EQ(env.ally(0).hp, 3);
      EXPECT_DOUBLE_EQ(r.reward, (3 + 10 + 200) * 20.0 / 255);  // the last 3 hp, the kill, the win
      EXPECT_NEAR(env.episodeReturn(), 20.0, 1e-12);
    } else {
      ++enemy_wins;
      EXPECT_DOUBLE_EQ(env.enemy(0).hp, 3);
      EXPECT_DOUBLE_EQ(r.reward, 0);
      EXPECT_NEAR(env.episodeReturn(), 42 * 20.0 / 255, 1e-12);
    }
  }
  // The tie at tick 71 goes either way with the seed.
  EXPECT_GT(ally_wins, 0);
  EXPECT_GT(enemy_wins, 0);
}

// Two marines A (10, 16), B (10, 17) against a zealot Z at (10.9, 16), tick by tick.
//  - Z picks the nearest ally, A (0.9 < scan 5 + 0.375), and A is within Z's reach (0.1 + 0.5 +
//    0.375 = 0.975): Z hits A for 2 x 8 = 16 at ticks 1, 15, 29: 45 -> 29 -> 13 -> dead at 29.
//  - A and B fire at Z every 10 ticks from tick 1; A fires at 1, 11, 21 before it dies.
//  - Tick 30: Z turns to B (1.345 away, beyond its reach), walks 3.15 / 16 = 0.197 a tick for
//    two ticks (1.148, then 0.951 <= 0.975), then stands; its weapon is ready at 29 + 14 = 43:
//    it hits B at 43, 57 and 71: 45 -> 29 -> 13 -> dead at 71.
//  - Z's shield (50) takes the first 8 shots (48); shot 9 (B's at tick 51) puts 2 into it and
//    6 - 2 - 1 armour = 3 into the hit points, shot 10 (tick 61) 5: after tick 70, Z has 92 hp
//    and no shield (hit every 10 ticks, it never waits the 10 s to regenerate).
//  - Tick 71: B fires and Z strikes. If B acts first, Z drops to 87; either way B dies and the
//    allies lose. Reward: shield 50 + 8 (or 13) hp over max_reward 10 + 200 + 150 = 360, x 20.
TEST(SmacCombat, TwoMarinesAgainstAZealotWorkedByHand) {
  const UnitCatalog c = unitsWithDummies();
  bool saw87 = false, saw92 = false;
  for (uint64_t seed = 0; seed < 16; ++seed) {
    Env env(openMap(c, {{"marine", 2}}, {{"zealot", 1}}), c, seed, tickRules());
    env.setPosition(0, Vec2(10, 16));
    env.setPosition(1, Vec2(10, 17));
    env.setPosition(2, Vec2(10.9, 16));
    std::vector<double> a_hp, b_hp;
    for (int t = 1; t <= 70; ++t) {
      const std::vector<int> a = allDo(env, kAttackFirst);
      ASSERT_FALSE(env.step(a.data()).terminated) << "tick " << t;
      a_hp.push_back(env.ally(0).hp);
      b_hp.push_back(env.ally(1).hp);
    }
    EXPECT_DOUBLE_EQ(a_hp[0], 29);
    EXPECT_DOUBLE_EQ(a_hp[13], 29);
    EXPECT_DOUBLE_EQ(a_hp[14], 13);  // tick 15
    EXPECT_DOUBLE_EQ(a_hp[27], 13);
    EXPECT_DOUBLE_EQ(a_hp[28], 0);  // tick 29
    EXPECT_DOUBLE_EQ(b_hp[41], 45);
    EXPECT_DOUBLE_EQ(b_hp[42], 29);  // tick 43
    EXPECT_DOUBLE_EQ(b_hp[56], 13);  // tick 57
    EXPECT_NEAR(norm(env.enemy(0).pos - env.ally(1).pos), 1.3454 - 2 * 0.196875, 1e-3);
    EXPECT_DOUBLE_EQ(env.enemy(0).shield, 0);
    EXPECT_DOUBLE_EQ(env.enemy(0).hp, 92);
    const std::vector<int> a = allDo(env, kAttackFirst);
    const StepResult r = env.step(a.data());
    EXPECT_TRUE(r.terminated);
    EXPECT_FALSE(r.won);
    EXPECT_FALSE(env.ally(1).alive());
    const double hp = env.enemy(0).hp;
    ASSERT_TRUE(hp == 92 || hp == 87) << hp;
    (hp == 87 ? saw87 : saw92) = true;
    EXPECT_NEAR(env.episodeReturn(), (50 + 100 - hp) * 20.0 / 360, 1e-12);
  }
  EXPECT_TRUE(saw87);
  EXPECT_TRUE(saw92);
}

// Shield regeneration (SMAClite unit.py): 10 s (160 ticks) after the last hit, 2 per second
// (0.125 a tick). A zealot alone, far from the allies, at its own attack point, hit once for 20
// before tick 1: shield 30 through tick 159, regenerating from tick 160 (30.125), full (50) at
// tick 160 + 20 / 0.125 - 1 = 319. A new hit restarts the wait.
TEST(SmacCombat, ShieldRegenerationDelayAndRate) {
  const UnitCatalog c = unitsWithDummies();
  Env env(openMap(c, {{"marine", 1}}, {{"zealot", 1}}, 100000, Vec2(24, 16)), c, 5, tickRules());
  const int z = env.numAgents();
  ASSERT_DOUBLE_EQ(env.unit(z).pos.x, 24);
  EXPECT_DOUBLE_EQ(env.hit(z, 20), 20);
  const int stop = kStop;
  for (int t = 1; t <= 159; ++t) env.step(&stop);
  EXPECT_DOUBLE_EQ(env.unit(z).shield, 30);
  env.step(&stop);  // tick 160
  EXPECT_DOUBLE_EQ(env.unit(z).shield, 30.125);
  for (int t = 161; t <= 318; ++t) env.step(&stop);
  EXPECT_DOUBLE_EQ(env.unit(z).shield, 49.875);
  env.step(&stop);  // tick 319
  EXPECT_DOUBLE_EQ(env.unit(z).shield, 50);
  env.step(&stop);
  EXPECT_DOUBLE_EQ(env.unit(z).shield, 50);
  EXPECT_DOUBLE_EQ(env.unit(z).hp, 100);
  EXPECT_DOUBLE_EQ(env.unit(z).pos.x, 24) << "it stands at its attack point";
  // Hit again mid-regeneration: the 160-tick wait starts over.
  env.hit(z, 10);
  for (int t = 0; t < 100; ++t) env.step(&stop);
  env.hit(z, 5);
  for (int t = 0; t < 159; ++t) env.step(&stop);
  EXPECT_DOUBLE_EQ(env.unit(z).shield, 35);
  env.step(&stop);
  EXPECT_DOUBLE_EQ(env.unit(z).shield, 35.125);
}

// Zergling hit-point regeneration: 0.38 per second, 0.38 / 16 a tick, capped at 35.
TEST(SmacCombat, HitPointRegeneration) {
  const UnitCatalog c = unitsWithDummies();
  Env env(openMap(c, {{"marine", 1}}, {{"zergling", 1}}, 100000, Vec2(24, 16)), c, 5, tickRules());
  const int z = env.numAgents();
  env.hit(z, 5);
  const int stop = kStop;
  for (int t = 0; t < 16; ++t) env.step(&stop);
  EXPECT_NEAR(env.unit(z).hp, 30.38, 1e-12);
  for (int t = 0; t < 16 * 14; ++t) env.step(&stop);
  EXPECT_DOUBLE_EQ(env.unit(z).hp, 35);
}

// The reward of a kill (+10, no overkill counted) and of a win (+200), scaled by max_reward / 20.
// One marine against two: enemy 0 at 6 hp next to the ally, enemy 1 far away (it never comes
// near within the step). max_reward = 2 x 10 + 200 + 2 x 45 = 310. The ally's one shot of the
// step (tick 1) kills enemy 0: reward (6 + 10) x 20 / 310. Then one marine against one at 4 hp:
// (4 + 10 + 200) x 20 / 255.
TEST(SmacCombat, RewardOfAKillAndOfAWin) {
  const UnitCatalog c = unitsWithDummies();
  {
    Env env(openMap(c, {{"marine", 1}}, {{"marine", 1}, {"marine", 1}}), c, 2);
    ASSERT_EQ(env.numEnemies(), 2);
    env.setPosition(0, Vec2(10, 16));
    env.setPosition(1, Vec2(14, 16));
    env.setPosition(2, Vec2(31, 30));
    env.setOrder(2, Order::kStop);
    env.setHealth(1, 6, 0);
    EXPECT_DOUBLE_EQ(env.maxReward(), 310);
    const int attack = kAttackFirst;
    const StepResult r = env.step(&attack);
    EXPECT_FALSE(env.enemy(0).alive());
    EXPECT_FALSE(r.terminated);
    EXPECT_FALSE(r.won);
    EXPECT_DOUBLE_EQ(r.reward, 16 * 20.0 / 310);
    EXPECT_FALSE(env.availAction(0, kAttackFirst)) << "a dead enemy cannot be attacked";
  }
  {
    Env env(openMap(c, {{"marine", 1}}, {{"marine", 1}}), c, 2);
    env.setPosition(0, Vec2(10, 16));
    env.setPosition(1, Vec2(14, 16));
    env.setHealth(1, 4, 0);
    const int attack = kAttackFirst;
    const StepResult r = env.step(&attack);
    EXPECT_TRUE(r.terminated);
    EXPECT_TRUE(r.won);
    EXPECT_TRUE(env.won());
    EXPECT_DOUBLE_EQ(r.reward, 214 * 20.0 / 255);
    EXPECT_THROW(env.step(&attack), std::logic_error);
  }
  {  // Unscaled, as SMAC with reward_scale=False.
    Rules rules;
    rules.reward_scale = false;
    Env env(openMap(c, {{"marine", 1}}, {{"marine", 1}}), c, 2, rules);
    env.setPosition(0, Vec2(10, 16));
    env.setPosition(1, Vec2(14, 16));
    env.setHealth(1, 4, 0);
    const int attack = kAttackFirst;
    EXPECT_DOUBLE_EQ(env.step(&attack).reward, 214);
  }
}

// The colossus' beam (SMAClite LaserBeamTargeter): 2.8 wide across the line of fire, 0.3 along
// it, centred on the target; every zergling whose circle (radius 0.375) touches it takes 2 x 15.
// Colossus at (10, 16) firing east at a zergling at (16, 16): the beam spans y in [14.6, 17.4],
// x in [15.85, 16.15]. Zerglings at (16, 17.2) and (16, 15.0) touch it; one at (16.6, 16) is
// 0.6 - 0.15 = 0.45 > 0.375 beyond its face: missed; one at (16, 17.9) is 0.5 beyond its end:
// missed.
TEST(SmacCombat, ColossusBeamHitsEveryUnitItTouches) {
  const UnitCatalog c = unitsWithDummies();
  Env env(openMap(c, {{"colossus", 1}}, {{"zergling", 5}}), c, 4, tickRules());
  ASSERT_EQ(env.numEnemies(), 5);
  const int e0 = env.numAgents();
  env.setPosition(0, Vec2(10, 16));
  const Vec2 at[5] = {{16, 16}, {16, 17.2}, {16, 15.0}, {16.6, 16}, {16, 17.9}};
  for (int j = 0; j < 5; ++j) {
    env.setPosition(e0 + j, at[j]);
    env.setOrder(e0 + j, Order::kStop);  // they stand still and do not fight
  }
  const int attack = kAttackFirst;  // zergling 0
  const StepResult r = env.step(&attack);
  // 35 - 30 = 5; a zergling acting after the hit in that tick regenerates 0.38 / 16 already.
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(env.enemy(j).hp, 5 + 0.38 / 32, 0.38 / 32 + 1e-12);
  EXPECT_DOUBLE_EQ(env.enemy(3).hp, 35);
  EXPECT_DOUBLE_EQ(env.enemy(4).hp, 35);
  // 3 x 30 damage; max_reward = 5 x 10 + 200 + 5 x 35 = 425.
  EXPECT_DOUBLE_EQ(r.reward, 90 * 20.0 / 425);
}

}  // namespace
}  // namespace fcmnet::smac
