// The chain protocol's inbox (fcmnet::ChainProtocol) with a fake clock, as robot 2 of a team of
// 3 sees it: messages in order, early (buffered, then used; forgotten for a skipped step), too far
// ahead and the bounded buffer, late (the deadline passed: zeros), duplicates, spoofed and
// malformed senders and payloads, a model without channels, and a newer observation that
// abandons the step.
#include "chain_test_util.h"

namespace fcmnet::chain_test {
namespace {

TEST(CoreChainProtocol, InOrderMessagesAreUsed) {
  Team team(smallConfig(3));
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  ASSERT_EQ(ms.size(), 3u);
  team.observe(2, 1, 0, t(0));
  EXPECT_TRUE(team[2].active());
  EXPECT_EQ(team[2].nextDeadline(), t(0) + std::chrono::milliseconds(20));
  for (auto& m : ms) EXPECT_TRUE(team.deliver(m).accepted());
  ASSERT_EQ(team.finished[2].size(), 1u);
  const FinishedStep& f = team.finished[2][0];
  EXPECT_TRUE(f.publish_action);
  EXPECT_EQ(f.status, (std::vector<uint8_t>{1, 1, 1}));
  EXPECT_EQ(f.predecessor, (std::vector<int16_t>{1, 0, 1}));
  EXPECT_EQ(f.observed_at, t(0));
  EXPECT_EQ(f.weights_version, 1u);
  EXPECT_EQ(team[2].nextDeadline(), TimePoint::max());
  const auto o = observation(team.config, 1, 0, 2);
  EXPECT_EQ(f.logits, directLogits(*team.model, 2, o, StepKey{5, 1, 0},
                                   {&onChannel(ms, 0).payload, &onChannel(ms, 1).payload,
                                    &onChannel(ms, 2).payload}));
  // Robot 2 is last on its own channel (ch2) and sends on ch0 (to robot 0) and ch1 (to robot 1).
  EXPECT_EQ(team[2].counters().messages_sent, 2u);
  EXPECT_EQ(team[2].counters().messages_received, 3u);
}

TEST(CoreChainProtocol, EarlyMessagesAreBufferedThenUsed) {
  Team team(smallConfig(3));
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  for (auto& m : ms) EXPECT_TRUE(team.deliver(m).accepted());  // before robot 2's observation
  EXPECT_EQ(team[2].buffered(), 3u);
  EXPECT_TRUE(team.finished[2].empty());
  team.observe(2, 1, 0, t(5));
  ASSERT_EQ(team.finished[2].size(), 1u);  // every input was there: done at once
  const FinishedStep& f = team.finished[2][0];
  EXPECT_EQ(f.status, (std::vector<uint8_t>{1, 1, 1}));
  EXPECT_EQ(team[2].buffered(), 0u);
  const auto o = observation(team.config, 1, 0, 2);
  EXPECT_EQ(f.logits, directLogits(*team.model, 2, o, StepKey{5, 1, 0},
                                   {&onChannel(ms, 0).payload, &onChannel(ms, 1).payload,
                                    &onChannel(ms, 2).payload}));
  EXPECT_EQ(team[2].counters().dropped_future + team[2].counters().dropped_stale, 0u);
}

TEST(CoreChainProtocol, BufferedMessagesOfSkippedStepsAreForgotten) {
  Team team(smallConfig(3));
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  for (auto& m : ms) team.deliver(m);
  EXPECT_EQ(team[2].buffered(), 3u);
  team.observe(2, 1, 1, t(10));  // step 0 never came to robot 2
  EXPECT_EQ(team[2].buffered(), 0u);
  EXPECT_TRUE(team[2].active());
}

TEST(CoreChainProtocol, MessagesTooFarAheadAreDropped) {
  Team team(smallConfig(3));
  // Before any step, everything is near.
  for (uint32_t s = 0; s < 3; ++s)
    for (auto& m : messagesForRobot2(team, 1, s, t(10.0 * s))) team.deliver(m);
  EXPECT_EQ(team[2].buffered(), 9u);
  team.observe(2, 1, 0, t(30));
  ASSERT_EQ(team.finished[2].size(), 1u);
  // Finished (1, 0): (1, 1), (1, 2) are buffered; (1, 3) is too far ahead, and so is step 2 of
  // the next episode, but its steps 0 and 1 are kept.
  Team other(smallConfig(3));
  struct Ahead {
    const char* what;
    std::vector<ChainMessage> messages;
    bool kept;
  };
  auto far = messagesForRobot2(other, 1, 3, t(0));  // made in step order, delivered below
  auto next0 = messagesForRobot2(other, 2, 0, t(0));
  auto next1 = messagesForRobot2(other, 2, 1, t(10));
  auto next2 = messagesForRobot2(other, 2, 2, t(20));
  for (const Ahead& r : std::vector<Ahead>{{"step 3", far, false},
                                           {"next episode's step 2", next2, false},
                                           {"next episode's step 0", next0, true},
                                           {"next episode's step 1", next1, true}}) {
    ASSERT_EQ(r.messages.size(), 3u) << r.what;
    const auto before = team[2].counters().dropped_future;
    for (const auto& m : r.messages) team.deliver(m);
    EXPECT_EQ(team[2].counters().dropped_future, before + (r.kept ? 0 : 3)) << r.what;
  }
  EXPECT_EQ(team[2].buffered(), 6u + 6u);
}

TEST(CoreChainProtocol, TheEarlyBufferIsBounded) {
  Team team(smallConfig(3));
  // Before its first step a robot keeps messages of any step: fill the buffer with copies that
  // differ in episode.
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  size_t delivered = 0;
  for (uint64_t e = 0; e < ChainProtocol::kMaxBuffered + 10; ++e)
    for (auto m : ms) {
      m.episode = 1000 + e;  // the chain slot of a fixed order does not depend on the step key
      team.deliver(std::move(m));
      ++delivered;
    }
  EXPECT_EQ(team[2].buffered(), ChainProtocol::kMaxBuffered);
  EXPECT_EQ(team[2].counters().dropped_future, delivered - ChainProtocol::kMaxBuffered);
}

TEST(CoreChainProtocol, DeadlinePassedMeansLostAsZeros) {
  Team team(smallConfig(3));
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(100));
  Decisions d;
  // Position 1 is due 20 ms after the observation, position 2 40 ms after it.
  team[2].expire(t(119.9), d);
  EXPECT_TRUE(d.runs.empty());
  team[2].expire(t(120), d);
  ASSERT_EQ(d.runs.size(), 2u);  // ch0 and ch1 (position 1); in channel order
  EXPECT_EQ(d.runs[0].channel, 0);
  EXPECT_EQ(d.runs[1].channel, 1);
  EXPECT_EQ(d.runs[0].status, ChainProtocol::kLostDeadline);
  EXPECT_TRUE(d.finished.empty());
  EXPECT_EQ(team[2].nextDeadline(), t(140));
  d.clear();
  // A late message for a channel already given up on is dropped as stale.
  EXPECT_TRUE(team.deliver(onChannel(ms, 0)).accepted());
  EXPECT_EQ(team[2].counters().dropped_stale, 1u);
  team[2].expire(t(140), d);
  ASSERT_EQ(d.finished.size(), 1u);
  const FinishedStep& f = d.finished[0];
  EXPECT_TRUE(f.publish_action);  // lost inputs still give an action, as in training
  EXPECT_EQ(f.status, (std::vector<uint8_t>{2, 2, 2}));
  EXPECT_EQ(f.counters.lost_deadline, 3u);
  const auto o = observation(team.config, 1, 0, 2);
  EXPECT_EQ(f.logits,
            directLogits(*team.model, 2, o, StepKey{5, 1, 0}, {nullptr, nullptr, nullptr}));
  // ... and after the step, its messages are stale.
  team.deliver(onChannel(ms, 2));
  EXPECT_EQ(team[2].counters().dropped_stale, 2u);
  EXPECT_EQ(team[2].nextDeadline(), TimePoint::max());
}

TEST(CoreChainProtocol, ALostPredecessorStillReachesItsSuccessorInTime) {
  // Robot 1 never hears robot 0 on ch2: it gives up at its position-1 deadline, runs its cell on
  // zeros and sends on, so robot 2 (position 2, twice the deadline) still gets a message.
  Team team(smallConfig(3));
  team.observeAll(1, 0, t(0));
  std::vector<ChainMessage> held;
  team.pump([](const ChainMessage& m) { return !(m.sender == 0 && m.channel == 2); }, &held);
  ASSERT_EQ(held.size(), 1u);
  EXPECT_TRUE(team[2].active());
  Decisions d;
  team[1].expire(t(20), d);
  team.collect(1, d);
  team.pump();
  EXPECT_FALSE(team[2].active());
  EXPECT_EQ(team.finished[2].back().status, (std::vector<uint8_t>{1, 1, 1}));
  EXPECT_EQ(team.finished[1].back().status[2], ChainProtocol::kLostDeadline);
}

TEST(CoreChainProtocol, DuplicatesAreDropped) {
  Team team(smallConfig(3));
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(0));
  team.deliver(onChannel(ms, 0));
  team.deliver(onChannel(ms, 0));  // the same message again, mid-step
  EXPECT_EQ(team[2].counters().dropped_stale, 1u);
  ChainMessage changed = onChannel(ms, 1);
  team.deliver(onChannel(ms, 1));
  changed.payload.h[0] = -changed.payload.h[0];  // a second, different one: the first counts
  team.deliver(changed);
  EXPECT_EQ(team[2].counters().dropped_stale, 2u);
  team.deliver(onChannel(ms, 2));
  ASSERT_EQ(team.finished[2].size(), 1u);
  const auto o = observation(team.config, 1, 0, 2);
  EXPECT_EQ(team.finished[2][0].logits,
            directLogits(
                *team.model, 2, o, StepKey{5, 1, 0},
                {&onChannel(ms, 0).payload, &onChannel(ms, 1).payload, &onChannel(ms, 2).payload}));
}

TEST(CoreChainProtocol, SpoofedSendersAreDropped) {
  Team team(smallConfig(3));
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(0));
  ChainMessage forged = onChannel(ms, 0);  // robot 1's slot, published by robot 0's node
  forged.caller_id = callerOf(0);
  ChainCheck c = team.deliver(forged);
  EXPECT_EQ(c.verdict, ChainCheck::kSpoofed);
  EXPECT_NE(c.why.find("/robot_0/policy"), std::string::npos) << c.why;
  forged.caller_id = "/intruder";
  EXPECT_EQ(team.deliver(forged).verdict, ChainCheck::kSpoofed);
  forged.caller_id = "/other_team/robot_1/policy";  // the right robot of another namespace
  EXPECT_EQ(team.deliver(forged).verdict, ChainCheck::kSpoofed);
  EXPECT_EQ(team[2].counters().dropped_spoofed, 3u);
  EXPECT_TRUE(team[2].active());
  EXPECT_TRUE(team.finished[2].empty());
  for (auto& m : ms) EXPECT_TRUE(team.deliver(m).accepted());  // the real ones still count
  EXPECT_EQ(team.finished[2].back().status, (std::vector<uint8_t>{1, 1, 1}));
}

TEST(CoreChainProtocol, MalformedMessagesAreDropped) {
  Team team(smallConfig(3));
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(0));
  const ChainMessage good = onChannel(ms, 0);  // ch0, robot 1 -> robot 2 at position 1
  std::vector<std::pair<std::string, ChainMessage>> bad;
  auto add = [&](const std::string& what, const std::function<void(ChainMessage&)>& f) {
    ChainMessage m = good;
    f(m);
    bad.emplace_back(what, m);
  };
  add("short h", [](ChainMessage& m) { m.payload.h.pop_back(); });
  add("bits in a real-valued message", [](ChainMessage& m) { m.payload.bits = {1, 2, 3}; });
  add("NaN", [](ChainMessage& m) { m.payload.c[2] = std::numeric_limits<float>::quiet_NaN(); });
  add("Inf", [](ChainMessage& m) { m.payload.h[1] = std::numeric_limits<float>::infinity(); });
  add("|h| > 1", [](ChainMessage& m) { m.payload.h[0] = 1.5f; });
  add("unknown channel", [](ChainMessage& m) { m.channel = 3; });
  add("another receiver", [](ChainMessage& m) { m.receiver = 0; });
  add("sender out of range", [](ChainMessage& m) { m.sender = 7; });
  add("sender is the receiver", [](ChainMessage& m) { m.sender = 2; });
  add("position 0", [](ChainMessage& m) { m.position = 0; });
  add("position n", [](ChainMessage& m) { m.position = 3; });
  // Well-formed, but not robot 2's predecessor's slot: robot 0 claims ch0 (its slot is ch0's
  // last; robot 1 sends into robot 2 there), and robot 1 claims position 2 of ch0.
  add("wrong sender slot", [](ChainMessage& m) {
    m.sender = 0;
    m.caller_id = callerOf(0);
  });
  add("wrong position", [](ChainMessage& m) { m.position = 2; });
  for (const auto& [what, m] : bad) {
    const ChainCheck c = team.deliver(m, 2);
    EXPECT_EQ(c.verdict, ChainCheck::kMalformed) << what;
    EXPECT_FALSE(c.why.empty()) << what;
  }
  EXPECT_EQ(team[2].counters().dropped_malformed, bad.size());
  EXPECT_EQ(team[2].counters().dropped_spoofed + team[2].counters().dropped_stale, 0u);
  EXPECT_TRUE(team[2].active());
  for (auto& m : ms) EXPECT_TRUE(team.deliver(m).accepted());
  EXPECT_EQ(team.finished[2].back().status, (std::vector<uint8_t>{1, 1, 1}));
  // A malformed observation is counted too.
  team[2].observationMalformed();
  EXPECT_EQ(team[2].counters().dropped_malformed, bad.size() + 1);
}

// The payload part of validateChainMessage is wireMessageError, the check RobotStep::runChannel
// applies (test_model_wire_message), word for word; then the bounds of a cell's values.
TEST(CoreChainProtocol, PayloadCheckIsTheWireMessageCheck) {
  const int n = 3, H = 4;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int bits : {0, 20}) {
    WireMessage real, binary;
    real.h.assign(H, 0.5f);
    real.c.assign(H, -3.f);
    binary.bits.assign(3, 0x0f);
    std::vector<WireMessage> payloads(8, real);
    payloads[1].h.pop_back();
    payloads[2].bits = {1};
    payloads[3].c[3] = nan;
    payloads[4] = binary;
    payloads[5] = binary;
    payloads[5].bits.pop_back();
    payloads[6] = binary;
    payloads[6].c.assign(H, 0.f);
    payloads[7] = WireMessage{};
    for (size_t i = 0; i < payloads.size(); ++i) {
      ChainMessage m;
      m.channel = 0;
      m.sender = 1;
      m.receiver = 2;
      m.position = 1;
      m.payload = payloads[i];
      EXPECT_EQ(validateChainMessage(m, n, H, bits, 2), wireMessageError(payloads[i], H, bits))
          << "bits " << bits << ", payload " << i;
    }
  }
  ChainMessage m;
  m.channel = 0;
  m.sender = 1;
  m.receiver = 2;
  m.position = 1;
  m.payload.h.assign(H, 0.f);
  m.payload.c.assign(H, 0.f);
  m.payload.h[2] = 1.5f;  // finite, so well-formed for wireMessageError, but not an LSTM's h
  EXPECT_EQ(wireMessageError(m.payload, H, 0), "");
  EXPECT_NE(validateChainMessage(m, n, H, 0, 2).find("outside [-1, 1]"), std::string::npos);
}

TEST(CoreChainProtocol, ModelsWithoutChannelsAcceptNoMessage) {
  Team team(smallConfig(3, MessageOrder::kFixed, 0.0, 0, Variant::kNocomm));
  EXPECT_EQ(team[2].channels(), 0);
  team.observe(2, 1, 0, t(0));
  ASSERT_EQ(team.finished[2].size(), 1u);  // nothing to wait for
  EXPECT_TRUE(team.finished[2][0].status.empty());
  ChainMessage m;
  m.episode = 1;
  m.step = 1;
  m.channel = 0;
  m.sender = 1;
  m.receiver = 2;
  m.position = 1;
  m.payload.h.assign(8, 0.f);
  m.payload.c.assign(8, 0.f);
  m.caller_id = callerOf(1);
  const ChainCheck c = team.deliver(m);
  EXPECT_EQ(c.verdict, ChainCheck::kMalformed);
  EXPECT_EQ(c.why, "this model has no channels");
}

TEST(CoreChainProtocol, ANewerObservationAbandonsTheStep) {
  Team team(smallConfig(3));
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(0));
  team.deliver(onChannel(ms, 1));
  team.observe(2, 1, 0, t(1));  // a repeat of the current step: ignored
  EXPECT_TRUE(team.finished[2].empty());
  team.observe(2, 1, 1, t(10));  // the world moved on
  ASSERT_EQ(team.finished[2].size(), 1u);
  const FinishedStep& f = team.finished[2][0];
  EXPECT_FALSE(f.publish_action);
  EXPECT_EQ(f.step, 0u);
  EXPECT_EQ(f.status, (std::vector<uint8_t>{2, 1, 2}));  // the pending ones ran on zeros
  EXPECT_EQ(f.counters.steps_abandoned, 1u);
  EXPECT_TRUE(team[2].active());  // step 1 has begun, from the abandoned step's memory
  EXPECT_EQ(team[2].nextDeadline(), t(30));
  // Its messages are now stale; so are older observations.
  team.deliver(onChannel(ms, 0));
  EXPECT_EQ(team[2].counters().dropped_stale, 1u);
  team.observe(2, 1, 0, t(11));
  EXPECT_EQ(team.finished[2].size(), 1u);
  // Each repeated or older observation was counted (a replay of the world's).
  EXPECT_EQ(team[2].counters().observations_stale, 2u);
  // Step 1 goes on with the memory the abandoned step left (as if robot 2 had acted).
  auto ms1 = messagesForRobot2(team, 1, 1, t(10));
  for (auto& m : ms1) team.deliver(m);
  ASSERT_EQ(team.finished[2].size(), 2u);
  EXPECT_TRUE(team.finished[2][1].publish_action);
  RobotStep s(*team.model, 2);
  const auto o0 = observation(team.config, 1, 0, 2), o1 = observation(team.config, 1, 1, 2);
  s.begin(o0.data(), StepKey{5, 1, 0});
  s.runChannel(0, nullptr);
  s.runChannel(1, &onChannel(ms, 1).payload);
  s.runChannel(2, nullptr);
  s.finish(true);
  s.begin(o1.data(), StepKey{5, 1, 1});
  for (int k = 0; k < 3; ++k) s.runChannel(k, &onChannel(ms1, k).payload);
  EXPECT_EQ(team.finished[2][1].logits, s.finish(true).logits);
}

}  // namespace
}  // namespace fcmnet::chain_test
