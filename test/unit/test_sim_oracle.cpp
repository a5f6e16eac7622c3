// The scripted oracle: basic decisions and episode lengths against docs/design.md §4.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "fcmnet/sim/oracle.h"

namespace fcmnet::sim {
namespace {

TEST(Oracle, HeadsForTheGoalAndBrakes) {
  const ArenaOptions o;
  EXPECT_EQ(oracleAction(Vec2(0, 0), Vec2(0, 0), Vec2(1, 0), o), 2);   // +x
  EXPECT_EQ(oracleAction(Vec2(0, 0), Vec2(0, 0), Vec2(-1, 0), o), 1);  // -x
  EXPECT_EQ(oracleAction(Vec2(0, 0), Vec2(0, 0), Vec2(0, 1), o), 4);   // +y
  EXPECT_EQ(oracleAction(Vec2(0, 0), Vec2(0, 0), Vec2(0, -1), o), 3);  // -y
  EXPECT_EQ(oracleAction(Vec2(0, 0), Vec2(0, 0), Vec2(0, 0), o), 0);   // at the goal, at rest
  // Arriving fast: brake (push against the motion).
  EXPECT_EQ(oracleAction(Vec2(-0.05, 0), Vec2(1.5, 0), Vec2(0, 0), o), 1);
}

struct Stats {
  double mean = 0, sd = 0, success = 0;
};
Stats run(int n, int episodes, uint64_t seed) {
  ArenaOptions o;
  o.num_agents = n;
  Arena arena(o, seed);
  std::vector<int> a(n);
  double sum = 0, sum2 = 0;
  int ok = 0;
  for (int e = 0; e < episodes; ++e) {
    for (;;) {
      oracleActions(arena, a.data());
      const StepResult r = arena.step(a.data());
      if (r.done) {
        sum += arena.stepCount();
        sum2 += double(arena.stepCount()) * arena.stepCount();
        ok += r.success;
        arena.reset();
        break;
      }
    }
  }
  Stats s;
  s.mean = sum / episodes;
  s.sd = std::sqrt(sum2 / episodes - s.mean * s.mean);
  s.success = double(ok) / episodes;
  return s;
}

// docs/design.md §4: 11.8 (n = 2), 14.99 +- 0.20 (n = 5), 17.0 (n = 8), episode-length sd ~4-6.
// With 200 episodes the standard error is ~0.35: accept 5 of them either side.
TEST(Oracle, EpisodeLengthsMatchDesign) {
  const struct {
    int n;
    double design;
  } cases[] = {{2, 11.8}, {5, 14.99}, {8, 17.0}};
  for (const auto& c : cases) {
    const Stats s = run(c.n, 200, 1000 + c.n);
    const double se = s.sd / std::sqrt(200.0);
    EXPECT_NEAR(s.mean, c.design, std::max(5 * se, 1.0)) << "n " << c.n << " sd " << s.sd;
    EXPECT_EQ(s.success, 1.0) << "n " << c.n;
    RecordProperty("mean_length_n" + std::to_string(c.n), std::to_string(s.mean));
  }
}

}  // namespace
}  // namespace fcmnet::sim

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
