// One robot as a node runs it (fcmnet::ChainRobot) with a fake clock: what it ignores before
// start-up and after shutdown, the order in which it hands its decisions on, its deadlines on the
// injected clock, the inbox gate (forgeries, replays, the replay window following the robot's
// steps, observations), the weights' outcomes and the wait for the first weights, errors of its
// outputs, and (on the steady clock, with generous bounds) the deadline thread's loop.
#include <thread>

#include "chain_test_util.h"
#include "fcmnet/core/chain_robot.h"

namespace fcmnet::chain_test {
namespace {

/// What a robot handed on, in order: "send e.s ch<k> ->r" and "step e.s" / "abandoned e.s".
struct Recorder : ChainOutputs {
  std::vector<std::string> log;
  std::vector<ChainMessage> sent;
  std::vector<FinishedStep> steps;
  std::vector<std::string> errors;
  bool throw_on_send = false;
  void send(ChainMessage&& m) override {
    if (throw_on_send) throw std::runtime_error("publisher gone");
    log.push_back("send " + std::to_string(m.episode) + "." + std::to_string(m.step) + " ch" +
                  std::to_string(m.channel) + " ->" + std::to_string(m.receiver));
    sent.push_back(std::move(m));
  }
  void finished(const FinishedStep& f) override {
    log.push_back(std::string(f.publish_action ? "step " : "abandoned ") +
                  std::to_string(f.episode) + "." + std::to_string(f.step));
    steps.push_back(f);
  }
  void error(const char* doing, const std::exception& e) override {
    errors.push_back(std::string(doing) + ": " + e.what());
  }
};

/// Robot `index` of a fixed-order team of 3 on the fake clock `now`, with the team's weights.
struct Robot {
  int index;
  Recorder out;
  TimePoint now = t(0);
  ChainRobot robot;
  Robot(const Team& team, int i, std::shared_ptr<const TeamKey> key)
      : index(i), robot(withKey(options(i, 3), std::move(key)), out, [this] { return now; }) {
    robot.installModel(std::make_unique<ActorModel>(team.model->config(), team.model->params()), 1);
  }
  static ChainProtocolOptions withKey(ChainProtocolOptions o, std::shared_ptr<const TeamKey> key) {
    o.team_key = std::move(key);
    return o;
  }
  /// Its observation of step (episode, step) at `now`.
  bool observe(const Team& team, uint64_t episode, uint32_t step) {
    const std::vector<float> o = observation(team.config, episode, step, index);
    return robot.observe(episode, step, o.data());
  }
};

std::unique_ptr<Robot> makeRobot(const Team& team, int index,
                                 std::shared_ptr<const TeamKey> key = nullptr) {
  return std::make_unique<Robot>(team, index, std::move(key));
}

TEST(CoreChainRobot, IgnoresObservationsBeforeStartAndEverythingAfterStop) {
  Team team(smallConfig(3));
  auto r = makeRobot(team, 2);
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  EXPECT_FALSE(r->observe(team, 1, 0));  // the node is still setting up its topics
  EXPECT_FALSE(r->robot.observationMalformed());
  // Messages are taken from the start: buffered for the step to come.
  for (auto& m : ms) EXPECT_TRUE(r->robot.receive(m).accepted());
  auto c = r->robot.counters();
  EXPECT_EQ(c.steps, 0u);
  EXPECT_EQ(c.dropped_malformed, 0u);
  EXPECT_EQ(c.messages_received, 3u);
  EXPECT_TRUE(r->out.log.empty());
  r->robot.start();
  EXPECT_TRUE(r->observe(team, 1, 0));
  ASSERT_EQ(r->out.steps.size(), 1u);
  EXPECT_EQ(r->out.steps[0].status, (std::vector<uint8_t>{1, 1, 1}));
  EXPECT_TRUE(r->robot.observationMalformed());
  EXPECT_EQ(r->robot.counters().dropped_malformed, 1u);
  // After stop() nothing is taken or handed on.
  r->robot.stop();
  const size_t logged = r->out.log.size();
  EXPECT_FALSE(r->observe(team, 1, 1));
  EXPECT_FALSE(r->robot.observationMalformed());
  EXPECT_TRUE(r->robot.receive(messagesForRobot2(team, 1, 1, t(10))[0]).accepted());
  r->now = t(1000);
  r->robot.expireDue();
  c = r->robot.counters();
  EXPECT_EQ(c.steps, 1u);
  EXPECT_EQ(c.messages_received, 3u);
  EXPECT_EQ(c.dropped_malformed, 1u);
  EXPECT_EQ(r->out.log.size(), logged);
}

TEST(CoreChainRobot, HandsItsDecisionsOnInTheOrderTheyWereMade) {
  Team team(smallConfig(3));
  // Robot 2's last input (ch0 from robot 1) runs its cell, whose message to robot 0 goes out
  // before the step's report.
  auto r2 = makeRobot(team, 2);
  r2->robot.start();
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  r2->observe(team, 1, 0);
  r2->robot.receive(onChannel(ms, 1));
  r2->robot.receive(onChannel(ms, 2));
  r2->robot.receive(onChannel(ms, 0));
  EXPECT_EQ(r2->out.log,
            (std::vector<std::string>{"send 1.0 ch1 ->1", "send 1.0 ch0 ->0", "step 1.0"}));
  // Robot 0 is first on ch1 and ch2 and last on ch0: a newer observation abandons step 0 (ch0
  // on zeros, nothing to send), reports it, and only then sends step 1's first messages.
  auto r0 = makeRobot(team, 0);
  r0->robot.start();
  r0->observe(team, 1, 0);
  EXPECT_EQ(r0->out.log, (std::vector<std::string>{"send 1.0 ch1 ->2", "send 1.0 ch2 ->1"}));
  r0->out.log.clear();
  r0->now = t(10);
  r0->observe(team, 1, 1);
  EXPECT_EQ(r0->out.log,
            (std::vector<std::string>{"abandoned 1.0", "send 1.1 ch1 ->2", "send 1.1 ch2 ->1"}));
}

TEST(CoreChainRobot, DeadlinesRunOnTheInjectedClock) {
  Team team(smallConfig(3));
  auto r = makeRobot(team, 2);
  r->robot.start();
  r->now = t(100);
  EXPECT_EQ(r->robot.wakeAt(), t(100) + ChainRobot::kIdleWake);  // no step: look again later
  r->observe(team, 1, 0);
  // Position 1 is due 20 ms after the observation, position 2 40 ms after it.
  EXPECT_EQ(r->robot.wakeAt(), t(120));
  r->now = t(119.9);
  r->robot.expireDue();
  EXPECT_TRUE(r->out.log.empty());
  r->now = t(120);
  r->robot.expireDue();  // ch0 and ch1 on zeros: their messages go on
  EXPECT_EQ(r->out.log, (std::vector<std::string>{"send 1.0 ch0 ->0", "send 1.0 ch1 ->1"}));
  EXPECT_EQ(r->robot.wakeAt(), t(140));
  r->now = t(140);
  r->robot.expireDue();
  ASSERT_EQ(r->out.steps.size(), 1u);
  EXPECT_EQ(r->out.steps[0].status, (std::vector<uint8_t>{2, 2, 2}));
  EXPECT_EQ(r->out.steps[0].observed_at, t(100));
  EXPECT_EQ(r->robot.wakeAt(), t(140) + ChainRobot::kIdleWake);
}

TEST(CoreChainRobot, TheGateRefusesForgeriesAndReplaysAndCountsThemAtTheNextCall) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key);
  auto r = makeRobot(team, 2, key);
  r->robot.useGate(true);
  r->robot.start();
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  struct Case {
    const char* what;
    std::function<void(ChainMessage&)> change;
    bool own;
    GateVerdict verdict;
    bool verified;  ///< tag_verified after a pass
  };
  const std::vector<Case> cases = {
      {"genuine", [](ChainMessage&) {}, false, GateVerdict::kPass, true},
      {"a replay", [](ChainMessage&) {}, false, GateVerdict::kStale, false},
      {"forged", [](ChainMessage& m) { m.mac[0] ^= 1; }, false, GateVerdict::kUnauthenticated,
       false},
      {"untagged", [](ChainMessage& m) { m.mac.clear(); }, false, GateVerdict::kUnauthenticated,
       false},
      // Not a peer's caller id: the protocol counts it as spoofed.
      {"another caller", [](ChainMessage& m) { m.caller_id = "/intruder"; }, false,
       GateVerdict::kPass, false},
  };
  for (const Case& c : cases) {
    ChainMessage m = onChannel(ms, 0);
    c.change(m);
    EXPECT_EQ(r->robot.gateMessage(m, c.own), c.verdict) << c.what;
    if (c.verdict == GateVerdict::kPass) {
      EXPECT_EQ(m.tag_verified, c.verified) << c.what;
    }
  }
  // A peer's own object (in-process) is authentic untagged.
  ChainMessage own = onChannel(ms, 1);
  own.mac.clear();
  EXPECT_EQ(r->robot.gateMessage(own, true), GateVerdict::kPass);
  EXPECT_TRUE(own.tag_verified);
  r->robot.gateOverflow(true);
  r->robot.gateOverflow(false);
  // Counted at the robot's next call.
  EXPECT_EQ(r->robot.counters().messages_received, 0u);
  r->robot.expireDue();
  const auto c = r->robot.counters();
  EXPECT_EQ(c.messages_received, 4u);  // the replay, the forgery, the untagged, the overflow
  EXPECT_EQ(c.dropped_stale, 1u);
  EXPECT_EQ(c.dropped_unauthenticated, 2u);
  EXPECT_EQ(c.dropped_overflow, 2u);
  // The replay window follows the robot's steps: once it is at step 3, step 1 is past.
  ChainMessage step1 = messagesForRobot2(team, 1, 1, t(10))[0];
  r->observe(team, 1, 3);
  EXPECT_EQ(r->robot.gateMessage(step1, false), GateVerdict::kStale);
  // ... which only a gated robot's observations move.
  auto ungated = makeRobot(team, 2, key);
  ungated->robot.start();
  ungated->observe(team, 1, 3);
  ChainMessage again = messagesForRobot2(team, 1, 2, t(20))[0];
  EXPECT_EQ(ungated->robot.gateMessage(again, false), GateVerdict::kPass);
  // Without a key the gate passes everything.
  Team plain(smallConfig(3));
  auto plain_robot = makeRobot(plain, 2);
  ChainMessage untagged = messagesForRobot2(plain, 1, 0, t(0))[0];
  EXPECT_EQ(plain_robot->robot.gateMessage(untagged, false), GateVerdict::kPass);
  EXPECT_EQ(plain_robot->robot.gateMessage(untagged, false), GateVerdict::kPass);
  EXPECT_EQ(plain_robot->robot.gateObservation(1, 0, 0, false, false, [] { return false; }),
            GateVerdict::kPass);
}

TEST(CoreChainRobot, TheGatePassesOnlyAuthenticNewerObservations) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key);
  auto r = makeRobot(team, 2, key);
  struct Case {
    const char* what;
    uint64_t episode;
    uint32_t step;
    bool own, tagged, valid;
    GateVerdict verdict;
  };
  const auto P = GateVerdict::kPass, S = GateVerdict::kStale, U = GateVerdict::kUnauthenticated;
  for (const Case& c : std::vector<Case>{
           {"the world's object", 1, 0, true, false, false, P},
           {"tagged, step 1", 1, 1, false, true, true, P},
           {"a repeat", 1, 1, false, true, true, S},
           {"older", 1, 0, false, true, true, S},
           {"forged", 1, 2, false, true, false, U},
           {"untagged", 1, 2, false, false, false, U},
           {"the next episode", 2, 0, false, true, true, P},
       }) {
    bool looked = false;
    EXPECT_EQ(r->robot.gateObservation(c.episode, c.step, 0, c.own, c.tagged,
                                       [&] {
                                         looked = true;
                                         return c.valid;
                                       }),
              c.verdict)
        << c.what;
    EXPECT_EQ(looked, !c.own && c.tagged) << c.what;  // the tag is checked only when needed
  }
  // With untagged observations allowed, an untagged one passes (repeats too: it proves nothing).
  ChainProtocolOptions o = options(2, 3);
  o.team_key = key;
  o.require_auth = false;
  Recorder out;
  ChainRobot lax(o, out);
  for (int k = 0; k < 2; ++k)
    EXPECT_EQ(lax.gateObservation(1, 0, 0, false, false, [] { return false; }), GateVerdict::kPass);
  EXPECT_EQ(lax.gateObservation(1, 0, 0, false, true, [] { return false; }),
            GateVerdict::kUnauthenticated);
  r->robot.useGate(true);
  r->robot.expireDue();
  EXPECT_EQ(r->robot.counters().observations_stale, 2u);
  EXPECT_EQ(r->robot.counters().observations_unauthenticated, 2u);
}

/// A gated robot's observation as a node hands it on: through the gate (tagged, valid), then in.
GateVerdict gatedObserve(Robot& r, const Team& team, uint64_t episode, uint32_t step) {
  const GateVerdict v = r.robot.gateObservation(episode, step, 0, false, true, [] { return true; });
  if (v == GateVerdict::kPass) r.observe(team, episode, step);
  return v;
}

TEST(CoreChainRobot, TheGateBoundsObservationsAndFollowsARestartedWorld) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key), old_run(smallConfig(3), 3, key),
      new_run(smallConfig(3), 3, key);
  auto r = makeRobot(team, 2, key);
  r->robot.useGate(true);
  r->robot.start();
  auto deliver = [&](Team& peers, uint64_t e, uint32_t s) {
    for (ChainMessage m : messagesForRobot2(peers, e, s, r->now)) {
      if (r->robot.gateMessage(m, false) == GateVerdict::kPass) r->robot.receive(std::move(m));
    }
  };
  ASSERT_EQ(gatedObserve(*r, team, 50, 0), GateVerdict::kPass);
  deliver(old_run, 50, 0);
  ASSERT_EQ(r->out.steps.size(), 1u);
  // Far ahead: refused by the gate and counted; the next real one is taken and acted on.
  EXPECT_EQ(gatedObserve(*r, team, 606, 0), GateVerdict::kFuture);
  ASSERT_EQ(gatedObserve(*r, team, 50, 1), GateVerdict::kPass);
  deliver(old_run, 50, 1);
  ASSERT_EQ(r->out.steps.size(), 2u);
  EXPECT_EQ(r->out.steps[1].step, 1u);
  EXPECT_EQ(r->robot.counters().dropped_future, 1u);
  // The world restarts: after resync_after observations that follow one another the gate, the
  // protocol and the replay guard follow it, and the new run's messages are used.
  const uint32_t w = options(2, 3).resync_after;
  for (uint32_t s = 0; s + 1 < w; ++s) {
    EXPECT_EQ(gatedObserve(*r, team, 0, s), GateVerdict::kStale) << s;
    messagesForRobot2(new_run, 0, s, r->now);
  }
  EXPECT_EQ(gatedObserve(*r, team, 0, w - 1), GateVerdict::kPass);
  deliver(new_run, 0, w - 1);
  ASSERT_EQ(r->out.steps.size(), 3u);
  EXPECT_TRUE(r->out.steps[2].publish_action);
  EXPECT_EQ(r->out.steps[2].episode, 0u);
  EXPECT_EQ(r->out.steps[2].status, (std::vector<uint8_t>{1, 1, 1}));  // all three received
  EXPECT_EQ(gatedObserve(*r, team, 0, w), GateVerdict::kPass);
  deliver(new_run, 0, w);
  ASSERT_EQ(r->out.steps.size(), 4u);
  EXPECT_EQ(r->out.steps[3].status, (std::vector<uint8_t>{1, 1, 1}));
  EXPECT_EQ(r->robot.counters().observations_stale, w - 1);
  EXPECT_EQ(r->robot.counters().dropped_stale, 0u);
}

TEST(CoreChainRobot, TheGateRefusesAnOversizedMessageBeforeItsTag) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key);
  auto r = makeRobot(team, 2, key);
  r->robot.useGate(true);
  r->robot.start();
  r->observe(team, 1, 0);
  const ChainMessage genuine = onChannel(messagesForRobot2(team, 1, 0, t(0)), 0);
  // 2e6 values instead of the model's hidden size, with a tag that would not verify: refused as
  // malformed, so the tag was never looked at (else it would be unauthenticated).
  for (bool h : {true, false}) {
    ChainMessage big = genuine;
    (h ? big.payload.h : big.payload.c).assign(2000000, 0.5f);
    big.mac[0] ^= 1;
    EXPECT_EQ(r->robot.gateMessage(big, false), GateVerdict::kMalformed) << h;
    EXPECT_FALSE(big.tag_verified);
  }
  // So is anything before the robot has weights (the protocol would drop it as malformed too).
  Recorder out;
  ChainProtocolOptions o = options(2, 3);
  o.team_key = key;
  ChainRobot bare(o, out);
  bare.useGate(true);
  ChainMessage m = genuine;
  EXPECT_EQ(bare.gateMessage(m, false), GateVerdict::kMalformed);
  r->robot.expireDue();
  const auto c = r->robot.counters();
  EXPECT_EQ(c.dropped_malformed, 2u);
  EXPECT_EQ(c.dropped_unauthenticated, 0u);
  EXPECT_EQ(c.messages_received, 2u);
  // The genuine message still passes.
  ChainMessage ok = genuine;
  EXPECT_EQ(r->robot.gateMessage(ok, false), GateVerdict::kPass);
}

TEST(CoreChainRobot, WeightsOutcomesAreCountedAndEndTheWait) {
  const ModelConfig c = smallConfig(3);
  Recorder out;
  TimePoint now = t(0);
  ChainRobot r(options(2, 3), out, [&] { return now; });
  int looks = 0;
  // Nothing comes: the wait ends when it is told to stop, or when its time is up.
  EXPECT_FALSE(r.waitForModel(t(1000), [&] { return ++looks < 3; }));
  EXPECT_EQ(looks, 3);
  now = t(1000);
  EXPECT_FALSE(r.waitForModel(t(1000), [] { return true; }));
  r.weightsUnsigned(4);
  EXPECT_TRUE(r.weightsNewer(2));
  // Weights that come while it waits end the wait.
  now = t(0);
  std::thread offer([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    EXPECT_EQ(r.offerModel(makeModel(c, 3), 2, nullptr), ChainProtocol::Offer::kInstalled);
  });
  EXPECT_TRUE(r.waitForModel(t(1000), [] { return true; }));
  offer.join();
  EXPECT_EQ(r.weightsVersion(), 2u);
  EXPECT_FALSE(r.weightsNewer(2));  // a latched repeat
  ModelConfig other = c;
  other.hidden = 16;
  std::string why;
  EXPECT_EQ(r.offerModel(makeModel(other, 3), 3, &why), ChainProtocol::Offer::kMismatch);
  EXPECT_NE(why.find("weights version 3"), std::string::npos) << why;
  r.weightsRejected();
  const auto k = r.counters();
  EXPECT_EQ(k.weights_received, 3u);
  EXPECT_EQ(k.weights_rejected, 3u);  // unsigned, mismatched, failed its checks
  EXPECT_EQ(k.weights_unsigned, 1u);
  EXPECT_EQ(r.weightsVersion(), 2u);
}

TEST(CoreChainRobot, AnOutputErrorDropsTheDecisionsAndTheRobotGoesOn) {
  Team team(smallConfig(3));
  auto r = makeRobot(team, 0);
  r->robot.start();
  r->out.throw_on_send = true;
  r->observe(team, 1, 0);  // robot 0 sends at once (first on ch1 and ch2)
  ASSERT_EQ(r->out.errors.size(), 1u);
  EXPECT_EQ(r->out.errors[0], "handling an observation: publisher gone");
  r->out.throw_on_send = false;
  r->now = t(10);
  r->observe(team, 1, 1);  // abandons step 0; step 1's messages go out
  EXPECT_EQ(r->out.log,
            (std::vector<std::string>{"abandoned 1.0", "send 1.1 ch1 ->2", "send 1.1 ch2 ->1"}));
}

TEST(CoreChainRobot, TheDeadlineThreadGivesUpOnMissingMessages) {
  // The steady clock: robot 2 hears nothing; its deadline thread runs the cells on zeros within
  // 2 · 20 ms (bounded here by 10 s: the machine may be loaded), and returns after stop().
  Team team(smallConfig(3));
  Recorder out;
  ChainRobot r(options(2, 3), out);
  r.installModel(std::make_unique<ActorModel>(team.model->config(), team.model->params()), 1);
  r.start();
  std::thread deadlines([&] { r.runDeadlines(); });
  const auto o = observation(team.config, 1, 0, 2);
  r.observe(1, 0, o.data());
  const auto until = Clock::now() + std::chrono::seconds(10);
  while (r.counters().steps == 0 && Clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  r.stop();
  deadlines.join();
  ASSERT_EQ(out.steps.size(), 1u);
  EXPECT_EQ(out.steps[0].status, (std::vector<uint8_t>{2, 2, 2}));
  EXPECT_TRUE(out.steps[0].publish_action);
}

}  // namespace
}  // namespace fcmnet::chain_test
