// The per-robot chain protocol (fcmnet::ChainProtocol) without ROS and with a fake clock: every
// branch of the step state machine (early, late, duplicate, spoofed, malformed, future, lost at
// the deadline, abandoned, weights switched at the step boundary), the acceptance rule shared with
// the bag replay (team namespace prefix, peers in one process, chain slot), and a team of
// protocols routed in-process against the centralized team forward; with a team key
// (team_auth.h): untagged, forged and replayed messages.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <deque>
#include <functional>
#include <limits>
#include <memory>

#include "fcmnet/core/chain_protocol.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/team_auth.h"
#include "fcmnet/core/wire_message.h"

namespace fcmnet {
namespace {

using Clock = ChainProtocol::Clock;
using TimePoint = ChainProtocol::TimePoint;
using Decisions = ChainProtocol::Decisions;
using FinishedStep = ChainProtocol::FinishedStep;

constexpr double kDeadline = 0.02;  // per chain position [s]

/// The fake clock: t(ms) milliseconds after an arbitrary origin.
TimePoint t(double ms) {
  return TimePoint{} + std::chrono::duration_cast<Clock::duration>(
                           std::chrono::duration<double, std::milli>(ms + 1e6));
}

ModelConfig smallConfig(int n = 3, MessageOrder order = MessageOrder::kFixed, double loss = 0.0,
                        int bits = 0, Variant variant = Variant::kFcmnet) {
  ModelConfig c;
  c.variant = variant;
  c.num_agents = n;
  c.hidden = 8;
  c.actor_embed = 6;
  c.critic_embed = 7;
  c.order = order;
  c.loss_prob = loss;
  c.bits = bits;
  c.validate();
  return c;
}

std::unique_ptr<ActorModel> makeModel(const ModelConfig& c, uint64_t seed) {
  Parameters<float> p(actorSpec(c).layout());
  initParameters(actorSpec(c), p, seed);
  // larger weights than the init so that every input matters numerically
  for (size_t i = 0; i < p.size(); ++i) p.data()[i] += 0.1f * std::sin(float(i) * 0.37f + seed);
  return std::make_unique<ActorModel>(c, std::move(p));
}

std::string callerOf(int j) {
  return "/robot_" + std::to_string(j) + "/policy";
}

ChainProtocolOptions options(int index, int n, uint64_t seed = 5) {
  ChainProtocolOptions o;
  o.index = index;
  o.robots = n;
  o.seed = seed;
  o.message_deadline_s = kDeadline;
  for (int j = 0; j < n; ++j)
    o.peer_caller_ids.push_back(peerCallerId("/", j, "policy", false, ""));
  return o;
}

std::vector<float> observation(const ModelConfig& c, uint64_t episode, uint64_t step, int robot) {
  std::vector<float> o(static_cast<size_t>(c.obsDim()));
  Rng rng(counterHash(77, episode, step, static_cast<uint64_t>(robot)));
  for (float& v : o) v = static_cast<float>(rng.uniform(-1.0, 1.0));
  return o;
}

/// A team of protocols whose messages are routed in-process through a queue (a test may hold,
/// reorder, drop or forge them), each robot with its own copy of the model.
struct Team {
  ModelConfig config;
  std::unique_ptr<ActorModel> model;
  std::vector<std::unique_ptr<ChainProtocol>> robots;
  std::deque<ChainMessage> queue;
  std::vector<std::vector<FinishedStep>> finished;
  std::vector<std::vector<ChainProtocol::ChannelRun>> runs;

  /// With `key`, every robot tags and checks messages with it (require_auth as given).
  explicit Team(const ModelConfig& c, uint64_t weights_seed = 3,
                std::shared_ptr<const TeamKey> key = nullptr, bool require_auth = true)
      : config(c) {
    model = makeModel(c, weights_seed);
    for (int i = 0; i < c.num_agents; ++i) {
      ChainProtocolOptions o = options(i, c.num_agents);
      o.team_key = key;
      o.require_auth = require_auth;
      robots.push_back(std::make_unique<ChainProtocol>(o));
      robots.back()->installModel(std::make_unique<ActorModel>(model->config(), model->params()),
                                  1);
    }
    finished.resize(c.num_agents);
    runs.resize(c.num_agents);
  }
  ChainProtocol& operator[](int i) { return *robots[i]; }
  void collect(int i, Decisions& d) {
    for (ChainMessage& m : d.sends) {
      m.caller_id = callerOf(i);
      queue.push_back(std::move(m));
    }
    for (auto& f : d.finished) finished[i].push_back(std::move(f));
    for (auto& r : d.runs) runs[i].push_back(r);
    d.clear();
  }
  void observe(int i, uint64_t episode, uint32_t step, TimePoint now) {
    Decisions d;
    const std::vector<float> o = observation(config, episode, step, i);
    robots[i]->observe(episode, step, o.data(), now, d);
    collect(i, d);
  }
  void observeAll(uint64_t episode, uint32_t step, TimePoint now) {
    for (int i = 0; i < config.num_agents; ++i) observe(i, episode, step, now);
  }
  /// Hands `m` to robot `to` (default: its receiver).
  ChainCheck deliver(ChainMessage m, int to = -1) {
    Decisions d;
    if (to < 0) to = m.receiver;
    const ChainCheck c = robots[to]->receive(std::move(m), d);
    collect(to, d);
    return c;
  }
  /// Delivers queued messages (and those they cause) while `keep` says so; the others are held
  /// back in `held`.
  void pump(const std::function<bool(const ChainMessage&)>& keep = nullptr,
            std::vector<ChainMessage>* held = nullptr) {
    while (!queue.empty()) {
      ChainMessage m = std::move(queue.front());
      queue.pop_front();
      if (keep && !keep(m)) {
        if (held) held->push_back(std::move(m));
        continue;
      }
      deliver(std::move(m));
    }
  }
};

/// Robot 2's logits for a step computed directly through RobotStep, with the channels in
/// `zeros` given zero input (lost) and the others `inputs[k]`.
std::vector<float> directLogits(const ActorModel& model, int robot, const std::vector<float>& obs,
                                const StepKey& key, const std::vector<const WireMessage*>& inputs) {
  RobotStep s(model, robot);
  s.begin(obs.data(), key);
  for (int k = 0; k < model.spec().numChannels(); ++k) s.runChannel(k, inputs[k]);
  return s.finish(true).logits;
}

// ----------------------------------------------------------------------------------------------
// The acceptance rule's names.

TEST(CoreChainProtocol, TeamPrefixAndPeerCallerIds) {
  EXPECT_EQ(teamPrefix("/robot_2", 2), "/");
  EXPECT_EQ(teamPrefix("/team/robot_2", 2), "/team/");
  EXPECT_EQ(teamPrefix("/a/b/robot_12", 12), "/a/b/");
  EXPECT_EQ(teamPrefix("/team/robot_3", 2), "/");  // not this robot's namespace
  EXPECT_EQ(teamPrefix("", 0), "/");
  EXPECT_EQ(peerCallerId("/team/", 1, "policy", false, "/team/world"), "/team/robot_1/policy");
  EXPECT_EQ(peerCallerId("/", 0, "ctl/policy", false, "/world"), "/robot_0/ctl/policy");
  EXPECT_EQ(peerCallerId("/team/", 1, "policy", true, "/team/world"), "/team/world");
}

// ----------------------------------------------------------------------------------------------
// A team of protocols equals the centralized team forward.

void expectTeamEqualsCentralized(const ModelConfig& c,
                                 std::shared_ptr<const TeamKey> key = nullptr) {
  Team team(c, 3, key);
  const int n = c.num_agents, A = c.num_actions, H = c.hidden;
  TeamForward central(*team.model);
  std::vector<float> mem_h(static_cast<size_t>(n * H), 0.f), mem_c(mem_h.size(), 0.f);
  std::vector<float> logits(static_cast<size_t>(n * A)), new_h(mem_h.size()), new_c(mem_h.size());
  int compared = 0, lost_injected = 0;
  for (uint64_t episode = 4; episode < 6; ++episode)
    for (uint32_t step = 0; step < 8; ++step) {
      team.observeAll(episode, step, t(10.0 * step));
      team.pump();
      std::vector<float> obs;
      for (int i = 0; i < n; ++i) {
        const auto o = observation(c, episode, step, i);
        obs.insert(obs.end(), o.begin(), o.end());
      }
      if (step == 0) {
        std::fill(mem_h.begin(), mem_h.end(), 0.f);
        std::fill(mem_c.begin(), mem_c.end(), 0.f);
      }
      central.run(obs.data(), mem_h.data(), mem_c.data(), StepKey{5, episode, step}, false, true,
                  logits.data(), new_h.data(), new_c.data());
      mem_h = new_h;
      mem_c = new_c;
      for (int i = 0; i < n; ++i) {
        ASSERT_FALSE(team[i].active())
            << "robot " << i << " episode " << episode << " step " << step;
        ASSERT_FALSE(team.finished[i].empty());
        const FinishedStep& f = team.finished[i].back();
        EXPECT_EQ(f.episode, episode);
        EXPECT_EQ(f.step, step);
        EXPECT_TRUE(f.publish_action);
        for (uint8_t s : f.status) {
          EXPECT_NE(s, ChainProtocol::kLostDeadline);
          lost_injected += s == ChainProtocol::kLostInjected;
        }
        for (int a = 0; a < A; ++a)
          EXPECT_NEAR(f.logits[a], logits[i * A + a],
                      1e-5 * std::max(1.0f, std::fabs(logits[i * A + a])));
        ++compared;
      }
    }
  EXPECT_EQ(compared, 2 * 8 * n);
  if (c.loss_prob > 0) {
    EXPECT_GT(lost_injected, 0);
  }
  uint64_t stale = 0;
  for (int i = 0; i < n; ++i) {
    const auto& k = team[i].counters();
    EXPECT_EQ(k.steps, 16u);
    EXPECT_EQ(k.dropped_malformed + k.dropped_spoofed + k.dropped_future, 0u);
    EXPECT_EQ(k.dropped_unauthenticated, 0u);
    EXPECT_EQ(k.lost_deadline, 0u);
    stale += k.dropped_stale;
  }
  // The sender of a message that loss injection drops still sends it; its receiver has run that
  // cell on zeros already and drops it as stale.
  EXPECT_EQ(stale, static_cast<uint64_t>(lost_injected));
}

TEST(CoreChainProtocol, TeamEqualsCentralizedFixedOrder) {
  expectTeamEqualsCentralized(smallConfig(3));
}

TEST(CoreChainProtocol, TeamEqualsCentralizedRandomOrderWithLoss) {
  expectTeamEqualsCentralized(smallConfig(5, MessageOrder::kRandom, 0.3));
}

TEST(CoreChainProtocol, TeamEqualsCentralizedBinarized) {
  expectTeamEqualsCentralized(smallConfig(3, MessageOrder::kRandom, 0.0, 20));
}

TEST(CoreChainProtocol, AuthenticatedTeamEqualsCentralized) {
  const auto key = std::make_shared<const TeamKey>(randomTeamKey());
  expectTeamEqualsCentralized(smallConfig(5, MessageOrder::kRandom, 0.3), key);
  expectTeamEqualsCentralized(smallConfig(3, MessageOrder::kRandom, 0.0, 20), key);
}

// ----------------------------------------------------------------------------------------------
// Robot 2 of a fixed-order team of 3: ch0 = [1, 2, 0], ch1 = [0, 2, 1], ch2 = [0, 1, 2], so it
// waits for ch0 from robot 1 (position 1), ch1 from robot 0 (position 1) and ch2 from robot 1
// (position 2, deadline 2 · message_deadline_s).

/// Runs robots 0 and 1 of step (episode, step) and returns the messages they send robot 2.
std::vector<ChainMessage> messagesForRobot2(Team& team, uint64_t episode, uint32_t step,
                                            TimePoint now) {
  team.observe(0, episode, step, now);
  team.observe(1, episode, step, now);
  std::vector<ChainMessage> held;
  team.pump([](const ChainMessage& m) { return m.receiver != 2; }, &held);
  return held;
}

const ChainMessage& onChannel(const std::vector<ChainMessage>& ms, int k) {
  for (const auto& m : ms)
    if (m.channel == k) return m;
  throw std::runtime_error("no message on channel " + std::to_string(k));
}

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
  auto far = messagesForRobot2(other, 1, 3, t(0));
  auto next0 = messagesForRobot2(other, 2, 0, t(0));
  auto next1 = messagesForRobot2(other, 2, 1, t(10));
  auto next2 = messagesForRobot2(other, 2, 2, t(20));
  const auto before = team[2].counters().dropped_future;
  for (auto& m : far) team.deliver(m);
  EXPECT_EQ(team[2].counters().dropped_future, before + 3);
  for (auto& m : next2) team.deliver(m);
  EXPECT_EQ(team[2].counters().dropped_future, before + 6);
  for (auto& m : next0) team.deliver(m);
  for (auto& m : next1) team.deliver(m);
  EXPECT_EQ(team[2].counters().dropped_future, before + 6);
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

// ----------------------------------------------------------------------------------------------
// A team with a key (fcmnet/core/team_auth.h).

std::shared_ptr<const TeamKey> teamKey() {
  return std::make_shared<const TeamKey>(randomTeamKey());
}

TEST(CoreChainProtocol, AuthenticatedMessagesAreTaggedAndUsed) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key);
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  for (const auto& m : ms) {
    EXPECT_EQ(m.mac.size(), kAuthTagBytes);
    EXPECT_TRUE(verifyChainMessage(*key, m));
  }
  team.observe(2, 1, 0, t(0));
  for (auto& m : ms) EXPECT_TRUE(team.deliver(m).accepted());
  EXPECT_EQ(team.finished[2].back().status, (std::vector<uint8_t>{1, 1, 1}));
  // Without a key nothing is tagged.
  Team plain(smallConfig(3));
  for (const auto& m : messagesForRobot2(plain, 1, 0, t(0))) EXPECT_TRUE(m.mac.empty());
}

TEST(CoreChainProtocol, UntaggedAndForgedMessagesAreUnauthenticated) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key);
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(0));
  ChainMessage untagged = onChannel(ms, 0);
  untagged.mac.clear();
  ChainCheck c = team.deliver(untagged);
  EXPECT_EQ(c.verdict, ChainCheck::kUnauthenticated);
  EXPECT_NE(c.why.find("no authentication tag"), std::string::npos) << c.why;
  // From the right node and chain slot, well-formed, but the payload changed after tagging.
  ChainMessage forged = onChannel(ms, 0);
  forged.payload.h[0] = -forged.payload.h[0];
  c = team.deliver(forged);
  EXPECT_EQ(c.verdict, ChainCheck::kUnauthenticated);
  EXPECT_NE(c.why.find("invalid authentication tag"), std::string::npos) << c.why;
  // Tagged with another key (another team, or a robot with a stale key file).
  ChainMessage other = onChannel(ms, 1);
  tagChainMessage(randomTeamKey(), other);
  EXPECT_EQ(team.deliver(other).verdict, ChainCheck::kUnauthenticated);
  // A tag copied from another message.
  ChainMessage copied = onChannel(ms, 2);
  copied.mac = onChannel(ms, 1).mac;
  EXPECT_EQ(team.deliver(copied).verdict, ChainCheck::kUnauthenticated);
  // Spoofed is checked before the tag; malformed before both.
  ChainMessage spoofed = onChannel(ms, 0);
  spoofed.caller_id = "/intruder";
  EXPECT_EQ(team.deliver(spoofed).verdict, ChainCheck::kSpoofed);
  ChainMessage malformed = untagged;
  malformed.payload.h.pop_back();
  EXPECT_EQ(team.deliver(malformed).verdict, ChainCheck::kMalformed);
  const auto& k = team[2].counters();
  EXPECT_EQ(k.dropped_unauthenticated, 4u);
  EXPECT_EQ(k.dropped_spoofed, 1u);
  EXPECT_EQ(k.dropped_malformed, 1u);
  EXPECT_TRUE(team[2].active());
  EXPECT_TRUE(team.finished[2].empty());
  for (auto& m : ms) EXPECT_TRUE(team.deliver(m).accepted());  // the real ones still count
  const auto o = observation(team.config, 1, 0, 2);
  EXPECT_EQ(team.finished[2].back().logits,
            directLogits(
                *team.model, 2, o, StepKey{5, 1, 0},
                {&onChannel(ms, 0).payload, &onChannel(ms, 1).payload, &onChannel(ms, 2).payload}));
  // A robot without the key (untagged) is unauthenticated for every peer: robot 2 runs on zeros.
  auto ms2 = messagesForRobot2(team, 1, 1, t(10));
  team.observe(2, 1, 1, t(10));
  for (auto& m : ms2) {
    m.mac.clear();
    EXPECT_EQ(team.deliver(m).verdict, ChainCheck::kUnauthenticated);
  }
  Decisions d;
  team[2].expire(t(10) + std::chrono::milliseconds(40), d);
  team.collect(2, d);
  EXPECT_EQ(team.finished[2].back().status, (std::vector<uint8_t>{2, 2, 2}));
}

TEST(CoreChainProtocol, ReplayedMessagesAreRefused) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key);
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  // Early: the first of a (step, channel) is kept, a replay of it is stale.
  EXPECT_TRUE(team.deliver(onChannel(ms, 0)).accepted());
  team.deliver(onChannel(ms, 0));
  EXPECT_EQ(team[2].buffered(), 1u);
  EXPECT_EQ(team[2].counters().dropped_stale, 1u);
  team.observe(2, 1, 0, t(0));
  // Mid-step: a replay of a used message is stale.
  team.deliver(onChannel(ms, 0));
  EXPECT_EQ(team[2].counters().dropped_stale, 2u);
  for (int k = 1; k < 3; ++k) team.deliver(onChannel(ms, k));
  ASSERT_EQ(team.finished[2].size(), 1u);
  // After the step: every replay is stale, and moving a message to a later step (or another
  // episode, channel or position) breaks its tag.
  for (const auto& m : ms) team.deliver(m);
  EXPECT_EQ(team[2].counters().dropped_stale, 5u);
  team.observe(2, 1, 1, t(10));
  for (const auto& m : ms) {
    ChainMessage moved = m;
    moved.step = 1;
    EXPECT_EQ(team.deliver(moved).verdict, ChainCheck::kUnauthenticated);
    moved = m;
    moved.episode = 2;
    moved.step = 0;
    EXPECT_EQ(team.deliver(moved).verdict, ChainCheck::kUnauthenticated);
  }
  EXPECT_EQ(team[2].counters().dropped_unauthenticated, 6u);
  EXPECT_EQ(team[2].counters().dropped_stale, 5u);
  EXPECT_EQ(team[2].buffered(), 0u);
}

// A transport that verified a tag itself (the policy node's inbox gate) marks the message: the
// protocol does not check it again; unmarked, a forgery is still caught. What the transport
// dropped is counted as the protocol would have counted it.
TEST(CoreChainProtocol, TransportVerifiedTagsAndTransportDrops) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key);
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(0));
  ChainMessage forged = onChannel(ms, 0);
  forged.mac[0] ^= 1;
  EXPECT_EQ(team.deliver(forged).verdict, ChainCheck::kUnauthenticated);
  forged.tag_verified = true;
  EXPECT_TRUE(team.deliver(forged).accepted());
  const auto before = team[2].counters();
  team[2].messageDropped(ChainCheck::kUnauthenticated, 3);
  team[2].messageDropped(ChainCheck::kAccepted, 2);
  team[2].overflowed(4, 1);
  team[2].observationUnauthenticated(5);
  team[2].observationStale(6);
  const auto& c = team[2].counters();
  EXPECT_EQ(c.messages_received, before.messages_received + 3 + 2 + 4);
  EXPECT_EQ(c.dropped_unauthenticated, before.dropped_unauthenticated + 3);
  EXPECT_EQ(c.dropped_stale, before.dropped_stale + 2);
  EXPECT_EQ(c.dropped_overflow, before.dropped_overflow + 5);
  EXPECT_EQ(c.observations_unauthenticated, before.observations_unauthenticated + 5);
  EXPECT_EQ(c.observations_stale, before.observations_stale + 6);
}

TEST(CoreChainProtocol, AuthNotRequiredAcceptsUntaggedButNotForged) {
  const auto key = teamKey();
  Team team(smallConfig(3), 3, key, /*require_auth=*/false);
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(0));
  ChainMessage forged = onChannel(ms, 0);
  forged.payload.h[0] = -forged.payload.h[0];
  EXPECT_EQ(team.deliver(forged).verdict, ChainCheck::kUnauthenticated);
  ChainMessage untagged = onChannel(ms, 0);
  untagged.mac.clear();
  EXPECT_TRUE(team.deliver(untagged).accepted());
  EXPECT_TRUE(team.deliver(onChannel(ms, 1)).accepted());
  EXPECT_TRUE(team.deliver(onChannel(ms, 2)).accepted());
  EXPECT_EQ(team.finished[2].back().status, (std::vector<uint8_t>{1, 1, 1}));
  // Without a key, tags are not looked at.
  Team plain(smallConfig(3));
  auto pm = messagesForRobot2(plain, 1, 0, t(0));
  plain.observe(2, 1, 0, t(0));
  for (auto& m : pm) {
    m.mac.assign(kAuthTagBytes, 0xee);
    EXPECT_TRUE(plain.deliver(m).accepted());
  }
}

TEST(CoreChainProtocol, PeersInOneProcessUnderANamespace) {
  // team_node: every robot is an object of one node, /team/world, under a namespace.
  const ModelConfig c = smallConfig(3);
  ChainProtocolOptions o = options(2, 3);
  for (int j = 0; j < 3; ++j)
    o.peer_caller_ids[j] =
        peerCallerId(teamPrefix("/team/robot_2", 2), j, "policy", true, "/team/world");
  ChainProtocol robot(o);
  auto model = makeModel(c, 3);
  robot.installModel(std::make_unique<ActorModel>(model->config(), model->params()), 0);
  Team team(c);
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  Decisions d;
  const auto obs = observation(c, 1, 0, 2);
  robot.observe(1, 0, obs.data(), t(0), d);
  ChainMessage m = onChannel(ms, 0);  // as a robot node of its own would send it
  EXPECT_EQ(robot.receive(m, d).verdict, ChainCheck::kSpoofed);
  for (auto& x : ms) {
    x.caller_id = "/team/world";
    EXPECT_TRUE(robot.receive(x, d).accepted());
  }
  ASSERT_EQ(d.finished.size(), 1u);
  EXPECT_EQ(d.finished[0].status, (std::vector<uint8_t>{1, 1, 1}));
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

TEST(CoreChainProtocol, ANewEpisodeResetsTheMemory) {
  Team team(smallConfig(3));
  for (uint32_t s = 0; s < 3; ++s) {
    team.observeAll(1, s, t(10.0 * s));
    team.pump();
  }
  team.observeAll(2, 0, t(40));
  team.pump();
  Team fresh(smallConfig(3));
  fresh.observeAll(2, 0, t(0));
  fresh.pump();
  for (int i = 0; i < 3; ++i)
    EXPECT_EQ(team.finished[i].back().logits, fresh.finished[i][0].logits);
}

TEST(CoreChainProtocol, WeightsSwitchOnlyAtAStepBoundary) {
  const ModelConfig c = smallConfig(3);
  Team team(c);
  ChainProtocol& r = team[2];
  auto ms = messagesForRobot2(team, 1, 0, t(0));
  team.observe(2, 1, 0, t(0));
  team.deliver(onChannel(ms, 0));
  // A newer version mid-step waits for the step's end.
  EXPECT_TRUE(r.weightsOffered(2));
  auto v2 = makeModel(c, 99);
  const ActorModel v2copy(v2->config(), v2->params());
  EXPECT_EQ(r.offerModel(std::move(v2), 2), ChainProtocol::Offer::kPending);
  EXPECT_EQ(r.weightsVersion(), 1u);
  EXPECT_FALSE(r.weightsOffered(2));  // a latched repeat needs no checking
  EXPECT_EQ(r.counters().weights_received, 2u);
  team.deliver(onChannel(ms, 1));
  team.deliver(onChannel(ms, 2));
  ASSERT_EQ(team.finished[2].size(), 1u);
  const FinishedStep& f0 = team.finished[2][0];
  EXPECT_EQ(f0.weights_version, 1u);  // computed by the old weights, all of it
  const auto o0 = observation(c, 1, 0, 2);
  EXPECT_EQ(f0.logits, directLogits(*team.model, 2, o0, StepKey{5, 1, 0},
                                    {&onChannel(ms, 0).payload, &onChannel(ms, 1).payload,
                                     &onChannel(ms, 2).payload}));
  EXPECT_EQ(r.weightsVersion(), 2u);
  EXPECT_EQ(r.counters().weights_switches, 1u);
  EXPECT_EQ(f0.counters.weights_switches, 0u);
  // The next step runs the new weights on the memory the old ones left.
  auto ms1 = messagesForRobot2(team, 1, 1, t(10));
  team.observe(2, 1, 1, t(10));
  for (auto& m : ms1) team.deliver(m);
  ASSERT_EQ(team.finished[2].size(), 2u);
  EXPECT_EQ(team.finished[2][1].weights_version, 2u);
  RobotStep old_step(*team.model, 2);
  old_step.begin(o0.data(), StepKey{5, 1, 0});
  for (int k = 0; k < 3; ++k) old_step.runChannel(k, &onChannel(ms, k).payload);
  old_step.finish(true);
  RobotStep s(v2copy, 2);
  s.setMemory(old_step.memoryH().data(), old_step.memoryC().data());
  const auto o1 = observation(c, 1, 1, 2);
  s.begin(o1.data(), StepKey{5, 1, 1});
  for (int k = 0; k < 3; ++k) s.runChannel(k, &onChannel(ms1, k).payload);
  EXPECT_EQ(team.finished[2][1].logits, s.finish(true).logits);
  // Between steps a newer version is installed at once; an older one is ignored; one for
  // another model is rejected and counted, and the robot keeps its weights.
  EXPECT_EQ(r.offerModel(makeModel(c, 7), 5), ChainProtocol::Offer::kInstalled);
  EXPECT_EQ(r.weightsVersion(), 5u);
  EXPECT_EQ(r.offerModel(makeModel(c, 8), 4), ChainProtocol::Offer::kNotNewer);
  ModelConfig other = c;
  other.hidden = 16;
  std::string why;
  EXPECT_EQ(r.offerModel(makeModel(other, 8), 6, &why), ChainProtocol::Offer::kMismatch);
  EXPECT_NE(why.find("weights version 6"), std::string::npos) << why;
  EXPECT_EQ(r.counters().weights_rejected, 1u);
  EXPECT_EQ(r.weightsVersion(), 5u);
  EXPECT_THROW(
      {
        team.observe(2, 1, 2, t(20));
        r.installModel(makeModel(c, 9), 7);
      },
      std::logic_error);
}

TEST(CoreChainProtocol, ALaterOfferReplacesAPendingOne) {
  const ModelConfig c = smallConfig(3);
  Team team(c);
  team.observe(2, 1, 0, t(0));
  EXPECT_EQ(team[2].offerModel(makeModel(c, 11), 2), ChainProtocol::Offer::kPending);
  EXPECT_EQ(team[2].offerModel(makeModel(c, 12), 3), ChainProtocol::Offer::kPending);
  Decisions d;
  team[2].expire(t(40), d);
  ASSERT_EQ(d.finished.size(), 1u);
  EXPECT_EQ(team[2].weightsVersion(), 3u);
  EXPECT_EQ(team[2].counters().weights_switches, 1u);
}

TEST(CoreChainProtocol, DroppedOutgoingMessagesAreNotSent) {
  const ModelConfig c = smallConfig(3);
  auto model = makeModel(c, 3);
  ChainProtocolOptions o = options(0, 3);
  o.drop_outgoing_prob = 1.0;
  ChainProtocol r(o);
  r.installModel(std::make_unique<ActorModel>(model->config(), model->params()), 0);
  Decisions d;
  const auto obs = observation(c, 1, 0, 0);
  r.observe(1, 0, obs.data(), t(0), d);
  EXPECT_TRUE(d.sends.empty());
  EXPECT_EQ(r.counters().messages_sent, 0u);
  // Robot 0 is first on ch1 and ch2 and waits only for ch0 (last there).
  EXPECT_EQ(d.runs.size(), 2u);
}

TEST(CoreChainProtocol, RejectsBadOptions) {
  ChainProtocolOptions o = options(3, 3);
  EXPECT_THROW(ChainProtocol{o}, std::invalid_argument);
  o = options(0, 3);
  o.peer_caller_ids.pop_back();
  EXPECT_THROW(ChainProtocol{o}, std::invalid_argument);
  ChainProtocol r(options(0, 3));
  const std::vector<float> obs(16, 0.f);
  Decisions d;
  EXPECT_THROW(r.observe(0, 0, obs.data(), t(0), d), std::logic_error);  // no weights yet
}

}  // namespace
}  // namespace fcmnet
