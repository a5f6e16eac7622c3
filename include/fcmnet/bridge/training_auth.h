#pragma once
/// @file training_auth.h
/// Authenticated training over ROS (docs/security.md, "Authenticated training"): with a training
/// key (~training_key_file on trainer_node and rollout_worker: the team key file or a key of the
/// training's own), experience chunks, worker and trainer statuses and the workers' part of the
/// weights message carry a tag (fcmnet/core/run_auth.h: over the message type, the run identity,
/// a sequence number and every field but the header), and the trainer's and the workers'
/// acceptance rules for what they receive. No ROS calls: tested by plain gtest.

#include <cstdint>
#include <memory>
#include <string>

#include "fcmnet/ExperienceChunk.h"
#include "fcmnet/TrainerStatus.h"
#include "fcmnet/Weights.h"
#include "fcmnet/WorkerStatus.h"
#include "fcmnet/bridge/experience.h"
#include "fcmnet/core/run_auth.h"
#include "fcmnet/core/team_auth.h"
#include "fcmnet/train/experience_aggregator.h"

namespace fcmnet::bridge {

/// The training key file (a team key file: 32 raw bytes, mode 0600) read at start-up; null for ""
/// (no key: nothing tagged or checked). @throw TeamAuthError naming the path and what is wrong.
std::shared_ptr<const TeamKey> loadTrainingKey(const std::string& path);

/// Tags (sets run_nonce and mac) and checks a chunk of run `run` (a chunk's sequence number is the
/// tag's; its run_nonce must be run.nonce).
void tagExperienceChunk(const TeamKey& key, const RunIdentity& run, fcmnet::ExperienceChunk& msg);
bool verifyExperienceChunk(const TeamKey& key, const RunIdentity& run,
                           const fcmnet::ExperienceChunk& msg);
/// The trainer's status (sets run_nonce = run.nonce and mac; `sequence` is the caller's).
void tagTrainerStatus(const TeamKey& key, const RunIdentity& run, fcmnet::TrainerStatus& msg);
/// Whether a status's tag verifies for the run it names (run_nonce) of `team_namespace`.
bool verifyTrainerStatus(const TeamKey& key, const std::string& team_namespace,
                         const fcmnet::TrainerStatus& msg);
void tagWorkerStatus(const TeamKey& key, const RunIdentity& run, fcmnet::WorkerStatus& msg);
bool verifyWorkerStatus(const TeamKey& key, const std::string& team_namespace,
                        const fcmnet::WorkerStatus& msg);
/// The weights message's training_mac (over version, crc32, data and the workers' fields).
void tagWorkerWeights(const TeamKey& key, const RunIdentity& run, fcmnet::Weights& msg);
bool verifyWorkerWeights(const TeamKey& key, const RunIdentity& run, const fcmnet::Weights& msg);

/// The trainer's checks of a chunk before its sequence number, in this order: its serialized size
/// `bytes` (oversized: larger than maxChunkBytes), its shape (malformed; checkChunkShape), with a
/// key an untagged chunk (unauthenticated), its run (another run's) and its tag (unauthenticated),
/// then its values (malformed).
/// kQueued when it passes (the ledger decides next); `detail`: what is malformed.
train::ChunkVerdict checkIncomingChunk(const fcmnet::ExperienceChunk& msg, uint32_t bytes,
                                       const ChunkShape& shape, uint32_t newest_version,
                                       const TeamKey* key, const RunIdentity& run,
                                       std::string* detail);

/// A worker's rule for the trainer statuses it receives: without a key every status counts (as
/// before authentication); with one only a status whose tag verifies for the run it names and the
/// worker's namespace, and which is newer than the last accepted of that run. A valid status of
/// another run (a restarted trainer) is adopted: the worker then follows that run.
class TrainerStatusFilter {
 public:
  enum class Verdict { kAccepted, kAdopted, kIgnored };
  TrainerStatusFilter(std::shared_ptr<const TeamKey> key, std::string team_namespace);
  Verdict offer(const fcmnet::TrainerStatus& msg);
  /// The run followed (nonce 0: none yet; always 0 without a key).
  const RunIdentity& run() const { return run_; }
  uint64_t ignored() const { return ignored_; }

 private:
  std::shared_ptr<const TeamKey> key_;
  RunIdentity run_;
  NewestSequence newest_;
  uint64_t ignored_ = 0;
};

}  // namespace fcmnet::bridge
