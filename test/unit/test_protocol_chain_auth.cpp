// The chain protocol with a team key (fcmnet/core/team_auth.h) and a fake clock: tagged messages
// are used, untagged, forged and replayed ones refused, a transport's verified tags and drops
// counted, require_auth false, and peers in one process (team_node) under a namespace.
#include "chain_test_util.h"

namespace fcmnet::chain_test {
namespace {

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
  struct Bad {
    const char* what;
    int channel;  ///< the genuine message it starts from
    std::function<void(ChainMessage&)> change;
    ChainCheck::Verdict verdict;
    const char* why;  ///< in the check's reason ("": not looked at)
  };
  const std::vector<Bad> bad = {
      {"untagged", 0, [](ChainMessage& m) { m.mac.clear(); }, ChainCheck::kUnauthenticated,
       "no authentication tag"},
      // From the right node and chain slot, well-formed, but the payload changed after tagging.
      {"changed after tagging", 0, [](ChainMessage& m) { m.payload.h[0] = -m.payload.h[0]; },
       ChainCheck::kUnauthenticated, "invalid authentication tag"},
      // Tagged with another key (another team, or a robot with a stale key file).
      {"another key", 1, [](ChainMessage& m) { tagChainMessage(randomTeamKey(), m); },
       ChainCheck::kUnauthenticated, ""},
      // A tag copied from another message.
      {"a copied tag", 2, [&](ChainMessage& m) { m.mac = onChannel(ms, 1).mac; },
       ChainCheck::kUnauthenticated, ""},
      // Spoofed is checked before the tag; malformed before both.
      {"spoofed", 0, [](ChainMessage& m) { m.caller_id = "/intruder"; }, ChainCheck::kSpoofed, ""},
      {"malformed and untagged", 0,
       [](ChainMessage& m) {
         m.mac.clear();
         m.payload.h.pop_back();
       },
       ChainCheck::kMalformed, ""},
  };
  for (const Bad& b : bad) {
    ChainMessage m = onChannel(ms, b.channel);
    b.change(m);
    const ChainCheck c = team.deliver(m);
    EXPECT_EQ(c.verdict, b.verdict) << b.what;
    if (*b.why) {
      EXPECT_NE(c.why.find(b.why), std::string::npos) << b.what << ": " << c.why;
    }
  }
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

}  // namespace
}  // namespace fcmnet::chain_test
