// The run identity in the robots' tags (fcmnet/core/team_auth.h, version 2 encodings) and the
// robots' rule for the world's run announcements (fcmnet/core/run_follow.h): a tag names its run
// and its team, so one recorded in another run or team does not verify; an announcement is
// adopted only when validly tagged, of this team, and newer than the run followed.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "fcmnet/core/run_follow.h"
#include "fcmnet/core/team_auth.h"

namespace fcmnet {
namespace {

ChainMessage message(uint64_t run_nonce) {
  ChainMessage m;
  m.episode = 4;
  m.step = 2;
  m.channel = 1;
  m.sender = 0;
  m.receiver = 2;
  m.position = 1;
  m.payload.h = {0.5f, -0.25f};
  m.payload.c = {1.0f, 2.0f};
  m.run_nonce = run_nonce;
  return m;
}

std::string prefix(const std::vector<uint8_t>& e, size_t n) {
  return std::string(e.begin() + 4, e.begin() + 4 + static_cast<long>(n));
}

TEST(AuthRunIdentity, AChannelMessageTagNamesItsRunAndTeam) {
  const TeamKey key = randomTeamKey();
  ChainMessage m = message(0x1234);
  tagChainMessage(key, m, "/team/");
  EXPECT_TRUE(verifyChainMessage(key, m, "/team/"));
  // Recorded in run 0x1234, sent as a message of another run: the tag breaks.
  ChainMessage other_run = m;
  other_run.run_nonce = 0x1235;
  EXPECT_FALSE(verifyChainMessage(key, other_run, "/team/"));
  // Another team under the same key: its namespace is in the tag.
  EXPECT_FALSE(verifyChainMessage(key, m, "/"));
  EXPECT_FALSE(verifyChainMessage(key, m, "/team2/"));
  // The encoding's domain is version 2, then the nonce's bytes (little-endian) follow it.
  const std::vector<uint8_t> e = encodeChainMessage(m, "/team/");
  const std::string domain = "fcmnet/ChannelMessage/2";
  ASSERT_GT(e.size(), 4 + domain.size() + 8);
  EXPECT_EQ(prefix(e, domain.size()), domain);
  EXPECT_EQ(e[4 + domain.size()], 0x34);
  EXPECT_EQ(e[4 + domain.size() + 1], 0x12);
}

TEST(AuthRunIdentity, ObservationActionAndCriticStateEncodingsNameTheRun) {
  const float d[3] = {1, 2, 3};
  const auto obs = encodeObservation(7, "/", 1, 2, 0, 3, d, 3);
  EXPECT_NE(obs, encodeObservation(8, "/", 1, 2, 0, 3, d, 3));
  EXPECT_NE(obs, encodeObservation(7, "/t/", 1, 2, 0, 3, d, 3));
  EXPECT_EQ(prefix(obs, 20), "fcmnet/Observation/2");
  const auto st = encodeCriticState(7, "/", 1, 2, 0, 3, d, 3);
  EXPECT_NE(st, encodeCriticState(8, "/", 1, 2, 0, 3, d, 3));
  EXPECT_NE(st, encodeCriticState(7, "/t/", 1, 2, 0, 3, d, 3));
  EXPECT_EQ(prefix(st, 20), "fcmnet/CriticState/2");
  const auto act = encodeAction(7, "/", 1, 2, 0, 3, d, 3, 9);
  EXPECT_NE(act, encodeAction(8, "/", 1, 2, 0, 3, d, 3, 9));
  EXPECT_NE(act, encodeAction(7, "/t/", 1, 2, 0, 3, d, 3, 9));
  EXPECT_EQ(prefix(act, 15), "fcmnet/Action/2");
}

TEST(AuthRunIdentity, ANewerAnnouncementIsAdoptedAnOlderOneRefused) {
  const TeamKey key = randomTeamKey();
  RunFollower f("/team/");
  EXPECT_FALSE(f.run().known());
  const RunIdentity first = newRunIdentity("/team/"), second = newRunIdentity("/team/");
  const AnnouncedRun a1 = makeRunAnnouncement(key, first, 1000);
  const AnnouncedRun a2 = makeRunAnnouncement(key, second, 2000);
  using V = RunFollower::Verdict;
  EXPECT_EQ(f.offer(&key, a1), V::kAdopted);
  EXPECT_EQ(f.run(), first);
  EXPECT_EQ(f.offer(&key, a1), V::kRepeat);  // latched again: nothing changes, nothing counted
  EXPECT_EQ(f.refused(), 0u);
  // A restarted world: newer, adopted.
  EXPECT_EQ(f.offer(&key, a2), V::kAdopted);
  EXPECT_EQ(f.run(), second);
  // The earlier run's announcement replayed: validly tagged, but older: refused and counted.
  EXPECT_EQ(f.offer(&key, a1), V::kOlder);
  EXPECT_EQ(f.run(), second);
  // ... and its start cannot be moved forward: the start is in the tag.
  AnnouncedRun bumped = a1;
  bumped.started_ns = 3000;
  EXPECT_EQ(f.offer(&key, bumped), V::kUnauthenticated);
  // Forged (another key), untagged, another team, no key at all.
  EXPECT_EQ(f.offer(&key, makeRunAnnouncement(randomTeamKey(), newRunIdentity("/team/"), 4000)),
            V::kUnauthenticated);
  AnnouncedRun untagged = makeRunAnnouncement(key, newRunIdentity("/team/"), 5000);
  untagged.mac.clear();
  EXPECT_EQ(f.offer(&key, untagged), V::kUnauthenticated);
  EXPECT_EQ(f.offer(&key, makeRunAnnouncement(key, newRunIdentity("/other/"), 6000)),
            V::kOtherTeam);
  EXPECT_EQ(f.offer(nullptr, makeRunAnnouncement(key, newRunIdentity("/team/"), 7000)),
            V::kUnauthenticated);
  EXPECT_EQ(f.run(), second);
  EXPECT_EQ(f.adopted(), 2u);
  EXPECT_EQ(f.refused(), 6u);
  // The world's own object in this process (team_node) needs no tag; the other rules hold.
  EXPECT_EQ(f.offer(&key, untagged, true), V::kAdopted);
  EXPECT_EQ(f.offer(&key, a2, true), V::kOlder);
}

}  // namespace
}  // namespace fcmnet
