// The robots' run (docs/security.md, "Runs") with a fake clock: the chain protocol puts the run it
// follows into every message it sends and drops authentic messages of another run (a message
// recorded in an earlier run and replayed at the same episode and step); ChainRobot adopts the
// world's validly tagged, newer announcement, refuses a replayed older one, drops observations and
// messages of other runs in its gate, and follows a restarted world at once.
#include "chain_test_util.h"
#include "fcmnet/core/chain_robot.h"

namespace fcmnet::chain_test {
namespace {

/// What a robot handed on: its messages and steps, and "abandoned e.s" / "step e.s" in order.
struct Recorder : ChainOutputs {
  std::vector<std::string> log;
  std::vector<ChainMessage> sent;
  std::vector<FinishedStep> steps;
  void send(ChainMessage&& m) override { sent.push_back(std::move(m)); }
  void finished(const FinishedStep& f) override {
    log.push_back(std::string(f.publish_action ? "step " : "abandoned ") +
                  std::to_string(f.episode) + "." + std::to_string(f.step));
    steps.push_back(f);
  }
  void error(const char*, const std::exception& e) override { ADD_FAILURE() << e.what(); }
};

void adoptAll(Team& team, uint64_t run) {
  for (int i = 0; i < team.config.num_agents; ++i) {
    Decisions d;
    team[i].adoptRun(run, d);
    team.collect(i, d);
  }
}

TEST(CoreChainRun, AMessageOfAnotherRunIsRejectedAndCounted) {
  const auto key = teamKey();
  // Run 11: robots 0 and 1 send robot 2 its messages of step (1, 0); recorded.
  Team earlier(smallConfig(3), 3, key);
  adoptAll(earlier, 11);
  const auto recorded = messagesForRobot2(earlier, 1, 0, t(0));
  for (const auto& m : recorded) {
    EXPECT_EQ(m.run_nonce, 11u);
    EXPECT_TRUE(verifyChainMessage(*key, m));
  }
  // Run 12 under the same key: the recorded messages, replayed at the same (episode, step), are
  // authentic but of another run: dropped and counted, never used.
  Team team(smallConfig(3), 3, key);
  adoptAll(team, 12);
  team.observe(2, 1, 0, t(0));
  for (const auto& m : recorded) EXPECT_EQ(team.deliver(m).verdict, ChainCheck::kOtherRun);
  EXPECT_EQ(team[2].counters().dropped_other_run, 3u);
  EXPECT_EQ(team[2].counters().dropped_unauthenticated, 0u);
  // The run's own messages still come in and are used.
  for (const auto& m : messagesForRobot2(team, 1, 0, t(0))) EXPECT_TRUE(team.deliver(m).accepted());
  EXPECT_EQ(team.finished[2].back().status, (std::vector<uint8_t>{1, 1, 1}));
  EXPECT_EQ(team.finished[2].back().run_nonce, 12u);
  // Moved to this run (its nonce rewritten), the recorded tag breaks: unauthenticated.
  ChainMessage moved = recorded[0];
  moved.run_nonce = 12;
  moved.step = 1;
  EXPECT_EQ(team.deliver(moved).verdict, ChainCheck::kUnauthenticated);
}

TEST(CoreChainRun, AMessageOfAnotherTeamNamespaceIsUnauthenticated) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key);
  adoptAll(team, 5);
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(0));
  ChainMessage foreign = ms[0];
  tagChainMessage(*key, foreign, "/other_team/");  // the same key, another team
  EXPECT_EQ(team.deliver(foreign).verdict, ChainCheck::kUnauthenticated);
  EXPECT_EQ(team[2].counters().dropped_unauthenticated, 1u);
}

TEST(CoreChainRun, UntaggedOperationIsUnchanged) {
  // Without a key: no run, no tag, nothing checked.
  Team plain(smallConfig(3));
  for (const auto& m : messagesForRobot2(plain, 1, 0, t(0))) {
    EXPECT_EQ(m.run_nonce, 0u);
    EXPECT_TRUE(m.mac.empty());
  }
  // With a key and require_auth false, an untagged message has no run to check.
  const auto key = teamKey();
  Team lax(smallConfig(3), 3, key, false);
  adoptAll(lax, 9);
  auto ms = messagesForRobot2(lax, 1, 0, t(0));
  lax.observe(2, 1, 0, t(0));
  for (auto m : ms) {
    m.mac.clear();
    m.run_nonce = 4;
    EXPECT_TRUE(lax.deliver(m).accepted());
  }
  // A robot without a key adopts nothing and counts nothing.
  Recorder out;
  ChainRobot r(options(2, 3), out);
  const TeamKey k = randomTeamKey();
  EXPECT_EQ(r.offerRunAnnouncement(makeRunAnnouncement(k, newRunIdentity("/"), 1), false),
            RunFollower::Verdict::kUnauthenticated);
  EXPECT_EQ(r.runNonce(), 0u);
  EXPECT_EQ(r.counters().announcements_refused, 0u);
}

/// Robot 2 of a fixed-order team of 3 as a gated node runs it, with a key.
struct GatedRobot {
  Recorder out;
  TimePoint now = t(0);
  ChainRobot robot;
  GatedRobot(const Team& team, std::shared_ptr<const TeamKey> key)
      : robot(withKey(options(2, 3), std::move(key)), out, [this] { return now; }) {
    robot.installModel(std::make_unique<ActorModel>(team.model->config(), team.model->params()), 1);
    robot.useGate(true);
    robot.start();
  }
  static ChainProtocolOptions withKey(ChainProtocolOptions o, std::shared_ptr<const TeamKey> k) {
    o.team_key = std::move(k);
    return o;
  }
  /// An authentic observation of run `run` through the gate, then in.
  GateVerdict observe(const Team& team, uint64_t run, uint64_t episode, uint32_t step) {
    const GateVerdict v =
        robot.gateObservation(episode, step, run, false, true, [] { return true; });
    if (v == GateVerdict::kPass) {
      const std::vector<float> o = observation(team.config, episode, step, 2);
      robot.observe(episode, step, o.data());
    }
    return v;
  }
};

TEST(CoreChainRun, ARobotAdoptsANewerRunAndRefusesAReplayedOlderAnnouncement) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key);
  GatedRobot r(team, key);
  const RunIdentity a{21, "/"}, b{22, "/"};
  using V = RunFollower::Verdict;
  EXPECT_EQ(r.robot.offerRunAnnouncement(makeRunAnnouncement(*key, a, 100), false), V::kAdopted);
  EXPECT_EQ(r.robot.runNonce(), 21u);
  EXPECT_EQ(r.observe(team, 21, 1, 0), GateVerdict::kPass);
  EXPECT_EQ(r.robot.counters().runs_adopted, 1u);
  // Observations and messages of another run (the gate): dropped, counted.
  EXPECT_EQ(r.observe(team, 20, 1, 1), GateVerdict::kOtherRun);
  Team earlier(smallConfig(3), 3, key);
  adoptAll(earlier, 20);
  ChainMessage old = messagesForRobot2(earlier, 1, 0, t(0))[0];
  old.caller_id = callerOf(old.sender);
  EXPECT_EQ(r.robot.gateMessage(old, false), GateVerdict::kOtherRun);
  // Without the gate (an inline node) the same rule: observationOfRun.
  EXPECT_FALSE(r.robot.observationOfRun(20));
  EXPECT_TRUE(r.robot.observationOfRun(21));
  r.robot.expireDue();  // the gate's counts are added at the robot's next call
  EXPECT_EQ(r.robot.counters().dropped_other_run, 3u);
  // A newer run: adopted; then run a's announcement replayed: refused, counted, still run b.
  EXPECT_EQ(r.robot.offerRunAnnouncement(makeRunAnnouncement(*key, b, 200), false), V::kAdopted);
  EXPECT_EQ(r.robot.offerRunAnnouncement(makeRunAnnouncement(*key, a, 100), false), V::kOlder);
  EXPECT_EQ(r.robot.offerRunAnnouncement(makeRunAnnouncement(*key, b, 200), false), V::kRepeat);
  EXPECT_EQ(r.robot.runNonce(), 22u);
  const auto c = r.robot.counters();
  EXPECT_EQ(c.runs_adopted, 2u);
  EXPECT_EQ(c.announcements_refused, 1u);
  // What it sends from now on names run b.
  EXPECT_EQ(r.observe(team, 22, 0, 0), GateVerdict::kPass);
  r.now = t(1000);
  r.robot.expireDue();  // its cells run on zeros and send on
  ASSERT_FALSE(r.out.sent.empty());
  EXPECT_EQ(r.out.sent.back().run_nonce, 22u);
  EXPECT_TRUE(verifyChainMessage(*key, r.out.sent.back()));
}

TEST(CoreChainRun, ARestartedWorldIsFollowedAtOnce) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key);
  GatedRobot r(team, key);
  ASSERT_EQ(r.robot.offerRunAnnouncement(makeRunAnnouncement(*key, {31, "/"}, 100), false),
            RunFollower::Verdict::kAdopted);
  // Run 31 is at episode 50; a step is in progress (robot 2 waits for its messages).
  for (uint32_t s = 0; s < 8; ++s) ASSERT_EQ(r.observe(team, 31, 50, s), GateVerdict::kPass);
  const uint64_t steps_before = r.robot.counters().steps;
  // The world restarts: run 32, episodes from 0 again. Its announcement comes first (latched).
  ASSERT_EQ(r.robot.offerRunAnnouncement(makeRunAnnouncement(*key, {32, "/"}, 200), false),
            RunFollower::Verdict::kAdopted);
  EXPECT_EQ(r.out.log.back(), "abandoned 50.7");  // the old run's step: not acted on
  // The new run's first observation is taken at once: no resync_after observations lost.
  EXPECT_EQ(r.observe(team, 32, 0, 0), GateVerdict::kPass);
  EXPECT_EQ(r.observe(team, 32, 0, 1), GateVerdict::kPass);
  // A replayed observation of the old run, even one that would be the newest: other run.
  EXPECT_EQ(r.observe(team, 31, 50, 9), GateVerdict::kOtherRun);
  EXPECT_EQ(r.observe(team, 32, 0, 2), GateVerdict::kPass);
  r.robot.expireDue();
  r.now = t(1000);
  r.robot.expireDue();
  const auto c = r.robot.counters();
  EXPECT_EQ(c.observations_stale, 0u);
  EXPECT_EQ(c.dropped_future, 0u);
  EXPECT_EQ(c.dropped_other_run, 1u);
  EXPECT_EQ(c.steps, steps_before + 1 + 3);  // the abandoned one, then the new run's three
  EXPECT_EQ(r.out.steps.back().episode, 0u);
  EXPECT_EQ(r.out.steps.back().step, 2u);
  EXPECT_EQ(r.out.steps.back().run_nonce, 32u);
}

}  // namespace
}  // namespace fcmnet::chain_test
