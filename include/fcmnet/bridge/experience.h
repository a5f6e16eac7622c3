#pragma once
/// @file experience.h
/// Experience over ROS (aggregate mode, docs/design.md §5): rollout chunks <->
/// fcmnet/ExperienceChunk, their validation, the per-worker sequence / version bookkeeping of the
/// trainer, and the assembly of accepted chunks into one update's RolloutStorage. No ROS calls:
/// tested by plain gtest.

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "fcmnet/ExperienceChunk.h"
#include "fcmnet/train/rollout.h"
#include "fcmnet/train/rollout_collector.h"

namespace fcmnet::bridge {

/// Identity of a chunk: who sent it, which of its sequence, acted by which weights version.
struct ChunkId {
  std::string worker;
  uint64_t session = 0;
  uint64_t sequence = 0;
  uint32_t policy_version = 0;
};

/// A chunk message from collected experience (`r` complete, T = r.shape().steps) and its info.
void fillExperienceChunk(const train::RolloutStorage& r, const train::CollectInfo& info,
                         const ChunkId& id, fcmnet::ExperienceChunk& msg);

/// What the trainer expects of a chunk: T, the update's E (a chunk's E must divide it), n, the
/// per-robot dimensions and the number of actions.
struct ChunkShape {
  int steps = 0;
  int update_arenas = 0;
  int agents = 0;
  int obs_dim = 0;
  int state_dim = 0;
  int hidden = 0;
  int num_actions = 0;
  static ChunkShape of(const train::RolloutShape& update_shape, int num_actions);
};

/// Longest accepted worker id [bytes] (a chunk's `worker`, a worker's ~worker_id): node names are
/// far shorter; a longer one is malformed, so that the trainer never stores an absurd string.
constexpr size_t kMaxWorkerIdBytes = 256;

/// "from <worker> (sequence S, version V)" for log lines about a chunk; the worker id (untrusted)
/// clipped by clipUntrusted.
std::string describeChunk(const fcmnet::ExperienceChunk& msg);

/// Checks a chunk's worker id (not empty, at most kMaxWorkerIdBytes), its shape (header fields
/// against `shape`, every array's size), values (finite
/// floats, log-probs <= 0, actions in [0, A), dones / time-outs 0 or 1, a time-out is a done,
/// episode lists of equal length) and its version (1..newest_version). Empty when valid, else what
/// is wrong (the first problem found).
std::string validateExperienceChunk(const fcmnet::ExperienceChunk& msg, const ChunkShape& shape,
                                    uint32_t newest_version);

/// The trainer's bookkeeping of worker sequences (ROS 1 delivers one publisher's messages in order
/// over one TCPROS connection, so anything else means a replay or a misbehaving sender).
class ChunkLedger {
 public:
  enum class Verdict {
    kFresh,       ///< the next (or a later: gaps counted) sequence number of its session
    kDuplicate,   ///< a sequence number already seen from that session
    kOutOfOrder,  ///< lower than one seen, and not seen itself
  };
  /// Records chunk `id` (a new session of a worker replaces the old one: a restart).
  Verdict record(const ChunkId& id, double now_s);
  /// Sequence numbers skipped so far (chunks that never arrived).
  uint64_t missing() const { return missing_; }
  /// Sessions that sent a chunk within `window_s` of `now_s`.
  int activeSessions(double now_s, double window_s) const;
  /// Sessions seen so far.
  int sessions() const { return sessions_; }

 private:
  struct Session {
    uint64_t session = 0;
    uint64_t last = 0;
    double last_seen_s = 0;
    std::set<uint64_t> seen;  // the last kSeen sequence numbers
  };
  std::map<std::string, Session> workers_;
  uint64_t missing_ = 0;
  int sessions_ = 0;
};

/// Whether a chunk acted by `chunk_version` may train the update that starts from weights
/// `current_version`: current - max_lag <= chunk <= current (the PPO ratio is then taken against
/// the chunk's behaviour log-probs).
inline bool withinLag(uint32_t chunk_version, uint32_t current_version, int max_lag) {
  return chunk_version <= current_version &&
         int64_t(current_version) - int64_t(chunk_version) <= int64_t(max_lag);
}

/// Fills one update's experience from chunks, arena block by arena block, in arrival order.
class ExperienceAssembler {
 public:
  explicit ExperienceAssembler(const train::RolloutShape& update_shape);
  /// Arenas still to fill.
  int freeArenas() const { return shape_.arenas - filled_; }
  bool full() const { return filled_ == shape_.arenas; }
  /// Copies a valid chunk (validateExperienceChunk) into the next chunk.arenas free arenas.
  /// @throw std::invalid_argument when it does not fit (chunk.arenas > freeArenas()).
  void add(const fcmnet::ExperienceChunk& chunk);
  /// Starts a new update (keeps the buffers).
  void clear();
  const train::RolloutStorage& storage() const { return storage_; }
  const train::CollectInfo& info() const { return info_; }
  int chunks() const { return chunks_; }
  uint32_t minVersion() const { return min_version_; }
  uint32_t maxVersion() const { return max_version_; }
  /// The workers whose chunks were added, in order of their first chunk.
  const std::vector<std::string>& workers() const { return workers_; }

 private:
  train::RolloutShape shape_;
  train::RolloutStorage storage_;
  train::CollectInfo info_;
  int filled_ = 0, chunks_ = 0;
  uint32_t min_version_ = 0, max_version_ = 0;
  std::vector<std::string> workers_;
};

}  // namespace fcmnet::bridge
