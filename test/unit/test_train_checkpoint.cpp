// Checkpoint container: round trip, every truncation and bit flip rejected, missing blobs named,
// keep-last-K with a `latest` pointer and fallback to the previous checkpoint.
#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "fcmnet/core/io.h"
#include "fcmnet/train/checkpoint.h"
#include "test_util.h"

using fcmnet::train::Checkpoint;
using fcmnet::train::CheckpointDir;
using fcmnet::train::CheckpointError;

namespace {
Checkpoint sample(int64_t update) {
  Checkpoint c;
  std::string weights(1000, '\0');
  for (size_t i = 0; i < weights.size(); ++i) weights[i] = char(i * 31 + update);
  c.put("weights", weights);
  c.put("options.yaml", "ppo:\n  epochs: 8\n");
  c.put("empty", "");
  c.putInt("update", update);
  c.putReal("wall_time_s", 12.5);
  return c;
}

/// The pid of no running process: a child that has exited and been reaped.
pid_t deadPid() {
  const pid_t p = ::fork();
  if (p == 0) ::_exit(0);
  ::waitpid(p, nullptr, 0);
  return p;
}

bool exists(const std::string& path) {
  return std::filesystem::exists(path);
}
}  // namespace

TEST(Checkpoint, RoundTrip) {
  const std::string dir = fcmnet::test::makeTempDir("ckpt_rt");
  const Checkpoint c = sample(7);
  c.save(dir + "/c.bin");
  const Checkpoint back = Checkpoint::load(dir + "/c.bin");
  EXPECT_EQ(back.names(), c.names());
  EXPECT_EQ(back.get("weights"), c.get("weights"));
  EXPECT_EQ(back.get("options.yaml"), "ppo:\n  epochs: 8\n");
  EXPECT_EQ(back.get("empty"), "");
  EXPECT_EQ(back.getInt("update"), 7);
  EXPECT_EQ(back.getReal("wall_time_s"), 12.5);
  std::filesystem::remove_all(dir);
}

TEST(Checkpoint, MissingBlobIsNamed) {
  const Checkpoint c = sample(1);
  try {
    c.get("adam_actor");
    FAIL();
  } catch (const CheckpointError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("adam_actor"), std::string::npos) << m;
    EXPECT_NE(m.find("weights"), std::string::npos) << m;  // lists what is there
  }
  EXPECT_THROW(c.getInt("weights"), CheckpointError);  // wrong size for an integer
}

TEST(Checkpoint, EveryTruncationIsRejected) {
  const std::string bytes = sample(3).serialize();
  for (size_t len = 0; len < bytes.size(); ++len) {
    try {
      Checkpoint::parse(bytes.substr(0, len), "t.bin");
      ADD_FAILURE() << "accepted a prefix of " << len << " bytes";
    } catch (const CheckpointError& e) {
      if (len >= 24) {
        EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
      }
    }
  }
  EXPECT_THROW(Checkpoint::parse(bytes + "x", "t.bin"), CheckpointError);
}

TEST(Checkpoint, EveryBitFlipIsRejected) {
  const std::string bytes = sample(3).serialize();
  ASSERT_NO_THROW(Checkpoint::parse(bytes, "ok"));
  for (size_t i = 0; i < bytes.size(); ++i) {
    for (int bit : {0, 5}) {
      std::string bad = bytes;
      bad[i] = char(bad[i] ^ (1 << bit));
      EXPECT_THROW(Checkpoint::parse(bad, "t.bin"), CheckpointError) << "byte " << i;
    }
  }
  // A flip in a blob's data is reported as corruption.
  std::string bad = bytes;
  bad[bad.size() / 2] ^= 1;
  try {
    Checkpoint::parse(bad, "t.bin");
  } catch (const CheckpointError& e) {
    EXPECT_NE(std::string(e.what()).find("CRC"), std::string::npos) << e.what();
  }
  EXPECT_THROW(Checkpoint::load("/nonexistent/dir/c.bin"), CheckpointError);
}

TEST(CheckpointDir, KeepsLastKAndWritesLatest) {
  const std::string dir = fcmnet::test::makeTempDir("ckpt_keep");
  CheckpointDir cd(dir, 3);
  for (int u = 1; u <= 5; ++u) cd.save(sample(u), u * 10);
  EXPECT_EQ(cd.list(), (std::vector<int64_t>{30, 40, 50}));
  EXPECT_EQ(fcmnet::readFile(dir + "/latest"), "ckpt_000050.bin\n");
  std::vector<std::string> warnings;
  auto l = cd.loadLatest(&warnings);
  ASSERT_TRUE(l.has_value());
  EXPECT_EQ(l->update, 50);
  EXPECT_EQ(l->ckpt.getInt("update"), 5);
  EXPECT_TRUE(warnings.empty());
  std::filesystem::remove_all(dir);
}

TEST(CheckpointDir, CorruptedNewestFallsBackToPrevious) {
  const std::string dir = fcmnet::test::makeTempDir("ckpt_fallback");
  CheckpointDir cd(dir, 3);
  cd.save(sample(1), 1);
  cd.save(sample(2), 2);
  // Flip one byte of the newest.
  const std::string path = dir + "/" + CheckpointDir::fileName(2);
  std::string bytes = fcmnet::readFile(path);
  bytes[bytes.size() / 3] ^= 0x10;
  fcmnet::writeFileAtomic(path, bytes);
  std::vector<std::string> warnings;
  auto l = cd.loadLatest(&warnings);
  ASSERT_TRUE(l.has_value());
  EXPECT_EQ(l->update, 1);
  EXPECT_EQ(l->ckpt.getInt("update"), 1);
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("ckpt_000002.bin"), std::string::npos) << warnings[0];
  // Truncated newest: same.
  fcmnet::writeFileAtomic(path, bytes.substr(0, 40));
  l = cd.loadLatest();
  ASSERT_TRUE(l.has_value());
  EXPECT_EQ(l->update, 1);
  // No pointer at all (crash before it was written): the newest valid file is found by scanning.
  cd.save(sample(3), 3);
  std::filesystem::remove(dir + "/latest");
  l = cd.loadLatest();
  ASSERT_TRUE(l.has_value());
  EXPECT_EQ(l->update, 3);
  // A garbage pointer: warned about, scan still works.
  fcmnet::writeFileAtomic(dir + "/latest", std::string("\x01\x02zz"));
  warnings.clear();
  l = cd.loadLatest(&warnings);
  ASSERT_TRUE(l.has_value());
  EXPECT_EQ(l->update, 3);
  EXPECT_FALSE(warnings.empty());
  std::filesystem::remove_all(dir);
}

TEST(CheckpointDir, EmptyDirHasNothing) {
  const std::string dir = fcmnet::test::makeTempDir("ckpt_empty");
  CheckpointDir cd(dir, 2);
  EXPECT_FALSE(cd.loadLatest().has_value());
  std::filesystem::remove_all(dir);
}

// A kill during a save leaves the checkpoint (or `latest`) under writeFileAtomic's temporary name
// `<name>.tmp.<pid>`. Opening the directory removes those of dead writers and keeps those of a
// live one; none of them, nor a name that only looks like a checkpoint, is ever listed or loaded.
TEST(CheckpointDir, StaleTemporariesAreRemovedAndNeverLoaded) {
  const std::string dir = fcmnet::test::makeTempDir("ckpt_stale");
  const std::string dead = std::to_string(deadPid());
  // A complete checkpoint, killed after its write but before the rename.
  sample(9).save(dir + "/ckpt_000009.bin");
  std::filesystem::rename(dir + "/ckpt_000009.bin", dir + "/ckpt_000009.bin.tmp." + dead);
  fcmnet::writeFileAtomic(dir + "/latest.tmp." + dead, "ckpt_000009.bin\n");
  // A live writer's temporary (this test's parent process): kept.
  const std::string live = dir + "/ckpt_000010.bin.tmp." + std::to_string(::getppid());
  fcmnet::writeFileAtomic(live, sample(10).serialize());
  // Not temporaries of writeFileAtomic: kept.
  fcmnet::writeFileAtomic(dir + "/notes.tmp.txt", "x");
  fcmnet::writeFileAtomic(dir + "/ckpt_000011.bin.tmp.", "x");
  // Names that look like checkpoints but are none (an index that overflows int64).
  fcmnet::writeFileAtomic(dir + "/ckpt_99999999999999999999.bin", sample(12).serialize());

  CheckpointDir cd(dir, 3);
  EXPECT_FALSE(exists(dir + "/ckpt_000009.bin.tmp." + dead));
  EXPECT_FALSE(exists(dir + "/latest.tmp." + dead));
  EXPECT_EQ(cd.removedTemporaries(),
            (std::vector<std::string>{"ckpt_000009.bin.tmp." + dead, "latest.tmp." + dead}));
  EXPECT_TRUE(exists(live));
  EXPECT_TRUE(exists(dir + "/notes.tmp.txt"));
  EXPECT_TRUE(exists(dir + "/ckpt_000011.bin.tmp."));
  EXPECT_EQ(cd.list(), std::vector<int64_t>{});
  std::vector<std::string> warnings;
  EXPECT_FALSE(cd.loadLatest(&warnings).has_value());
  // The directory keeps working: the next save is the newest, the live temporary is not.
  cd.save(sample(3), 3);
  EXPECT_EQ(cd.list(), std::vector<int64_t>{3});
  auto l = cd.loadLatest();
  ASSERT_TRUE(l.has_value());
  EXPECT_EQ(l->ckpt.getInt("update"), 3);
  std::filesystem::remove_all(dir);
}
