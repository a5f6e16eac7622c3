#include "fcmnet/train/rollout.h"

#include <algorithm>
#include <cstring>
#include <numeric>
#include <stdexcept>
#include <string>

namespace fcmnet::train {

RolloutStorage::RolloutStorage(const RolloutShape& s) : shape_(s) {
  if (s.steps < 1 || s.arenas < 1 || s.agents < 1 || s.obs_dim < 0 || s.state_dim < 0 ||
      s.actor_hidden < 0 || s.critic_hidden < 0)
    throw std::invalid_argument("RolloutStorage: bad shape (T=" + std::to_string(s.steps) + ", E=" +
                                std::to_string(s.arenas) + ", n=" + std::to_string(s.agents) + ")");
  const size_t te = size_t(s.steps) * s.arenas;
  const size_t ten = te * s.agents;
  obs.assign(ten * s.obs_dim, 0.0f);
  states.assign(ten * s.state_dim, 0.0f);
  actions.assign(ten, 0);
  teacher_actions.assign(ten, -1);
  logp.assign(ten, 0.0f);
  values.assign(ten, 0.0f);
  rewards.assign(ten, 0.0f);
  dones.assign(te, 0);
  timeouts.assign(te, 0);
  terminal_values.assign(ten, 0.0f);
  actor_h.assign(ten * s.actor_hidden, 0.0f);
  actor_c.assign(ten * s.actor_hidden, 0.0f);
  critic_h.assign(ten * s.critic_hidden, 0.0f);
  critic_c.assign(ten * s.critic_hidden, 0.0f);
  keys.assign(te, StepKey{});
  last_values.assign(size_t(s.arenas) * s.agents, 0.0f);
  advantages.assign(ten, 0.0f);
  returns.assign(ten, 0.0f);
}

void RolloutStorage::computeAdvantages(const GaeParams& p) {
  computeGae(shape_.steps, shape_.arenas, shape_.agents, rewards.data(), values.data(),
             dones.data(), timeouts.data(), terminal_values.data(), last_values.data(), p,
             advantages.data(), returns.data());
}

std::vector<std::vector<int32_t>> shuffledMinibatches(int num_samples, int num_minibatches,
                                                      Rng& rng) {
  if (num_minibatches < 1 || num_minibatches > num_samples)
    throw std::invalid_argument("shuffledMinibatches: " + std::to_string(num_minibatches) +
                                " minibatches for " + std::to_string(num_samples) + " samples");
  std::vector<int32_t> perm(num_samples);
  std::iota(perm.begin(), perm.end(), 0);
  for (int i = num_samples - 1; i > 0; --i) {
    const int j = static_cast<int>(rng.uniformInt(uint64_t(i) + 1));
    std::swap(perm[i], perm[j]);
  }
  std::vector<std::vector<int32_t>> out(num_minibatches);
  const int base = num_samples / num_minibatches, extra = num_samples % num_minibatches;
  int at = 0;
  for (int b = 0; b < num_minibatches; ++b) {
    const int len = base + (b < extra ? 1 : 0);
    out[b].assign(perm.begin() + at, perm.begin() + at + len);
    at += len;
  }
  return out;
}

namespace {
template <typename T>
void gatherRows(const std::vector<T>& src, size_t row, const int32_t* idx, int count,
                std::vector<T>& dst) {
  dst.resize(size_t(count) * row);
  if (row == 0) return;
  for (int b = 0; b < count; ++b)
    std::memcpy(dst.data() + size_t(b) * row, src.data() + size_t(idx[b]) * row, row * sizeof(T));
}
}  // namespace

void gatherMinibatch(const RolloutStorage& r, const int32_t* indices, int count, Minibatch* out) {
  const RolloutShape& s = r.shape();
  const int total = r.numSamples();
  for (int b = 0; b < count; ++b)
    if (indices[b] < 0 || indices[b] >= total)
      throw std::out_of_range("gatherMinibatch: sample index " + std::to_string(indices[b]) +
                              " outside [0, " + std::to_string(total) + ")");
  out->size = count;
  out->agents = s.agents;
  out->sample.assign(indices, indices + count);
  out->arena.resize(count);
  for (int b = 0; b < count; ++b) out->arena[b] = indices[b] % s.arenas;
  const size_t n = s.agents;
  gatherRows(r.obs, n * s.obs_dim, indices, count, out->obs);
  gatherRows(r.states, n * s.state_dim, indices, count, out->states);
  gatherRows(r.actions, n, indices, count, out->actions);
  gatherRows(r.teacher_actions, n, indices, count, out->teacher_actions);
  gatherRows(r.logp, n, indices, count, out->logp);
  gatherRows(r.values, n, indices, count, out->values);
  gatherRows(r.advantages, n, indices, count, out->advantages);
  gatherRows(r.returns, n, indices, count, out->returns);
  gatherRows(r.actor_h, n * s.actor_hidden, indices, count, out->actor_h);
  gatherRows(r.actor_c, n * s.actor_hidden, indices, count, out->actor_c);
  gatherRows(r.critic_h, n * s.critic_hidden, indices, count, out->critic_h);
  gatherRows(r.critic_c, n * s.critic_hidden, indices, count, out->critic_c);
  gatherRows(r.keys, 1, indices, count, out->keys);
}

}  // namespace fcmnet::train
