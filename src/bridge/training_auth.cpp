#include "fcmnet/bridge/training_auth.h"

#include <stdexcept>
#include <utility>

namespace fcmnet::bridge {

namespace {

void setMac(const AuthTag& t, std::vector<uint8_t>& mac) {
  mac.assign(t.begin(), t.end());
}

/// Every field of a chunk but the header, run_nonce (in the identity) and mac.
void encodeChunk(RunTagger& t, const fcmnet::ExperienceChunk& m) {
  t.text(m.worker).u64(m.session).u32(m.policy_version);
  t.u32(m.steps).u32(m.arenas).u32(m.agents).u32(m.obs_dim).u32(m.state_dim).u32(m.hidden);
  t.u32(m.num_actions);
  t.floats(m.observations.data(), m.observations.size());
  t.floats(m.states.data(), m.states.size());
  t.i32s(m.actions.data(), m.actions.size());
  t.i32s(m.teacher_actions.data(), m.teacher_actions.size());
  t.floats(m.log_probs.data(), m.log_probs.size());
  t.floats(m.values.data(), m.values.size());
  t.floats(m.rewards.data(), m.rewards.size());
  t.bytes(m.dones.data(), m.dones.size());
  t.bytes(m.timeouts.data(), m.timeouts.size());
  t.floats(m.terminal_values.data(), m.terminal_values.size());
  t.floats(m.actor_h.data(), m.actor_h.size());
  t.floats(m.actor_c.data(), m.actor_c.size());
  t.floats(m.critic_h.data(), m.critic_h.size());
  t.floats(m.critic_c.data(), m.critic_c.size());
  t.u64s(m.keys.data(), m.keys.size());
  t.bytes(m.avail_actions.data(), m.avail_actions.size());
  t.bytes(m.alive.data(), m.alive.size());
  t.floats(m.last_values.data(), m.last_values.size());
  t.u32s(m.episode_lengths.data(), m.episode_lengths.size());
  t.bytes(m.episode_success.data(), m.episode_success.size());
  t.f64(m.sq_dist_sum).f64(m.arena_seconds).f64(m.collect_seconds);
}

void encodeStatus(RunTagger& t, const fcmnet::TrainerStatus& m) {
  t.u8(m.state).text(m.message).u32(m.weights_version).u64(m.updates).u64(m.env_steps);
  t.u64(m.total_steps).u64(m.episodes).f64(m.steps_per_s).f64(m.train_episode_length);
  t.f64(m.train_success_rate).f64(m.eval_episode_length).f64(m.eval_success_rate);
  t.f64(m.wall_time_s).f64(m.eta_s).u32(m.weights_bytes).text(m.mode).u32(m.max_policy_lag);
  t.u32(m.learning_version).u64(m.chunks_received).u64(m.chunks_used).u64(m.chunks_local);
  t.u64(m.chunks_stale).u64(m.chunks_duplicate).u64(m.chunks_out_of_order);
  t.u64(m.chunks_missing).u64(m.chunks_malformed).u64(m.chunks_oversized);
  t.u64(m.chunks_unauthenticated).u64(m.chunks_other_run).u64(m.chunks_replayed);
  t.u32(m.workers).u32(m.worker_sessions).u32(m.update_min_version).u32(m.update_max_version);
  t.u32(uint32_t(m.update_workers.size()));
  for (const std::string& w : m.update_workers) t.text(w);
  t.u32(m.chunk_bytes).f64(m.chunk_delay_s).u8(m.authenticated ? 1 : 0);
}

void encodeWorkerStatus(RunTagger& t, const fcmnet::WorkerStatus& m) {
  t.text(m.worker).u64(m.session).u32(m.policy_version).u32(m.received_version);
  t.u32(m.first_received_version).u32(m.versions_received).u32(m.versions_installed);
  t.u32(m.weights_rejected).u64(m.chunks_sent).u64(m.chunks_abandoned).u64(m.pauses);
  t.u64(m.env_steps).f64(m.steps_per_s).f64(m.publish_seconds).u32(m.chunk_bytes);
  t.f64(m.success_radius_m).u32(m.trainer_status_ignored);
}

void encodeWeights(RunTagger& t, const fcmnet::Weights& m) {
  t.u32(m.crc32).bytes(m.data.data(), m.data.size()).text(m.train_options);
  t.f64(m.success_radius_m).floats(m.critic.data(), m.critic.size());
  t.bytes(m.value_norm.data(), m.value_norm.size());
}

constexpr const char* kChunkDomain = "fcmnet/ExperienceChunk/2";
constexpr const char* kTrainerStatusDomain = "fcmnet/TrainerStatus/1";
constexpr const char* kWorkerStatusDomain = "fcmnet/WorkerStatus/1";
constexpr const char* kWeightsDomain = "fcmnet/Weights/training/1";

}  // namespace

std::shared_ptr<const TeamKey> loadTrainingKey(const std::string& path) {
  if (path.empty()) return nullptr;
  return std::make_shared<const TeamKey>(loadTeamKey(path));
}

void tagExperienceChunk(const TeamKey& key, const RunIdentity& run, fcmnet::ExperienceChunk& m) {
  m.run_nonce = run.nonce;
  RunTagger t(key, kChunkDomain, run, m.sequence);
  encodeChunk(t, m);
  setMac(t.finish(), m.mac);
}

bool verifyExperienceChunk(const TeamKey& key, const RunIdentity& run,
                           const fcmnet::ExperienceChunk& m) {
  if (m.run_nonce != run.nonce || m.mac.size() != kAuthTagBytes) return false;
  RunTagger t(key, kChunkDomain, run, m.sequence);
  encodeChunk(t, m);
  return t.verify(m.mac.data(), m.mac.size());
}

void tagTrainerStatus(const TeamKey& key, const RunIdentity& run, fcmnet::TrainerStatus& m) {
  m.run_nonce = run.nonce;
  RunTagger t(key, kTrainerStatusDomain, run, m.sequence);
  encodeStatus(t, m);
  setMac(t.finish(), m.mac);
}

bool verifyTrainerStatus(const TeamKey& key, const std::string& ns,
                         const fcmnet::TrainerStatus& m) {
  if (m.run_nonce == 0 || m.mac.size() != kAuthTagBytes) return false;
  RunTagger t(key, kTrainerStatusDomain, RunIdentity{m.run_nonce, ns}, m.sequence);
  encodeStatus(t, m);
  return t.verify(m.mac.data(), m.mac.size());
}

void tagWorkerStatus(const TeamKey& key, const RunIdentity& run, fcmnet::WorkerStatus& m) {
  m.run_nonce = run.nonce;
  RunTagger t(key, kWorkerStatusDomain, run, m.sequence);
  encodeWorkerStatus(t, m);
  setMac(t.finish(), m.mac);
}

bool verifyWorkerStatus(const TeamKey& key, const std::string& ns, const fcmnet::WorkerStatus& m) {
  if (m.mac.size() != kAuthTagBytes) return false;
  RunTagger t(key, kWorkerStatusDomain, RunIdentity{m.run_nonce, ns}, m.sequence);
  encodeWorkerStatus(t, m);
  return t.verify(m.mac.data(), m.mac.size());
}

void tagWorkerWeights(const TeamKey& key, const RunIdentity& run, fcmnet::Weights& m) {
  RunTagger t(key, kWeightsDomain, run, m.version);
  encodeWeights(t, m);
  setMac(t.finish(), m.training_mac);
}

bool verifyWorkerWeights(const TeamKey& key, const RunIdentity& run, const fcmnet::Weights& m) {
  if (!run.known() || m.training_mac.size() != kAuthTagBytes) return false;
  RunTagger t(key, kWeightsDomain, run, m.version);
  encodeWeights(t, m);
  return t.verify(m.training_mac.data(), m.training_mac.size());
}

train::ChunkVerdict checkIncomingChunk(const fcmnet::ExperienceChunk& m, uint32_t bytes,
                                       const ChunkShape& shape, uint32_t newest_version,
                                       const TeamKey* key, const RunIdentity& run,
                                       std::string* detail) {
  using V = train::ChunkVerdict;
  if (uint64_t(bytes) > maxChunkBytes(shape)) {
    if (detail)
      *detail = std::to_string(bytes) + " bytes, at most " + std::to_string(maxChunkBytes(shape));
    return V::kOversized;
  }
  std::string err = checkChunkShape(m, shape, newest_version);
  if (err.empty() && key) {
    if (m.mac.empty()) return V::kUnauthenticated;  // untagged
    if (m.run_nonce != run.nonce) return V::kOtherRun;
    if (!verifyExperienceChunk(*key, run, m)) return V::kUnauthenticated;
  }
  if (err.empty()) err = checkChunkValues(m, shape);
  if (!err.empty()) {
    if (detail) *detail = std::move(err);
    return V::kMalformed;
  }
  return V::kQueued;
}

TrainerStatusFilter::TrainerStatusFilter(std::shared_ptr<const TeamKey> key, std::string ns)
    : key_(std::move(key)) {
  run_.team_namespace = std::move(ns);
}

TrainerStatusFilter::Verdict TrainerStatusFilter::offer(const fcmnet::TrainerStatus& m) {
  if (!key_) return Verdict::kAccepted;
  if (!verifyTrainerStatus(*key_, run_.team_namespace, m) ||
      !newest_.accept(m.run_nonce, m.sequence)) {
    ++ignored_;
    return Verdict::kIgnored;
  }
  if (m.run_nonce == run_.nonce) return Verdict::kAccepted;
  run_.nonce = m.run_nonce;
  return Verdict::kAdopted;
}

}  // namespace fcmnet::bridge
