// Tags bound to a run (fcmnet/core/run_auth.h): the streamed tag is the tag of team_auth.h's
// canonical encoding of the same fields; a changed field, sequence number, run nonce or namespace,
// or another key, fails; a wrong-length tag fails; the replay rule of NewestSequence.
#include <gtest/gtest.h>

#include <vector>

#include "fcmnet/core/run_auth.h"
#include "fcmnet/core/team_auth.h"

using fcmnet::AuthEncoder;
using fcmnet::AuthTag;
using fcmnet::NewestSequence;
using fcmnet::RunIdentity;
using fcmnet::RunTagger;
using fcmnet::TeamKey;

namespace {

const std::vector<float> kFloats = {1.5f, -2.0f, 0.0f, 3.25f};
const std::vector<int32_t> kInts = {0, 4, -1};

AuthTag tagOf(const TeamKey& key, const RunIdentity& run, uint64_t seq,
              const std::vector<float>& f = kFloats, uint32_t v = 7) {
  RunTagger t(key, "test/Message/1", run, seq);
  t.u32(v).floats(f.data(), f.size()).i32s(kInts.data(), kInts.size()).text("worker");
  return t.finish();
}

bool verifies(const TeamKey& key, const RunIdentity& run, uint64_t seq, const AuthTag& tag,
              const std::vector<float>& f = kFloats, uint32_t v = 7) {
  RunTagger t(key, "test/Message/1", run, seq);
  t.u32(v).floats(f.data(), f.size()).i32s(kInts.data(), kInts.size()).text("worker");
  return t.verify(tag.data(), tag.size());
}

}  // namespace

TEST(RunAuth, StreamedTagIsTheTagOfTheCanonicalEncoding) {
  const TeamKey key = fcmnet::randomTeamKey();
  const RunIdentity run{0x1234567890abcdefULL, "/team_a"};
  AuthEncoder e("test/Message/1");
  e.u64(run.nonce);
  e.bytes(reinterpret_cast<const uint8_t*>(run.team_namespace.data()), run.team_namespace.size());
  e.u64(42).u32(7).floats(kFloats.data(), kFloats.size());
  e.u32(uint32_t(kInts.size()));
  for (int32_t x : kInts) e.u32(uint32_t(x));
  e.bytes(reinterpret_cast<const uint8_t*>("worker"), 6);
  EXPECT_EQ(tagOf(key, run, 42), fcmnet::authTag(key, e.data()));
}

TEST(RunAuth, BadTagAnotherKeyAndAChangedFieldFail) {
  const TeamKey key = fcmnet::randomTeamKey();
  const RunIdentity run = fcmnet::newRunIdentity("/team_a");
  const AuthTag tag = tagOf(key, run, 3);
  EXPECT_TRUE(verifies(key, run, 3, tag));
  AuthTag bad = tag;
  bad[5] ^= 0x01;
  EXPECT_FALSE(verifies(key, run, 3, bad));
  EXPECT_FALSE(verifies(fcmnet::randomTeamKey(), run, 3, tag));
  std::vector<float> f = kFloats;
  f[2] = -0.0f;  // another bit pattern of an equal value
  EXPECT_FALSE(verifies(key, run, 3, tag, f));
  EXPECT_FALSE(verifies(key, run, 3, tag, kFloats, 8));
  RunTagger t(key, "test/Message/1", run, 3);
  EXPECT_FALSE(t.verify(tag.data(), tag.size() - 1)) << "a short tag";
}

TEST(RunAuth, ATagOfAnotherRunSequenceOrNamespaceFails) {
  const TeamKey key = fcmnet::randomTeamKey();
  const RunIdentity run = fcmnet::newRunIdentity("/team_a");
  const RunIdentity other_run = fcmnet::newRunIdentity("/team_a");
  EXPECT_NE(run.nonce, other_run.nonce);
  EXPECT_NE(run.nonce, 0u);
  const AuthTag tag = tagOf(key, run, 3);
  EXPECT_FALSE(verifies(key, other_run, 3, tag)) << "wrong run";
  EXPECT_FALSE(verifies(key, RunIdentity{run.nonce, "/team_b"}, 3, tag)) << "another team";
  EXPECT_FALSE(verifies(key, run, 4, tag)) << "another sequence number";
}

TEST(RunAuth, NewestSequenceRefusesReplaysAndRestartsForANewRun) {
  NewestSequence s;
  EXPECT_TRUE(s.accept(5, 0));
  EXPECT_TRUE(s.accept(5, 1));
  EXPECT_FALSE(s.accept(5, 1)) << "a replay";
  EXPECT_FALSE(s.accept(5, 0)) << "an older one";
  EXPECT_TRUE(s.accept(5, 9));
  EXPECT_TRUE(s.accept(6, 0)) << "another run numbers afresh";
  EXPECT_EQ(s.runNonce(), 6u);
  EXPECT_FALSE(s.accept(6, 0));
}
