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
#include "fcmnet/train/experience_aggregator.h"
#include "fcmnet/train/rollout.h"
#include "fcmnet/train/rollout_collector.h"

namespace fcmnet::bridge {

/// Identity of a chunk (who sent it, which of its sequence, which version acted).
using train::ChunkId;

/// A chunk message from collected experience (`r` complete, T = r.shape().steps) and its info.
/// With a masked task (r.shape().masked_actions = A > 0) it carries A, the masks and the alive
/// flags; without, num_actions 0 and both empty.
void fillExperienceChunk(const train::RolloutStorage& r, const train::CollectInfo& info,
                         const ChunkId& id, fcmnet::ExperienceChunk& msg);

/// What the trainer expects of a chunk: T, the update's E (a chunk's E must divide it), n, the
/// per-robot dimensions, the number of actions and, for a task with action masks, that A again
/// (masked_actions: the chunk must carry masks over A actions; 0: no masks, path-finding).
struct ChunkShape {
  int steps = 0;
  int update_arenas = 0;
  int agents = 0;
  int obs_dim = 0;
  int state_dim = 0;
  int hidden = 0;
  int num_actions = 0;
  int masked_actions = 0;
  /// `num_actions` and the update's RolloutShape::masked_actions.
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
/// episode lists of equal length; with masks: num_actions = the trainer's A, masks and alive flags
/// 0 or 1, every mask allows an action and the action taken) and its version (1..newest_version).
/// Empty when valid, else what is wrong (the first problem found).
std::string validateExperienceChunk(const fcmnet::ExperienceChunk& msg, const ChunkShape& shape,
                                    uint32_t newest_version);
/// The two halves of validateExperienceChunk, for a trainer that checks a tag in between (sizes
/// before the cost of a tag, values after): the worker id, the version, the header fields and
/// every array's size (the episode lists at most one episode per arena and step) ...
std::string checkChunkShape(const fcmnet::ExperienceChunk& msg, const ChunkShape& shape,
                            uint32_t newest_version);
/// ... and the values of a chunk whose shape passed.
std::string checkChunkValues(const fcmnet::ExperienceChunk& msg, const ChunkShape& shape);
/// The largest serialized size a chunk of `shape` can have (E = the update's, the longest worker
/// id, an episode ending in every arena at every step, a tag) [bytes]: a larger one is oversized.
uint64_t maxChunkBytes(const ChunkShape& shape);

/// The trainer's bookkeeping of worker sequences and the lag rule (ROS-free, in src/train).
using train::ChunkLedger;
using train::withinLag;

/// Fills one update's experience from chunks, arena block by arena block, in arrival order.
class ExperienceAssembler {
 public:
  explicit ExperienceAssembler(const train::RolloutShape& update_shape);
  /// Arenas still to fill.
  int freeArenas() const { return shape_.arenas - filled_; }
  bool full() const { return filled_ == shape_.arenas; }
  /// Copies a valid chunk (validateExperienceChunk) into the next chunk.arenas free arenas; with
  /// masks also its masks and alive flags (empty alive flags: every agent alive).
  /// @throw std::invalid_argument when it does not fit (chunk.arenas > freeArenas()) or its masks
  /// have another size than the update's.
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
