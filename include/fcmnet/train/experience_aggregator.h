#pragma once
/// @file experience_aggregator.h
/// What an aggregate trainer decides about experience chunks from rollout workers, without ROS
/// (docs/design.md §5; trainer_node only converts, schedules and publishes): which chunk is
/// accepted (the verdict of the checks the node ran, the per-worker sequence numbers, the
/// policy-lag bound against the newest published weights), the queue of accepted chunks, how one
/// update of `update_arenas` arenas is filled from them (in arrival order; a chunk too large for
/// the arenas still free waits for the next update; the trainer's own arenas, ~local_envs, take one
/// chunk per update when no worker chunk is waiting, more after local_wait_s without one), when the
/// update is complete, and the counters and last-update fields of the trainer's status. Time is
/// passed in (seconds of one clock), so it is tested with a fake clock. Not thread-safe: the node
/// calls it under one mutex.

#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

namespace fcmnet::train {

/// Identity of a chunk: who sent it, which of its sequence, acted by which weights version.
struct ChunkId {
  std::string worker;
  uint64_t session = 0;
  uint64_t sequence = 0;
  uint32_t policy_version = 0;
};

/// The trainer's bookkeeping of worker sequences (ROS 1 delivers one publisher's messages in order
/// over one TCPROS connection, so anything else means a replay or a misbehaving sender).
class ChunkLedger {
 public:
  enum class Verdict {
    kFresh,       ///< the next (or a later: gaps counted) sequence number of its session
    kDuplicate,   ///< a sequence number already seen from that session
    kOutOfOrder,  ///< lower than one seen, and not seen itself
    kRetired,     ///< (retire_sessions) of a session that a newer one of its worker replaced
  };
  /// `retire_sessions`: a session replaced by a newer one of the same worker stays closed (its
  /// chunks are kRetired), for authenticated chunks, where only a replay can bring one; false: a
  /// chunk of another session always opens it afresh (a restarted worker).
  explicit ChunkLedger(bool retire_sessions = false) : retire_(retire_sessions) {}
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
  bool retire_ = false;
  std::map<std::string, Session> workers_;
  std::map<std::string, std::set<uint64_t>> retired_;  // per worker, the newest kRetiredKept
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

/// Why a chunk was not queued (or that it was), each counted in the status.
enum class ChunkVerdict {
  kQueued,           ///< accepted: waits for an update
  kStale,            ///< older than max_policy_lag versions (at arrival, or while it waited)
  kDuplicate,        ///< a sequence number already seen from its session (no training key)
  kOutOfOrder,       ///< lower than one seen, not seen itself (no training key)
  kReplayed,         ///< tag valid, sequence not newer or its session replaced (training key)
  kMalformed,        ///< shape, values, worker id or an unknown version
  kOversized,        ///< larger than any chunk of the run's shape can be
  kUnauthenticated,  ///< (training key) no tag, or one that does not verify
  kOtherRun,         ///< (training key) tagged for another run
};
/// "stale", "duplicate", ... for log lines.
const char* toString(ChunkVerdict v);

struct AggregatorOptions {
  int update_arenas = 0;           ///< arenas of one update (ppo.num_arenas)
  int max_policy_lag = 0;          ///< oldest usable chunk = current version - this
  int local_envs = 0;              ///< the trainer's own arenas per local chunk (0: none)
  double local_wait_s = 1.0;       ///< with local_envs: more local chunks after this long [s]
  double worker_timeout_s = 10.0;  ///< a session silent this long is not active [s]
  bool authenticated = false;      ///< chunks are tagged: replays are kReplayed, sessions retire
};

/// The status fields the aggregator decides (trainer_node copies them into TrainerStatus).
struct AggregatorReport {
  uint32_t learning_version = 0;  ///< the update in progress learns from it (0: collecting)
  uint64_t received = 0, used = 0, local = 0, stale = 0, duplicate = 0, out_of_order = 0,
           missing = 0, malformed = 0, oversized = 0, replayed = 0, unauthenticated = 0,
           other_run = 0;
  uint32_t workers = 0, worker_sessions = 0;  ///< active (worker_timeout_s) and seen sessions
  uint32_t update_min_version = 0, update_max_version = 0;  ///< of the last update (0: none)
  std::vector<std::string> update_workers;  ///< of the last update, in order of first chunk
  uint32_t chunk_bytes = 0;                 ///< of the newest chunk received
  double chunk_delay_s = 0;  ///< mean arrival delay of the chunks before the last update (NaN)
};

class ExperienceAggregator {
 public:
  /// The caller's chunk (its payload, opaque here).
  using Payload = std::shared_ptr<const void>;

  explicit ExperienceAggregator(const AggregatorOptions& options);
  const AggregatorOptions& options() const { return opt_; }

  // Reception.
  /// The newest weights version published: chunks of a newer one are unknown, and the lag is
  /// counted from it at arrival.
  void setPublishedVersion(uint32_t version) { published_ = version; }
  uint32_t publishedVersion() const { return published_; }
  /// A chunk arrived (before any check): counted, its size and delay (arrival - its stamp) kept.
  void arrived(uint32_t bytes, double delay_s);
  /// A chunk that failed a check of the node (kMalformed, kOversized, kUnauthenticated,
  /// kOtherRun): counted.
  void rejected(ChunkVerdict why);
  /// A chunk that passed the node's checks: its sequence number (the ledger), then the lag against
  /// the newest published version; queued (the queue's stale head dropped) or counted.
  ChunkVerdict offer(const ChunkId& id, int arenas, Payload payload, double now_s);
  size_t queued() const { return pending_.size(); }

  // One update (the training thread).
  /// Starts filling the update that learns from weights `current_version`.
  void beginUpdate(uint32_t current_version, double now_s);
  struct Step {
    enum Kind {
      kAdd,           ///< copy `payload` (chunk `id`) into the update's next free arenas
      kCollectLocal,  ///< collect a local chunk (local_envs arenas), then localAdded()
      kWait,          ///< nothing to do: wait for a chunk at most `wait_s`, then ask again
      kFull,          ///< the update is complete: finishUpdate()
    };
    Kind kind = kWait;
    Payload payload;
    ChunkId id;
    double wait_s = 0;
  };
  /// What to do next for the update (kAdd: its arenas are counted as filled).
  Step next(double now_s);
  /// A local chunk `id` of local_envs arenas went into the update at `now_s`.
  void localAdded(const ChunkId& id, double now_s);
  int freeArenas() const { return opt_.update_arenas - filled_; }
  /// The update's chunks are complete: its versions, workers and the delay move to the report,
  /// and learning_version becomes the update's version.
  void finishUpdate();
  /// The update's weights were published: learning_version back to 0.
  void updateLearned() { learning_version_ = 0; }

  /// The status fields at `now_s` (active workers counted at that time).
  AggregatorReport report(double now_s) const;
  /// Mean delay over the whole run [s] (NaN: no chunk), for the summary line.
  double meanDelay() const;

 private:
  struct Entry {
    ChunkId id;
    int arenas = 0;
    Payload payload;
  };
  void account(const ChunkId& id, int arenas, double now_s);

  AggregatorOptions opt_;
  ChunkLedger ledger_;
  uint32_t published_ = 0;
  std::deque<Entry> pending_;
  AggregatorReport counts_;  // counters and the last update's fields
  uint32_t learning_version_ = 0;
  double delay_sum_s_ = 0, delay_total_s_ = 0;  // since the last update; whole run
  uint64_t delay_count_ = 0, delay_total_n_ = 0;
  // The update being filled.
  uint32_t current_ = 0;
  std::deque<Entry> candidates_, carry_;  // carry: did not fit the update before
  int filled_ = 0, local_arenas_ = 0, chunks_ = 0;
  double last_added_s_ = 0;
  uint32_t min_version_ = 0, max_version_ = 0;
  std::vector<std::string> workers_;
};

}  // namespace fcmnet::train
