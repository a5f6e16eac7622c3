// Can a map be won at all in this engine? A beam search over the agents' joint actions (each
// step: every legal joint action of every kept state, the best `width` states kept by enemy health
// lost and allied health left) answers it for a fixed start without any learning. It separates a
// map that our mechanics make unwinnable from one that MAPPO has not learnt (docs/smac.md,
// "What the runs show so far": 2m_vs_1z never won in 10M steps of training).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <vector>

#include "smac_test_util.h"

namespace fcmnet::smac {
namespace {

using test::shippedMap;
using test::shippedUnits;

struct SearchResult {
  bool won = false;
  int steps = 0;          ///< agent steps of the best episode
  int allies_left = 0;    ///< its allies alive at the end
  double enemy_left = 0;  ///< its enemies' hit points + shields at the end
};

double enemyLeft(const Env& e) {
  double s = 0;
  for (int j = 0; j < e.numEnemies(); ++j) s += e.enemy(j).hp + e.enemy(j).shield;
  return s;
}

double score(const Env& e) {
  double s = -enemyLeft(e);
  for (int a = 0; a < e.numAgents(); ++a) s += e.ally(a).hp + (e.ally(a).alive() ? 30 : 0);
  return e.won() ? s + 1e6 : s;
}

SearchResult beamSearch(const Env& start, size_t width) {
  const int n = start.numAgents(), A = start.numActions();
  int joint = 1;
  for (int a = 0; a < n; ++a) joint *= A;
  std::vector<Env> beam{start};
  std::vector<uint8_t> mask(static_cast<size_t>(n * A));
  std::vector<int> act(static_cast<size_t>(n));
  while (true) {
    std::vector<std::pair<double, Env>> next;
    for (const Env& e : beam) {
      if (e.ended()) {
        next.emplace_back(score(e), e);
        continue;
      }
      e.availActions(mask.data());
      for (int c = 0; c < joint; ++c) {
        bool legal = true;
        for (int a = 0, r = c; a < n; ++a, r /= A) {
          act[size_t(a)] = r % A;
          legal = legal && mask[size_t(a * A + act[size_t(a)])];
        }
        if (!legal) continue;
        Env child = e;
        child.step(act.data());
        next.emplace_back(score(child), std::move(child));
      }
    }
    std::stable_sort(next.begin(), next.end(),
                     [](const auto& x, const auto& y) { return x.first > y.first; });
    beam.clear();
    for (size_t k = 0; k < std::min(width, next.size()); ++k) beam.push_back(next[k].second);
    const bool all_ended =
        std::all_of(beam.begin(), beam.end(), [](const Env& e) { return e.ended(); });
    if (beam.front().won() || all_ended) break;
  }
  const Env& best = beam.front();
  return {best.won(), best.episodeStep(), best.aliveAllies(), enemyLeft(best)};
}

/// Both marines walk east (towards the zealot) until they may attack it, then attack it and never
/// move again.
SearchResult standAndShoot(Env env) {
  std::vector<int> act(static_cast<size_t>(env.numAgents()));
  while (!env.ended()) {
    for (int a = 0; a < env.numAgents(); ++a)
      act[size_t(a)] = !env.ally(a).alive()               ? 0
                       : env.availAction(a, kAttackFirst) ? int(kAttackFirst)
                                                          : int(kEast);
    env.step(act.data());
  }
  return {env.won(), env.episodeStep(), env.aliveAllies(), enemyLeft(env)};
}

// 2m_vs_1z as shipped: a standing fight loses (the zealot's 2 x 8 every 0.86 s kills a marine in
// 3 hits, the marines need ~9 s for its 150 hit points and shields), but the map can be won: the
// search finds a win in which one marine leads the zealot away while the other shoots. Winning
// needs that chase; a zealot faster than the marines (speed 4.13, a stalker's, instead of 3.15)
// leaves nothing to find, which shows the search does not win everything.
TEST(SmacWinnable, TwoMarinesBeatTheZealotOnlyByLeadingItAway) {
  UnitCatalog units = shippedUnits();
  const MapSpec map = shippedMap("2m_vs_1z", units);
  Env env(map, units, 1);
  env.reset();

  const SearchResult stand = standAndShoot(env);
  EXPECT_FALSE(stand.won);
  EXPECT_EQ(stand.allies_left, 0);
  EXPECT_GT(stand.enemy_left, 50);

  const SearchResult found = beamSearch(env, 50);
  EXPECT_TRUE(found.won) << "enemy left " << found.enemy_left;
  EXPECT_GE(found.allies_left, 1);
  EXPECT_LE(found.steps, map.episode_limit);
  EXPECT_GT(found.steps, stand.steps) << "a win needs a longer fight than standing still";

  for (UnitType& t : units.types)
    if (t.name == "zealot") t.speed = 4.13;
  Env fast(shippedMap("2m_vs_1z", units), units, 1);
  fast.reset();
  const SearchResult chased = beamSearch(fast, 50);
  EXPECT_FALSE(chased.won);
  EXPECT_EQ(chased.allies_left, 0);
}

}  // namespace
}  // namespace fcmnet::smac
