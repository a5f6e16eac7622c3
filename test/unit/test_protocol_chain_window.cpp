// The step window of a robot's observations (fcmnet::ObservationWindow in ChainProtocol) on a
// fake clock: one far-future observation is dropped and counted and cannot make the real ones
// after it stale; a restarted world (episode ids from 0 again) is followed after resync_after
// observations in a row that follow one another, and a lone old or scattered one re-syncs nothing.
#include "chain_test_util.h"

namespace fcmnet::chain_test {
namespace {

bool at(const ChainProtocol& p, uint64_t episode, uint32_t step) {
  uint64_t e = 0;
  uint32_t s = 0;
  return p.referenceStep(&e, &s) && e == episode && s == step;
}

/// Robot 2 of `team` runs step (episode, step) with the messages that robots 0 and 1 of `peers`
/// (a team of the same weights, in the same run as the world) send it: whether it acted on it.
bool runStep(Team& team, Team& peers, uint64_t episode, uint32_t step, TimePoint now) {
  const size_t before = team.finished[2].size();
  team.observe(2, episode, step, now);
  for (auto& m : messagesForRobot2(peers, episode, step, now)) team.deliver(m);
  return team.finished[2].size() == before + 1 && team.finished[2].back().publish_action &&
         team.finished[2].back().episode == episode && team.finished[2].back().step == step;
}

TEST(CoreChainProtocol, AFarFutureObservationIsDroppedAndTheNextRealOneUsed) {
  Team team(smallConfig(3)), peers(smallConfig(3));
  ASSERT_TRUE(runStep(team, peers, 3, 0, t(0)));
  // An observation of episode 606 (recorded in a longer run, or forged without a key): dropped.
  team.observe(2, 606, 0, t(10));
  EXPECT_EQ(team[2].counters().dropped_future, 1u);
  EXPECT_TRUE(at(team[2], 3, 0));
  EXPECT_FALSE(team[2].active());
  // The world's next observation is still taken and acted on (before: stale for 600 episodes).
  EXPECT_TRUE(runStep(team, peers, 3, 1, t(20)));
  EXPECT_EQ(team[2].counters().observations_stale, 0u);
  // The window: at most kMaxStepsAhead steps ahead, or the next episode's first steps.
  const uint32_t k = static_cast<uint32_t>(ChainProtocol::kMaxStepsAhead);
  team.observe(2, 3, 2 + k, t(30));  // 1 + k + 1: too far
  team.observe(2, 4, k, t(31));      // the next episode's step k: too far
  EXPECT_EQ(team[2].counters().dropped_future, 3u);
  EXPECT_TRUE(at(team[2], 3, 1));
  team.observe(2, 3, 1 + k, t(40));  // k ahead: taken (the robot missed k - 1 steps)
  EXPECT_TRUE(at(team[2], 3, 1 + k));
  team.observe(2, 4, k - 1, t(50));  // the next episode's step k - 1: taken
  EXPECT_TRUE(at(team[2], 4, k - 1));
  EXPECT_EQ(team[2].counters().dropped_future, 3u);
}

TEST(CoreChainProtocol, ARestartedWorldIsFollowedAfterResyncAfterObservations) {
  Team team(smallConfig(3)), old_run(smallConfig(3)), new_run(smallConfig(3));
  for (uint32_t s = 0; s < 3; ++s) ASSERT_TRUE(runStep(team, old_run, 50, s, t(10.0 * s)));
  // The world restarts: episode 0 again. Its first resync_after - 1 observations are old ones to
  // the robot (stale, counted); the resync_after-th, which follows them, re-syncs it.
  const uint32_t w = options(2, 3).resync_after;
  ASSERT_GE(w, 2u);
  for (uint32_t s = 0; s + 1 < w; ++s) {
    team.observe(2, 0, s, t(100 + s));
    EXPECT_TRUE(at(team[2], 50, 2)) << s;
    for (auto& m : messagesForRobot2(new_run, 0, s, t(100 + s))) team.deliver(m);
  }
  EXPECT_EQ(team[2].counters().observations_stale, w - 1);
  EXPECT_EQ(team.finished[2].size(), 3u);
  EXPECT_TRUE(runStep(team, new_run, 0, w - 1, t(200)));
  EXPECT_TRUE(runStep(team, new_run, 0, w, t(210)));  // and it goes on in the new numbering
  // Its memory started afresh at the re-sync: the logits are those of a fresh robot 2 at that
  // step with the same messages.
  Team fresh(smallConfig(3)), fresh_peers(smallConfig(3));
  for (uint32_t s = 0; s + 1 < w; ++s) messagesForRobot2(fresh_peers, 0, s, t(0));
  fresh.observe(2, 0, w - 1, t(0));  // its first observation: taken
  for (auto& m : messagesForRobot2(fresh_peers, 0, w - 1, t(0))) fresh.deliver(m);
  ASSERT_EQ(fresh.finished[2].size(), 1u);
  EXPECT_EQ(team.finished[2][3].logits, fresh.finished[2][0].logits);
}

TEST(CoreChainProtocol, LoneOrScatteredOutOfWindowObservationsReSyncNothing) {
  Team team(smallConfig(3)), peers(smallConfig(3));
  const uint32_t w = options(2, 3).resync_after;
  ASSERT_TRUE(runStep(team, peers, 50, 0, t(0)));
  // A replayed (0, s) between every two real observations: the real ones break each run.
  for (uint32_t s = 1; s < 3 * w; ++s) {
    team.observe(2, 0, s, t(10.0 * s));
    EXPECT_TRUE(runStep(team, peers, 50, s, t(10.0 * s + 1))) << s;
  }
  EXPECT_EQ(team[2].counters().observations_stale, 3 * w - 1);
  // Out-of-window ones that do not follow one another (far apart) never make a run either.
  for (uint32_t j = 0; j < 3 * w; ++j) team.observe(2, 600 + 10 * j, 0, t(500 + j));
  EXPECT_EQ(team[2].counters().dropped_future, 3 * w);
  EXPECT_TRUE(at(team[2], 50, 3 * w - 1));
  EXPECT_TRUE(runStep(team, peers, 50, 3 * w, t(900)));
}

TEST(CoreChainProtocol, ResyncAfterIsValidated) {
  for (uint32_t bad : {0u, 1u, 1001u}) {
    ChainProtocolOptions o = options(0, 3);
    o.resync_after = bad;
    EXPECT_THROW(ChainProtocol{o}, std::invalid_argument) << bad;
  }
  ChainProtocolOptions o = options(0, 3);
  o.resync_after = 2;
  EXPECT_NO_THROW(ChainProtocol{o});
}

}  // namespace
}  // namespace fcmnet::chain_test
