// Team authentication of observations, critic states and actions (fcmnet/bridge/message_auth.h),
// the world's acceptance rule for actions, the key parameters, and the hand-off shares of the
// policy node's gates (handoff.h). No master needed.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/handoff.h"
#include "fcmnet/bridge/message_auth.h"
#include "fcmnet/bridge/own_messages.h"
#include "test_util.h"

using fcmnet::TeamKey;
using fcmnet::bridge::ActionVerdict;
using fcmnet::bridge::checkWorldAction;
using fcmnet::bridge::HandoffShares;
using fcmnet::bridge::ParamReader;
using fcmnet::bridge::TeamAuthOptions;

namespace {

fcmnet::Observation observation() {
  fcmnet::Observation o;
  o.episode = 7;
  o.step = 3;
  o.robot = 1;
  o.robots = 3;
  o.data = {0.1f, -0.2f, 0.3f, 0.4f, 0.5f, 0.6f, -0.7f, 0.8f};
  return o;
}

fcmnet::Action action(int robot = 1) {
  fcmnet::Action a;
  a.episode = 7;
  a.step = 3;
  a.robot = static_cast<uint16_t>(robot);
  a.action = 2;
  a.logits = {0.5f, -1.0f, 2.0f, 0.0f, 0.25f};
  a.weights_version = 4;
  return a;
}

TeamAuthOptions keyed(bool require_auth = true) {
  TeamAuthOptions a;
  a.team_key = std::make_shared<const TeamKey>(fcmnet::randomTeamKey());
  a.team_key_file = "(test)";
  a.require_auth = require_auth;
  return a;
}

}  // namespace

TEST(MessageAuth, ObservationTagsBindEveryField) {
  const TeamKey key = fcmnet::randomTeamKey();
  fcmnet::Observation o = observation();
  fcmnet::bridge::tagObservation(key, o);
  ASSERT_EQ(o.mac.size(), fcmnet::kAuthTagBytes);
  EXPECT_TRUE(fcmnet::bridge::verifyObservation(key, o));
  EXPECT_FALSE(fcmnet::bridge::verifyObservation(fcmnet::randomTeamKey(), o));
  auto changed = [&](auto&& change) {
    fcmnet::Observation c = o;
    change(c);
    return !fcmnet::bridge::verifyObservation(key, c);
  };
  EXPECT_TRUE(changed([](fcmnet::Observation& c) { c.episode += 1; }));
  EXPECT_TRUE(changed([](fcmnet::Observation& c) { c.step -= 1; }));  // a replay moved in time
  EXPECT_TRUE(changed([](fcmnet::Observation& c) { c.robot = 2; }));  // another robot's
  EXPECT_TRUE(changed([](fcmnet::Observation& c) { c.robots = 4; }));
  EXPECT_TRUE(changed([](fcmnet::Observation& c) { c.data[5] = 0.61f; }));
  EXPECT_TRUE(changed([](fcmnet::Observation& c) { c.data.pop_back(); }));
  EXPECT_TRUE(changed([](fcmnet::Observation& c) { c.mac[31] ^= 1; }));
  EXPECT_TRUE(changed([](fcmnet::Observation& c) { c.mac.clear(); }));
  // The header is not covered: nothing decides on it.
  EXPECT_FALSE(changed([](fcmnet::Observation& c) { c.header.frame_id = "elsewhere"; }));
}

TEST(MessageAuth, ATagOfOneKindIsNotValidForAnother) {
  const TeamKey key = fcmnet::randomTeamKey();
  fcmnet::Observation o = observation();
  fcmnet::bridge::tagObservation(key, o);
  fcmnet::CriticState s;  // the same fields and data as the observation
  s.episode = o.episode;
  s.step = o.step;
  s.robot = o.robot;
  s.robots = o.robots;
  s.data = o.data;
  s.mac = o.mac;
  EXPECT_FALSE(fcmnet::bridge::verifyCriticState(key, s));
  fcmnet::bridge::tagCriticState(key, s);
  EXPECT_TRUE(fcmnet::bridge::verifyCriticState(key, s));
  EXPECT_NE(s.mac, o.mac);
  fcmnet::Action a = action();
  fcmnet::bridge::tagAction(key, a);
  EXPECT_TRUE(fcmnet::bridge::verifyAction(key, a));
  fcmnet::Action b = a;
  b.action = 3;
  EXPECT_FALSE(fcmnet::bridge::verifyAction(key, b));
  b = a;
  b.weights_version = 5;
  EXPECT_FALSE(fcmnet::bridge::verifyAction(key, b));
  b = a;
  b.logits[0] = 0.0f;
  EXPECT_FALSE(fcmnet::bridge::verifyAction(key, b));
}

TEST(MessageAuth, WorldAcceptsARobotsActionOnlyWithItsTagForTheStepItWaitsFor) {
  const TeamAuthOptions auth = keyed();
  fcmnet::Action a = action(1);
  fcmnet::bridge::tagAction(*auth.team_key, a);
  EXPECT_EQ(checkWorldAction(a, 1, 7, 3, false, auth), ActionVerdict::kAccepted);
  // The first one counts: a copy of it (a replay within the step) is a repeat.
  EXPECT_EQ(checkWorldAction(a, 1, 7, 3, true, auth), ActionVerdict::kRepeat);
  // A replay in a later step, or a valid action of an earlier one.
  EXPECT_EQ(checkWorldAction(a, 1, 7, 4, false, auth), ActionVerdict::kOtherStep);
  EXPECT_EQ(checkWorldAction(a, 1, 8, 3, false, auth), ActionVerdict::kOtherStep);
  // On another robot's topic: its index is wrong; rewritten for that robot, its tag is.
  EXPECT_EQ(checkWorldAction(a, 2, 7, 3, false, auth), ActionVerdict::kMalformed);
  fcmnet::Action moved = a;
  moved.robot = 2;
  EXPECT_EQ(checkWorldAction(moved, 2, 7, 3, false, auth), ActionVerdict::kUnauthenticated);
  // An injector without the key: untagged, a tag of its own key, a changed action.
  fcmnet::Action untagged = action(1);
  EXPECT_EQ(checkWorldAction(untagged, 1, 7, 3, false, auth), ActionVerdict::kUnauthenticated);
  fcmnet::Action other = action(1);
  fcmnet::bridge::tagAction(fcmnet::randomTeamKey(), other);
  EXPECT_EQ(checkWorldAction(other, 1, 7, 3, false, auth), ActionVerdict::kUnauthenticated);
  fcmnet::Action steered = a;
  steered.action = 4;
  EXPECT_EQ(checkWorldAction(steered, 1, 7, 3, false, auth), ActionVerdict::kUnauthenticated);
  fcmnet::Action bad = a;
  bad.action = 5;
  EXPECT_EQ(checkWorldAction(bad, 1, 7, 3, false, auth), ActionVerdict::kMalformed);
  // require_auth false: untagged ones pass, a bad tag still fails.
  const TeamAuthOptions lax = [&] {
    TeamAuthOptions l = auth;
    l.require_auth = false;
    return l;
  }();
  EXPECT_EQ(checkWorldAction(untagged, 1, 7, 3, false, lax), ActionVerdict::kAccepted);
  EXPECT_EQ(checkWorldAction(other, 1, 7, 3, false, lax), ActionVerdict::kUnauthenticated);
  // Without a key, nothing is checked.
  EXPECT_EQ(checkWorldAction(other, 1, 7, 3, false, TeamAuthOptions{}), ActionVerdict::kAccepted);
}

TEST(MessageAuth, AnActionOfAnotherSizeIsMalformedBeforeItsTagIsComputed) {
  // Size before cost (docs/security.md): logits that no robot sends are malformed whatever the
  // tag (a valid tag of the oversized message included), so the world never computes a tag
  // over them; a scripted robot's action (no logits) is still well-formed.
  const TeamAuthOptions auth = keyed();
  fcmnet::Action big = action(1);
  big.logits.assign(1 << 20, 0.0f);
  fcmnet::bridge::tagAction(*auth.team_key, big);
  EXPECT_FALSE(fcmnet::bridge::actionSized(big));
  EXPECT_EQ(checkWorldAction(big, 1, 7, 3, false, auth), ActionVerdict::kMalformed);
  EXPECT_FALSE(fcmnet::bridge::verifyAction(*auth.team_key, big));
  EXPECT_FALSE(fcmnet::bridge::authenticAction(auth, big));
  EXPECT_FALSE(fcmnet::bridge::actionOffer(big).sized);
  fcmnet::Action six = action(1);
  six.logits.push_back(1.0f);
  fcmnet::bridge::tagAction(*auth.team_key, six);
  EXPECT_EQ(checkWorldAction(six, 1, 7, 3, false, auth), ActionVerdict::kMalformed);
  fcmnet::Action scripted = action(1);
  scripted.logits.clear();
  fcmnet::bridge::tagAction(*auth.team_key, scripted);
  EXPECT_EQ(checkWorldAction(scripted, 1, 7, 3, false, auth), ActionVerdict::kAccepted);
  // Without a key, or with require_auth false, an oversized action is malformed all the same.
  EXPECT_EQ(checkWorldAction(big, 1, 7, 3, false, TeamAuthOptions{}), ActionVerdict::kMalformed);
}

TEST(MessageAuth, AReceivedChannelMessageIsCopiedOnlyUpToTheBound) {
  // chainFromChannelMessage copies at most kMaxReceivedPayload + 1 elements of each array: the
  // copy is still of the wrong size for every model, so the message stays malformed.
  const size_t bound = fcmnet::bridge::kMaxReceivedPayload;
  fcmnet::ChannelMessage m;
  m.sender = 0;
  m.receiver = 1;
  m.h.assign(4 * bound, 0.5f);
  m.c.assign(bound, 0.25f);
  m.mac.assign(2 * bound, 1);
  const fcmnet::ChainMessage c = fcmnet::bridge::chainFromChannelMessage(m, "/robot_0/policy");
  EXPECT_EQ(c.payload.h.size(), bound + 1);
  EXPECT_EQ(c.payload.c.size(), bound);  // within the bound: all of it
  EXPECT_EQ(c.mac.size(), bound + 1);
  EXPECT_FALSE(fcmnet::bridge::validateChannelMessage(m, 3, 8, 0, 1).empty());
  fcmnet::Observation o = observation();
  o.data.assign(bound + 1, 0.0f);
  EXPECT_FALSE(fcmnet::bridge::verifyObservation(fcmnet::randomTeamKey(), o));
}

TEST(MessageAuth, AnOwnActionSkipsOnlyTheTagCheck) {
  // team_node: an action object this process published itself (own_messages.h) needs no tag;
  // every other rule applies as to any action.
  const TeamAuthOptions auth = keyed();
  const fcmnet::Action untagged = action(1);
  EXPECT_EQ(checkWorldAction(untagged, 1, 7, 3, false, auth, true), ActionVerdict::kAccepted);
  EXPECT_EQ(checkWorldAction(untagged, 1, 7, 3, false, auth, false),
            ActionVerdict::kUnauthenticated);
  EXPECT_EQ(checkWorldAction(untagged, 1, 7, 3, true, auth, true), ActionVerdict::kRepeat);
  EXPECT_EQ(checkWorldAction(untagged, 1, 7, 4, false, auth, true), ActionVerdict::kOtherStep);
  EXPECT_EQ(checkWorldAction(untagged, 2, 7, 3, false, auth, true), ActionVerdict::kMalformed);
  fcmnet::Action bad = untagged;
  bad.action = 5;
  EXPECT_EQ(checkWorldAction(bad, 1, 7, 3, false, auth, true), ActionVerdict::kMalformed);
  // Observations likewise.
  EXPECT_TRUE(fcmnet::bridge::authenticObservation(auth, observation(), true));
  EXPECT_FALSE(fcmnet::bridge::authenticObservation(auth, observation(), false));
}

TEST(OwnMessages, AMessageMadeOwnIsOwnWhileItLivesACopyIsNot) {
  using fcmnet::bridge::isOwn;
  using fcmnet::bridge::makeOwn;
  using fcmnet::bridge::ownMessages;
  const size_t before = ownMessages().size();
  const fcmnet::Action::ConstPtr plain = boost::make_shared<fcmnet::Action>(action(1));
  EXPECT_FALSE(isOwn(plain));
  auto a = makeOwn<fcmnet::Action>();
  *a = action(1);
  fcmnet::Action::ConstPtr as_received = a;  // what the intra-process link hands over
  EXPECT_TRUE(isOwn(as_received));
  EXPECT_EQ(ownMessages().size(), before + 1);
  // The same content deserialized from TCPROS is a fresh object: checked as any other.
  const fcmnet::Action::ConstPtr copy = boost::make_shared<fcmnet::Action>(*a);
  EXPECT_FALSE(isOwn(copy));
  // Another message type is not own at a registered address (the registry keys on the type).
  {
    const auto obs_alias = boost::shared_ptr<const fcmnet::Observation>(
        as_received, reinterpret_cast<const fcmnet::Observation*>(as_received.get()));
    EXPECT_FALSE(isOwn(obs_alias));
  }
  // Registered while any reference lives: the publisher letting go changes nothing.
  a.reset();
  EXPECT_TRUE(isOwn(as_received));
  // Unregistered when the last reference goes, before the memory is freed.
  const void* address = as_received.get();
  as_received.reset();
  EXPECT_EQ(ownMessages().size(), before);
  // A message that later takes that address (made by anyone, e.g. a deserialized one) is not own.
  std::vector<fcmnet::Action::ConstPtr> fresh;
  for (int k = 0; k < 64; ++k) {
    fresh.push_back(boost::make_shared<fcmnet::Action>());
    if (fresh.back().get() == address) {
      EXPECT_FALSE(isOwn(fresh.back()));
    }
  }
}

TEST(MessageAuth, AuthenticObservationFollowsRequireAuth) {
  TeamAuthOptions auth = keyed();
  fcmnet::Observation o = observation();
  EXPECT_FALSE(fcmnet::bridge::authenticObservation(auth, o));
  EXPECT_TRUE(fcmnet::bridge::authenticObservation(TeamAuthOptions{}, o));
  fcmnet::bridge::tagObservation(*auth.team_key, o);
  EXPECT_TRUE(fcmnet::bridge::authenticObservation(auth, o));
  o.data[0] = 9.0f;
  EXPECT_FALSE(fcmnet::bridge::authenticObservation(auth, o));
  auth.require_auth = false;
  EXPECT_FALSE(fcmnet::bridge::authenticObservation(auth, o));  // tagged: must verify
  o.mac.clear();
  EXPECT_TRUE(fcmnet::bridge::authenticObservation(auth, o));
}

TEST(MessageAuth, KeyParametersMakeTheDefaultKeyOnlyWhenAsked) {
  const std::string dir = fcmnet::test::makeTempDir("msgauth"), key = dir + "/sub/team.key";
  XmlRpc::XmlRpcValue v;
  v["team_key_file"] = key;
  {
    ParamReader p(v, "/world");  // a missing key given by the user is an error
    EXPECT_THROW(TeamAuthOptions::fromParams(p), std::invalid_argument);
  }
  v["make_team_key"] = true;
  TeamAuthOptions made;
  {
    ParamReader p(v, "/world");
    made = TeamAuthOptions::fromParams(p);
  }
  ASSERT_NE(made.team_key, nullptr);
  EXPECT_TRUE(made.require_auth);
  struct stat st;
  ASSERT_EQ(::stat(key.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  {
    ParamReader p(v, "/robot_0/policy");  // the next node reads the same key
    const TeamAuthOptions again = TeamAuthOptions::fromParams(p);
    fcmnet::Action a = action();
    fcmnet::bridge::tagAction(*made.team_key, a);
    EXPECT_TRUE(fcmnet::bridge::verifyAction(*again.team_key, a));
  }
  XmlRpc::XmlRpcValue w;
  w["make_team_key"] = true;  // nothing to make
  ParamReader p(w, "/world");
  try {
    TeamAuthOptions::fromParams(p);
    ADD_FAILURE() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("/world/make_team_key = true is invalid"),
              std::string::npos)
        << e.what();
  }
  std::filesystem::remove_all(dir);
}

TEST(Handoff, ASenderFillsOnlyItsOwnShare) {
  HandoffShares shares(3, /*max_senders=*/2);
  shares.reserve("/robot_0/policy");
  std::string k;
  // A flood from one caller id fills its share and no more.
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(shares.take("/flooder", &k));
  EXPECT_FALSE(shares.take("/flooder", &k));
  EXPECT_EQ(shares.outstanding("/flooder"), 3u);
  // The peer still has its own.
  std::string peer_key;
  EXPECT_TRUE(shares.take("/robot_0/policy", &peer_key));
  EXPECT_EQ(peer_key, "/robot_0/policy");
  // Past max_senders distinct strangers, the others share one share; the peer keeps its own.
  EXPECT_TRUE(shares.take("/b", &k));
  std::string shared;
  EXPECT_TRUE(shares.take("/c", &shared));
  EXPECT_NE(shared, "/c");
  EXPECT_TRUE(shares.take("/d", &k));
  EXPECT_EQ(k, shared);
  EXPECT_TRUE(shares.take("/e", &k));
  EXPECT_FALSE(shares.take("/f", &k));
  EXPECT_TRUE(shares.take("/robot_0/policy", &peer_key));
  EXPECT_TRUE(shares.take("/robot_0/policy", &peer_key));
  EXPECT_FALSE(shares.take("/robot_0/policy", &peer_key));
  // Given back, a unit can be taken again.
  shares.give("/robot_0/policy");
  EXPECT_TRUE(shares.take("/robot_0/policy", &peer_key));
  shares.give("/flooder");
  EXPECT_TRUE(shares.take("/flooder", &k));
}
