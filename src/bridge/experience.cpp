#include "fcmnet/bridge/experience.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <vector>

#include "fcmnet/bridge/untrusted_text.h"

namespace fcmnet::bridge {

namespace {

template <typename T>
bool allFinite(const std::vector<T>& v) {
  for (const T x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

std::string sizeError(const char* field, size_t got, size_t want) {
  return std::string(field) + " has " + std::to_string(got) + " elements, expected " +
         std::to_string(want);
}

/// Copies the [T][Ec][row] blocks of `src` into arenas [at, at + Ec) of the [T][E][row] `dst`.
template <typename T>
void copyBlocks(const std::vector<T>& src, int steps, int chunk_arenas, int update_arenas, int at,
                size_t row, std::vector<T>& dst) {
  if (row == 0) return;
  const size_t block = size_t(chunk_arenas) * row;
  for (int t = 0; t < steps; ++t)
    std::memcpy(dst.data() + (size_t(t) * update_arenas + at) * row, src.data() + size_t(t) * block,
                block * sizeof(T));
}

/// The masks and alive flags of a chunk whose shape passed and whose actions are in [0, A): flags
/// 0 or 1, every mask allows some action, and the one taken.
std::string checkChunkMasks(const fcmnet::ExperienceChunk& m) {
  const size_t A = m.num_actions;
  if (A == 0) return "";
  for (size_t k = 0; k < m.actions.size(); ++k) {
    const uint8_t* av = m.avail_actions.data() + k * A;
    bool any = false;
    for (size_t j = 0; j < A; ++j) {
      if (av[j] > 1)
        return "avail_actions must be 0 or 1 (" + std::to_string(av[j]) + " at " +
               std::to_string(k * A + j) + ")";
      any = any || av[j];
    }
    if (!any) return "the action mask at " + std::to_string(k) + " allows no action";
    if (!av[m.actions[k]])
      return "action " + std::to_string(m.actions[k]) + " at " + std::to_string(k) +
             " is not allowed by its mask";
  }
  for (size_t k = 0; k < m.alive.size(); ++k)
    if (m.alive[k] > 1)
      return "alive flags must be 0 or 1 (" + std::to_string(m.alive[k]) + " at " +
             std::to_string(k) + ")";
  return "";
}

}  // namespace

void fillExperienceChunk(const train::RolloutStorage& r, const train::CollectInfo& info,
                         const ChunkId& id, fcmnet::ExperienceChunk& msg) {
  const train::RolloutShape& s = r.shape();
  msg.worker = id.worker;
  msg.session = id.session;
  msg.sequence = id.sequence;
  msg.policy_version = id.policy_version;
  msg.steps = uint32_t(s.steps);
  msg.arenas = uint32_t(s.arenas);
  msg.agents = uint32_t(s.agents);
  msg.obs_dim = uint32_t(s.obs_dim);
  msg.state_dim = uint32_t(s.state_dim);
  msg.hidden = uint32_t(s.actor_hidden);
  msg.num_actions = uint32_t(s.masked_actions);  // 0 without masks: both vectors below empty
  msg.avail_actions = r.avail;
  msg.alive = r.active;
  msg.observations = r.obs;
  msg.states = r.states;
  msg.actions = r.actions;
  msg.teacher_actions = r.teacher_actions;
  msg.log_probs = r.logp;
  msg.values = r.values;
  msg.rewards = r.rewards;
  msg.dones = r.dones;
  msg.timeouts = r.timeouts;
  msg.terminal_values = r.terminal_values;
  msg.actor_h = r.actor_h;
  msg.actor_c = r.actor_c;
  msg.critic_h = r.critic_h;
  msg.critic_c = r.critic_c;
  msg.keys.resize(r.keys.size() * 3);
  for (size_t k = 0; k < r.keys.size(); ++k) {
    msg.keys[3 * k] = r.keys[k].seed;
    msg.keys[3 * k + 1] = r.keys[k].episode;
    msg.keys[3 * k + 2] = r.keys[k].step;
  }
  msg.last_values = r.last_values;
  msg.episode_lengths.resize(info.finished.size());
  msg.episode_success.resize(info.finished.size());
  for (size_t k = 0; k < info.finished.size(); ++k) {
    msg.episode_lengths[k] = uint32_t(info.finished[k].length);
    msg.episode_success[k] = info.finished[k].success ? 1 : 0;
  }
  msg.sq_dist_sum = info.sq_dist_sum;
  msg.arena_seconds = info.arena_seconds;
  msg.collect_seconds = info.seconds;
}

ChunkShape ChunkShape::of(const train::RolloutShape& u, int num_actions) {
  ChunkShape c;
  c.steps = u.steps;
  c.update_arenas = u.arenas;
  c.agents = u.agents;
  c.obs_dim = u.obs_dim;
  c.state_dim = u.state_dim;
  c.hidden = u.actor_hidden;
  c.num_actions = num_actions;
  c.masked_actions = u.masked_actions;
  return c;
}

std::string describeChunk(const fcmnet::ExperienceChunk& m) {
  return "from " + clipUntrusted(m.worker) + " (sequence " + std::to_string(m.sequence) +
         ", version " + std::to_string(m.policy_version) + ")";
}

std::string validateExperienceChunk(const fcmnet::ExperienceChunk& m, const ChunkShape& s,
                                    uint32_t newest_version) {
  std::string err = checkChunkShape(m, s, newest_version);
  return err.empty() ? checkChunkValues(m, s) : err;
}

uint64_t maxChunkBytes(const ChunkShape& s) {
  const uint64_t te = uint64_t(s.steps) * uint64_t(s.update_arenas), ten = te * uint64_t(s.agents);
  const uint64_t per_robot_step = 4 * (uint64_t(s.obs_dim) + uint64_t(s.state_dim) + 6 +
                                       4 * uint64_t(s.hidden));  // 4 bytes each
  const uint64_t per_arena_step = 2 + 24 + 5;  // done, time-out, key; an episode ended
  const uint64_t masks = s.masked_actions > 0 ? uint64_t(s.masked_actions) + 1 : 0;  // + alive
  return 4096 + kMaxWorkerIdBytes + ten * (per_robot_step + masks) + te * per_arena_step +
         4 * uint64_t(s.update_arenas) * uint64_t(s.agents);
}

std::string checkChunkShape(const fcmnet::ExperienceChunk& m, const ChunkShape& s,
                            uint32_t newest_version) {
  // The worker id becomes a key of the trainer's ledger and a status field: bounded.
  if (m.worker.empty()) return "empty worker id";
  if (m.worker.size() > kMaxWorkerIdBytes)
    return "worker id of " + std::to_string(m.worker.size()) + " bytes (at most " +
           std::to_string(kMaxWorkerIdBytes) + ")";
  if (m.policy_version < 1 || m.policy_version > newest_version)
    return "unknown policy version " + std::to_string(m.policy_version) +
           " (newest published: " + std::to_string(newest_version) + ")";
  if (int64_t(m.steps) != s.steps)
    return "steps = " + std::to_string(m.steps) + ", the trainer's ppo.rollout_steps is " +
           std::to_string(s.steps);
  if (m.arenas < 1 || int64_t(m.arenas) > s.update_arenas || s.update_arenas % m.arenas != 0)
    return "arenas = " + std::to_string(m.arenas) +
           " does not divide the trainer's ppo.num_arenas " + std::to_string(s.update_arenas);
  if (int64_t(m.agents) != s.agents || int64_t(m.obs_dim) != s.obs_dim ||
      int64_t(m.state_dim) != s.state_dim || int64_t(m.hidden) != s.hidden)
    return "model dimensions n=" + std::to_string(m.agents) + ", obs " + std::to_string(m.obs_dim) +
           ", state " + std::to_string(m.state_dim) + ", H " + std::to_string(m.hidden) +
           " differ from the trainer's (n=" + std::to_string(s.agents) + ", obs " +
           std::to_string(s.obs_dim) + ", state " + std::to_string(s.state_dim) + ", H " +
           std::to_string(s.hidden) + ")";
  if (int64_t(m.num_actions) != s.masked_actions)
    return s.masked_actions > 0 ? "num_actions = " + std::to_string(m.num_actions) +
                                      ", the trainer's task has action masks over " +
                                      std::to_string(s.masked_actions) + " actions"
                                : "num_actions = " + std::to_string(m.num_actions) +
                                      ": the trainer's task has no action masks (expected 0)";
  const size_t te = size_t(m.steps) * m.arenas, ten = te * m.agents;
  const struct {
    const char* name;
    size_t got, want;
  } sizes[] = {
      {"observations", m.observations.size(), ten * m.obs_dim},
      {"states", m.states.size(), ten * m.state_dim},
      {"actions", m.actions.size(), ten},
      {"teacher_actions", m.teacher_actions.size(), ten},
      {"log_probs", m.log_probs.size(), ten},
      {"values", m.values.size(), ten},
      {"rewards", m.rewards.size(), ten},
      {"dones", m.dones.size(), te},
      {"timeouts", m.timeouts.size(), te},
      {"terminal_values", m.terminal_values.size(), ten},
      {"actor_h", m.actor_h.size(), ten * m.hidden},
      {"actor_c", m.actor_c.size(), ten * m.hidden},
      {"critic_h", m.critic_h.size(), ten * m.hidden},
      {"critic_c", m.critic_c.size(), ten * m.hidden},
      {"keys", m.keys.size(), te * 3},
      {"avail_actions", m.avail_actions.size(), ten * m.num_actions},
      {"last_values", m.last_values.size(), size_t(m.arenas) * m.agents},
      {"episode_success", m.episode_success.size(), m.episode_lengths.size()},
  };
  for (const auto& z : sizes)
    if (z.got != z.want) return sizeError(z.name, z.got, z.want);
  // Alive flags: [T][E][n] with masks, or none (every agent alive); none without masks.
  if (!m.alive.empty() && m.alive.size() != (m.num_actions > 0 ? ten : 0))
    return sizeError("alive", m.alive.size(), m.num_actions > 0 ? ten : 0) +
           (m.num_actions > 0 ? " (or 0: every agent alive)" : " (a task without masks has none)");
  if (m.episode_lengths.size() > te)
    return "episode_lengths has " + std::to_string(m.episode_lengths.size()) +
           " elements, more than the chunk's steps x arenas " + std::to_string(te);
  return "";
}

std::string checkChunkValues(const fcmnet::ExperienceChunk& m, const ChunkShape& s) {
  const size_t te = size_t(m.steps) * m.arenas;
  const struct {
    const char* name;
    const std::vector<float>* v;
  } floats[] = {{"observations", &m.observations}, {"states", &m.states},
                {"log_probs", &m.log_probs},       {"values", &m.values},
                {"rewards", &m.rewards},           {"terminal_values", &m.terminal_values},
                {"actor_h", &m.actor_h},           {"actor_c", &m.actor_c},
                {"critic_h", &m.critic_h},         {"critic_c", &m.critic_c},
                {"last_values", &m.last_values}};
  for (const auto& f : floats)
    if (!allFinite(*f.v)) return std::string(f.name) + " holds NaN or Inf";
  if (!std::isfinite(m.sq_dist_sum) || m.sq_dist_sum < 0) return "sq_dist_sum is not finite >= 0";
  for (const float lp : m.log_probs)
    if (lp > 0.0f) return "a log-probability is > 0";
  for (size_t k = 0; k < m.actions.size(); ++k)
    if (m.actions[k] < 0 || m.actions[k] >= s.num_actions)
      return "action " + std::to_string(m.actions[k]) + " at " + std::to_string(k) +
             " outside [0, " + std::to_string(s.num_actions) + ")";
  for (size_t k = 0; k < m.teacher_actions.size(); ++k)
    if (m.teacher_actions[k] < -1 || m.teacher_actions[k] >= s.num_actions)
      return "teacher action " + std::to_string(m.teacher_actions[k]) + " at " + std::to_string(k) +
             " outside [-1, " + std::to_string(s.num_actions) + ")";
  for (size_t k = 0; k < te; ++k) {
    if (m.dones[k] > 1 || m.timeouts[k] > 1) return "dones / timeouts must be 0 or 1";
    if (m.timeouts[k] && !m.dones[k]) return "a time-out that is not a done";
  }
  return checkChunkMasks(m);
}

ExperienceAssembler::ExperienceAssembler(const train::RolloutShape& shape)
    : shape_(shape), storage_(shape) {}

void ExperienceAssembler::clear() {
  filled_ = 0;
  chunks_ = 0;
  min_version_ = max_version_ = 0;
  info_ = train::CollectInfo{};
  workers_.clear();
}

void ExperienceAssembler::add(const fcmnet::ExperienceChunk& m) {
  const int ec = int(m.arenas);
  if (ec < 1 || ec > freeArenas())
    throw std::invalid_argument("ExperienceAssembler::add: a chunk of " + std::to_string(ec) +
                                " arenas into " + std::to_string(freeArenas()) + " free ones");
  const int T = shape_.steps, E = shape_.arenas, at = filled_;
  const size_t n = shape_.agents;
  copyBlocks(m.observations, T, ec, E, at, n * shape_.obs_dim, storage_.obs);
  copyBlocks(m.states, T, ec, E, at, n * shape_.state_dim, storage_.states);
  copyBlocks(m.actions, T, ec, E, at, n, storage_.actions);
  copyBlocks(m.teacher_actions, T, ec, E, at, n, storage_.teacher_actions);
  copyBlocks(m.log_probs, T, ec, E, at, n, storage_.logp);
  copyBlocks(m.values, T, ec, E, at, n, storage_.values);
  copyBlocks(m.rewards, T, ec, E, at, n, storage_.rewards);
  copyBlocks(m.dones, T, ec, E, at, 1, storage_.dones);
  copyBlocks(m.timeouts, T, ec, E, at, 1, storage_.timeouts);
  copyBlocks(m.terminal_values, T, ec, E, at, n, storage_.terminal_values);
  copyBlocks(m.actor_h, T, ec, E, at, n * shape_.actor_hidden, storage_.actor_h);
  copyBlocks(m.actor_c, T, ec, E, at, n * shape_.actor_hidden, storage_.actor_c);
  copyBlocks(m.critic_h, T, ec, E, at, n * shape_.critic_hidden, storage_.critic_h);
  copyBlocks(m.critic_c, T, ec, E, at, n * shape_.critic_hidden, storage_.critic_c);
  if (shape_.masked_actions > 0) {
    const size_t A = shape_.masked_actions, ten = size_t(T) * ec * n;
    if (m.num_actions != A || m.avail_actions.size() != ten * A ||
        (!m.alive.empty() && m.alive.size() != ten))
      throw std::invalid_argument("ExperienceAssembler::add: a chunk without the update's masks");
    copyBlocks(m.avail_actions, T, ec, E, at, n * A, storage_.avail);
    if (!m.alive.empty())
      copyBlocks(m.alive, T, ec, E, at, n, storage_.active);
    else  // every agent alive
      for (int t = 0; t < T; ++t)
        std::fill_n(storage_.active.data() + (size_t(t) * E + at) * n, size_t(ec) * n, uint8_t(1));
  }
  for (int t = 0; t < T; ++t)
    for (int e = 0; e < ec; ++e) {
      const size_t k = size_t(t) * ec + e;
      storage_.keys[size_t(t) * E + at + e] = {m.keys[3 * k], m.keys[3 * k + 1], m.keys[3 * k + 2]};
    }
  std::memcpy(storage_.last_values.data() + size_t(at) * n, m.last_values.data(),
              sizeof(float) * size_t(ec) * n);
  train::CollectInfo ci;
  for (size_t k = 0; k < m.episode_lengths.size(); ++k)
    ci.finished.push_back({int(m.episode_lengths[k]), m.episode_success[k] != 0});
  ci.sq_dist_sum = m.sq_dist_sum;
  ci.arena_seconds = m.arena_seconds;
  ci.steps = int(m.steps);
  ci.seconds = m.collect_seconds;
  info_.append(ci);
  filled_ += ec;
  min_version_ = chunks_ == 0 ? m.policy_version : std::min(min_version_, m.policy_version);
  max_version_ = std::max(max_version_, m.policy_version);
  if (std::find(workers_.begin(), workers_.end(), m.worker) == workers_.end())
    workers_.push_back(m.worker);
  ++chunks_;
}

}  // namespace fcmnet::bridge
