#pragma once
/// @file checkpoint.h
/// Training checkpoints: one file of named binary blobs (weights, optimiser states, RNG state,
/// counters, the options YAML), and a directory that keeps the last K of them.
///
/// File layout (little-endian):
///   "FCMNCKPT"  magic, 8 bytes
///   u32 version (1), u32 blob count, u64 total file size
///   per blob: u32 name length, name bytes, u64 data size, u32 CRC-32 of the data
///   the blobs' data, in table order
///   u32 CRC-32 of everything before it
/// Loading checks, in this order, the magic, the version, the declared size against the file's
/// size (truncation), the whole-file CRC (any bit flip), the table's bounds and every blob's CRC,
/// and names what is wrong.

#include <cstdint>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace fcmnet::train {

/// Thrown when a checkpoint file is malformed; the message names the file and the problem.
struct CheckpointError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class Checkpoint {
 public:
  /// Adds or replaces a blob. Names are 1..255 bytes.
  void put(const std::string& name, std::string bytes);
  bool has(const std::string& name) const { return blobs_.count(name) > 0; }
  /// @throw CheckpointError naming the missing blob and those present.
  const std::string& get(const std::string& name) const;
  std::vector<std::string> names() const;

  /// Helpers for counters: 8-byte little-endian integers and doubles.
  void putInt(const std::string& name, int64_t v);
  int64_t getInt(const std::string& name) const;
  void putReal(const std::string& name, double v);
  double getReal(const std::string& name) const;

  std::string serialize() const;
  /// @param source names the bytes in error messages (usually the path).
  /// @throw CheckpointError.
  static Checkpoint parse(const std::string& bytes, const std::string& source);

  /// Atomic write (temporary file, fsync, rename). @throw std::runtime_error.
  void save(const std::string& path) const;
  /// @throw CheckpointError (also for an unreadable file).
  static Checkpoint load(const std::string& path);

 private:
  std::map<std::string, std::string> blobs_;
  std::vector<std::string> order_;  // insertion order, kept in the file
};

/// A directory of checkpoints `ckpt_000123.bin` (the update index) and a `latest` file holding
/// the newest one's name, written atomically after the checkpoint itself. Keeps the newest
/// `keep` checkpoints; older ones are deleted after a successful save.
class CheckpointDir {
 public:
  /// Creates `dir` if needed. @throw std::runtime_error when it cannot.
  CheckpointDir(std::string dir, int keep);

  /// Writes `ckpt` as the checkpoint of `update`, updates `latest`, prunes. Returns the path.
  std::string save(const Checkpoint& ckpt, int64_t update);

  struct Loaded {
    Checkpoint ckpt;
    std::string path;
    int64_t update = 0;
  };
  /// The newest loadable checkpoint: the one `latest` names, else (missing, corrupted or a
  /// dangling pointer) the others from newest to oldest. Every rejected file adds a line to
  /// `warnings`. Empty when there is none.
  std::optional<Loaded> loadLatest(std::vector<std::string>* warnings = nullptr) const;

  /// Update indices of the checkpoint files present, ascending.
  std::vector<int64_t> list() const;
  static std::string fileName(int64_t update);
  const std::string& dir() const { return dir_; }
  /// The stale temporaries the constructor removed (file names), for the caller's log.
  const std::vector<std::string>& removedTemporaries() const { return removed_; }

 private:
  std::string dir_;
  int keep_;
  std::vector<std::string> removed_;
};

}  // namespace fcmnet::train
