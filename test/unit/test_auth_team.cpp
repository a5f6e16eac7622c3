// Team authentication (fcmnet/core/team_auth.h) without ROS: tags of channel messages,
// observations and actions verify, and fail for any one-bit change of any field or of the tag and
// under another key; replays and steps outside the window are refused (ReplayGuard, stepWindow);
// the key file's errors (missing, wrong size, group/world access, a link, an existing file).
#include <dirent.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include "fcmnet/core/team_auth.h"
#include "test_util.h"

namespace fcmnet {
namespace {

ChainMessage realMessage() {
  ChainMessage m;
  m.episode = 0x0123456789abcdefULL;
  m.step = 41;
  m.channel = 2;
  m.sender = 1;
  m.receiver = 3;
  m.position = 2;
  for (int k = 0; k < 8; ++k) {
    m.payload.h.push_back(0.1f * k - 0.3f);
    m.payload.c.push_back(-0.7f * k + 2.0f);
  }
  m.caller_id = "/robot_1/policy";
  return m;
}

ChainMessage bitsMessage() {
  ChainMessage m = realMessage();
  m.payload.h.clear();
  m.payload.c.clear();
  m.payload.bits = {0xa5, 0x3c, 0x0f};
  return m;
}

/// Flips bit `b` of the n-byte object at `p`.
void flip(void* p, size_t b) {
  static_cast<uint8_t*>(p)[b / 8] ^= static_cast<uint8_t>(1u << (b % 8));
}

/// Every single-bit change of every field of a channel message, applied to a copy.
std::vector<std::pair<std::string, std::function<void(ChainMessage&)>>> oneBitChanges(
    const ChainMessage& m) {
  std::vector<std::pair<std::string, std::function<void(ChainMessage&)>>> out;
  for (size_t b = 0; b < 64; ++b)
    out.push_back(
        {"episode bit " + std::to_string(b), [b](ChainMessage& x) { flip(&x.episode, b); }});
  for (size_t b = 0; b < 32; ++b)
    out.push_back({"step bit " + std::to_string(b), [b](ChainMessage& x) { flip(&x.step, b); }});
  for (size_t b = 0; b < 8; ++b) {
    out.push_back(
        {"channel bit " + std::to_string(b), [b](ChainMessage& x) { flip(&x.channel, b); }});
    out.push_back(
        {"position bit " + std::to_string(b), [b](ChainMessage& x) { flip(&x.position, b); }});
  }
  for (size_t b = 0; b < 16; ++b) {
    out.push_back(
        {"sender bit " + std::to_string(b), [b](ChainMessage& x) { flip(&x.sender, b); }});
    out.push_back(
        {"receiver bit " + std::to_string(b), [b](ChainMessage& x) { flip(&x.receiver, b); }});
  }
  for (size_t k = 0; k < m.payload.h.size(); ++k)
    for (size_t b = 0; b < 32; ++b) {
      out.push_back({"h[" + std::to_string(k) + "] bit " + std::to_string(b),
                     [k, b](ChainMessage& x) { flip(&x.payload.h[k], b); }});
      out.push_back({"c[" + std::to_string(k) + "] bit " + std::to_string(b),
                     [k, b](ChainMessage& x) { flip(&x.payload.c[k], b); }});
    }
  for (size_t k = 0; k < m.payload.bits.size(); ++k)
    for (size_t b = 0; b < 8; ++b)
      out.push_back({"bits[" + std::to_string(k) + "] bit " + std::to_string(b),
                     [k, b](ChainMessage& x) { flip(&x.payload.bits[k], b); }});
  for (size_t b = 0; b < 8 * kAuthTagBytes; ++b)
    out.push_back(
        {"mac bit " + std::to_string(b), [b](ChainMessage& x) { flip(x.mac.data(), b); }});
  // Moving a value from one array to another, or dropping / adding one, changes the encoding too.
  if (!m.payload.h.empty())
    out.push_back(
        {"h and c swapped", [](ChainMessage& x) { std::swap(x.payload.h, x.payload.c); }});
  out.push_back({"a value moved from h to c", [](ChainMessage& x) {
                   if (x.payload.h.empty()) {
                     x.payload.c.push_back(0.f);  // bits message: a float where there was none
                   } else {
                     x.payload.c.insert(x.payload.c.begin(), x.payload.h.back());
                     x.payload.h.pop_back();
                     x.payload.c.pop_back();
                   }
                 }});
  out.push_back({"one float less", [](ChainMessage& x) {
                   if (!x.payload.h.empty())
                     x.payload.h.pop_back();
                   else
                     x.payload.bits.pop_back();
                 }});
  out.push_back({"one byte more", [](ChainMessage& x) { x.payload.bits.push_back(0); }});
  out.push_back({"mac truncated", [](ChainMessage& x) { x.mac.pop_back(); }});
  out.push_back({"mac empty", [](ChainMessage& x) { x.mac.clear(); }});
  return out;
}

TEST(TeamAuth, ValidTagsVerifyAndAnyOneBitChangeFails) {
  const TeamKey key = randomTeamKey();
  for (ChainMessage m : {realMessage(), bitsMessage()}) {
    tagChainMessage(key, m);
    ASSERT_EQ(m.mac.size(), kAuthTagBytes);
    EXPECT_TRUE(verifyChainMessage(key, m));
    // caller_id is the transport's, not the message's: not tagged.
    ChainMessage other_caller = m;
    other_caller.caller_id = "/somewhere/else";
    EXPECT_TRUE(verifyChainMessage(key, other_caller));
    int changes = 0;
    for (const auto& [what, change] : oneBitChanges(m)) {
      ChainMessage x = m;
      change(x);
      EXPECT_FALSE(verifyChainMessage(key, x)) << "accepted after a change of " << what;
      ++changes;
    }
    EXPECT_GT(changes, 300);
  }
}

TEST(TeamAuth, AnotherKeyFails) {
  const TeamKey key = randomTeamKey(), other = randomTeamKey();
  ChainMessage m = realMessage();
  tagChainMessage(key, m);
  EXPECT_FALSE(verifyChainMessage(other, m));
  EXPECT_FALSE(verifyChainMessage(TeamKey(), m));
  // One bit of the key.
  std::array<uint8_t, kTeamKeyBytes> b;
  std::memcpy(b.data(), key.data(), b.size());
  for (size_t bit = 0; bit < 8 * kTeamKeyBytes; bit += 37) {
    std::array<uint8_t, kTeamKeyBytes> c = b;
    flip(c.data(), bit);
    EXPECT_FALSE(verifyChainMessage(TeamKey(c), m)) << "key bit " << bit;
  }
  EXPECT_TRUE(verifyChainMessage(TeamKey(b), m));
}

TEST(TeamAuth, ObservationAndActionEncodingsBindEveryField) {
  const TeamKey key = randomTeamKey();
  const float data[4] = {0.5f, -1.25f, 3.0f, 0.0f};
  const auto obs = encodeObservation(1, "/", 7, 3, 2, 5, data, 4);
  const AuthTag t = authTag(key, obs);
  EXPECT_TRUE(authVerify(key, obs, t.data(), t.size()));
  EXPECT_FALSE(authVerify(key, obs, t.data(), t.size() - 1));
  EXPECT_FALSE(authVerify(key, obs, nullptr, 0));
  float d2[4];
  std::memcpy(d2, data, sizeof d2);
  flip(d2, 70);
  for (const auto& changed : {encodeObservation(1, "/", 6, 3, 2, 5, data, 4),
                              encodeObservation(1, "/", 7, 2, 2, 5, data, 4),
                              encodeObservation(1, "/", 7, 3, 3, 5, data, 4),
                              encodeObservation(1, "/", 7, 3, 2, 4, data, 4),
                              encodeObservation(1, "/", 7, 3, 2, 5, data, 3),
                              encodeObservation(1, "/", 7, 3, 2, 5, d2, 4)})
    EXPECT_FALSE(authVerify(key, changed, t.data(), t.size()));
  const auto act = encodeAction(1, "/", 7, 3, 2, 4, data, 4, 9);
  const AuthTag ta = authTag(key, act);
  EXPECT_TRUE(authVerify(key, act, ta.data(), ta.size()));
  for (const auto& changed :
       {encodeAction(1, "/", 8, 3, 2, 4, data, 4, 9), encodeAction(1, "/", 7, 4, 2, 4, data, 4, 9),
        encodeAction(1, "/", 7, 3, 1, 4, data, 4, 9), encodeAction(1, "/", 7, 3, 2, 3, data, 4, 9),
        encodeAction(1, "/", 7, 3, 2, 4, d2, 4, 9), encodeAction(1, "/", 7, 3, 2, 4, data, 4, 8)})
    EXPECT_FALSE(authVerify(key, changed, ta.data(), ta.size()));
  // Domain separation: an observation's tag is not an action's, even over the same bytes.
  AuthEncoder a("fcmnet/Action/1"), o("fcmnet/Observation/1");
  EXPECT_NE(a.data(), o.data());
}

TEST(TeamAuth, ReplayGuardAcceptsEachKeyOnceWithinTheStepWindow) {
  ReplayGuard g;
  EXPECT_TRUE(g.accept(1, 5, 10, 0));   // nothing known yet: anything goes once
  EXPECT_FALSE(g.accept(1, 5, 10, 0));  // replay
  EXPECT_TRUE(g.accept(1, 5, 10, 1));   // another channel
  EXPECT_TRUE(g.accept(2, 5, 10, 0));   // another sender
  g.advance(5, 10);
  EXPECT_FALSE(g.accept(1, 5, 10, 0));   // still remembered
  EXPECT_FALSE(g.accept(1, 5, 9, 3));    // before the current step
  EXPECT_FALSE(g.accept(1, 4, 100, 3));  // an earlier episode
  EXPECT_TRUE(g.accept(1, 5, 11, 0));
  EXPECT_TRUE(g.accept(1, 5, 10 + ChainProtocol::kMaxStepsAhead, 0));
  EXPECT_FALSE(g.accept(1, 5, 11 + ChainProtocol::kMaxStepsAhead, 0));  // too far ahead
  EXPECT_TRUE(g.accept(1, 6, 0, 0));                                    // the next episode's start
  EXPECT_FALSE(g.accept(1, 6, ChainProtocol::kMaxStepsAhead, 0));
  EXPECT_FALSE(g.accept(1, 7, 0, 0));
  g.advance(5, 11);
  EXPECT_FALSE(g.accept(1, 5, 11, 0));  // accepted before the advance: still a replay
  EXPECT_FALSE(g.accept(1, 5, 10, 1));  // now in the past
  g.advance(5, 9);                      // not newer: ignored
  EXPECT_FALSE(g.accept(1, 5, 10, 2));
  g.advance(6, 0);
  EXPECT_FALSE(g.accept(1, 6, 0, 0));
  EXPECT_EQ(g.remembered(), 1u);  // older steps forgotten
}

TEST(TeamAuth, StepWindow) {
  EXPECT_EQ(stepWindow(false, 0, 0, 9, 9, 2), StepWindow::kAhead);
  EXPECT_EQ(stepWindow(true, 3, 5, 3, 4, 2), StepWindow::kPast);
  EXPECT_EQ(stepWindow(true, 3, 5, 2, 50, 2), StepWindow::kPast);
  EXPECT_EQ(stepWindow(true, 3, 5, 3, 5, 2), StepWindow::kCurrent);
  EXPECT_EQ(stepWindow(true, 3, 5, 3, 7, 2), StepWindow::kAhead);
  EXPECT_EQ(stepWindow(true, 3, 5, 3, 8, 2), StepWindow::kTooFar);
  EXPECT_EQ(stepWindow(true, 3, 5, 4, 1, 2), StepWindow::kAhead);
  EXPECT_EQ(stepWindow(true, 3, 5, 4, 2, 2), StepWindow::kTooFar);
  EXPECT_EQ(stepWindow(true, 3, 5, 5, 0, 2), StepWindow::kTooFar);
}

class KeyFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        fcmnet::test::makeTempDir(std::string("team_auth_") +
                                  ::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string path(const char* f) const { return dir_ + "/" + f; }
  /// The message of the TeamAuthError that `f` throws ("" when it throws none).
  static std::string errorOf(const std::function<void()>& f) {
    try {
      f();
    } catch (const TeamAuthError& e) {
      return e.what();
    }
    return "";
  }
  std::string dir_;
};

TEST_F(KeyFileTest, MakeThenLoad) {
  const TeamKey made = makeTeamKey(path("key"));
  struct stat st;
  ASSERT_EQ(::stat(path("key").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0600u);
  EXPECT_EQ(st.st_size, static_cast<off_t>(kTeamKeyBytes));
  const TeamKey loaded = loadTeamKey(path("key"));
  EXPECT_EQ(std::memcmp(made.data(), loaded.data(), kTeamKeyBytes), 0);
  ChainMessage m = realMessage();
  tagChainMessage(made, m);
  EXPECT_TRUE(verifyChainMessage(loaded, m));
  // Never overwritten.
  const std::string e = errorOf([&] { makeTeamKey(path("key")); });
  EXPECT_NE(e.find(path("key")), std::string::npos) << e;
  EXPECT_NE(e.find("exists"), std::string::npos) << e;
  EXPECT_EQ(std::memcmp(loadTeamKey(path("key")).data(), made.data(), kTeamKeyBytes), 0);
  // Two keys differ.
  EXPECT_NE(std::memcmp(randomTeamKey().data(), made.data(), kTeamKeyBytes), 0);
}

// The launch files' default key: made once (mode 0600, its folder too), then read by every
// node; many processes starting at once all end up with the same key.
TEST_F(KeyFileTest, LoadOrMakeMakesOnceAndEveryoneReadsTheSameKey) {
  bool made = false;
  const TeamKey k = loadOrMakeTeamKey(path("made/key"), &made);
  EXPECT_TRUE(made);
  struct stat st;
  ASSERT_EQ(::stat(path("made/key").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0600u);
  const TeamKey again = loadOrMakeTeamKey(path("made/key"), &made);
  EXPECT_FALSE(made);
  EXPECT_EQ(std::memcmp(k.data(), again.data(), kTeamKeyBytes), 0);
  // Racing processes: each makes and links its own; one wins, all read the winner's.
  constexpr int kProcs = 6;
  int fds[kProcs][2];
  pid_t pids[kProcs];
  for (int i = 0; i < kProcs; ++i) {
    ASSERT_EQ(::pipe(fds[i]), 0);
    pids[i] = ::fork();
    ASSERT_GE(pids[i], 0);
    if (pids[i] == 0) {
      int code = 0;
      try {
        bool m = false;
        const TeamKey key = loadOrMakeTeamKey(path("auto"), &m);
        if (::write(fds[i][1], key.data(), kTeamKeyBytes) != static_cast<ssize_t>(kTeamKeyBytes))
          code = 2;
      } catch (...) {
        code = 1;
      }
      ::_exit(code);
    }
    ::close(fds[i][1]);
  }
  const TeamKey winner = loadOrMakeTeamKey(path("auto"));
  for (int i = 0; i < kProcs; ++i) {
    uint8_t got[kTeamKeyBytes];
    ASSERT_EQ(::read(fds[i][0], got, kTeamKeyBytes), static_cast<ssize_t>(kTeamKeyBytes));
    ::close(fds[i][0]);
    int status = 0;
    ASSERT_EQ(::waitpid(pids[i], &status, 0), pids[i]);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
    EXPECT_EQ(std::memcmp(got, winner.data(), kTeamKeyBytes), 0) << "process " << i;
  }
  // No temporary file left beside it.
  DIR* d = ::opendir(dir_.c_str());
  ASSERT_NE(d, nullptr);
  int leftovers = 0;
  while (const dirent* ent = ::readdir(d))
    if (std::strstr(ent->d_name, ".tmp.")) ++leftovers;
  ::closedir(d);
  EXPECT_EQ(leftovers, 0);
  const std::string e = errorOf([&] { loadOrMakeTeamKey(""); });
  EXPECT_NE(e.find("no path"), std::string::npos) << e;
}

TEST(TeamAuth, CriticStateAndObservationEncodingsDiffer) {
  const float data[3] = {1.0f, 2.0f, 3.0f};
  EXPECT_NE(encodeObservation(1, "/", 1, 2, 0, 3, data, 3),
            encodeCriticState(1, "/", 1, 2, 0, 3, data, 3));
}

TEST_F(KeyFileTest, Errors) {
  std::string e = errorOf([&] { loadTeamKey(path("missing")); });
  EXPECT_NE(e.find(path("missing")), std::string::npos) << e;
  EXPECT_NE(e.find("No such file"), std::string::npos) << e;
  EXPECT_NE(errorOf([&] { loadTeamKey(""); }), "");

  { std::ofstream(path("short"), std::ios::binary) << "0123456789"; }
  ::chmod(path("short").c_str(), 0600);
  e = errorOf([&] { loadTeamKey(path("short")); });
  EXPECT_NE(e.find(path("short")), std::string::npos) << e;
  EXPECT_NE(e.find("10 bytes"), std::string::npos) << e;

  makeTeamKey(path("open"));
  for (const mode_t mode : {0640, 0604, 0644, 0660, 0610, 0601}) {
    ::chmod(path("open").c_str(), mode);
    e = errorOf([&] { loadTeamKey(path("open")); });
    EXPECT_NE(e.find(path("open")), std::string::npos) << e;
    EXPECT_NE(e.find("group or others"), std::string::npos) << std::oct << mode << ": " << e;
  }
  ::chmod(path("open").c_str(), 0400);
  EXPECT_EQ(errorOf([&] { loadTeamKey(path("open")); }), "");  // owner read-only is fine

  ASSERT_EQ(::symlink(path("open").c_str(), path("link").c_str()), 0);
  e = errorOf([&] { loadTeamKey(path("link")); });
  EXPECT_NE(e.find("symbolic link"), std::string::npos) << e;

  ASSERT_EQ(::mkdir(path("dir").c_str(), 0700), 0);
  e = errorOf([&] { loadTeamKey(path("dir")); });
  EXPECT_NE(e.find("not a regular file"), std::string::npos) << e;
  e = errorOf([&] { makeTeamKey(path("nodir/key")); });
  EXPECT_NE(e.find(path("nodir/key")), std::string::npos) << e;
}

}  // namespace
}  // namespace fcmnet
