#include "fcmnet/train/rollout.h"

#include <algorithm>
#include <cstring>
#include <numeric>
#include <stdexcept>
#include <string>
#include <tuple>

namespace fcmnet::train {

RolloutStorage::RolloutStorage(const RolloutShape& s) : shape_(s) {
  if (s.steps < 1 || s.arenas < 1 || s.agents < 1 || s.obs_dim < 0 || s.state_dim < 0 ||
      s.actor_hidden < 0 || s.critic_hidden < 0 || s.masked_actions < 0)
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
  if (s.masked_actions > 0) {
    avail.assign(ten * s.masked_actions, 1);
    active.assign(ten, 1);
  }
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
/// One field's rows: dst [count][row] from src's rows indices[b]; resize() sizes dst, copy(b0, b1)
/// copies the samples [b0, b1).
template <typename T>
struct RowGather {
  const std::vector<T>& src;
  size_t row;
  std::vector<T>& dst;
  void resize(int count) const { dst.resize(size_t(count) * row); }
  void copy(const int32_t* idx, int b0, int b1) const {
    if (row == 0) return;
    for (int b = b0; b < b1; ++b)
      std::memcpy(dst.data() + size_t(b) * row, src.data() + size_t(idx[b]) * row, row * sizeof(T));
  }
};
template <typename T>
RowGather<T> rows(const std::vector<T>& src, size_t row, std::vector<T>& dst) {
  return {src, row, dst};
}
}  // namespace

void gatherMinibatch(const RolloutStorage& r, const int32_t* indices, int count, Minibatch* out,
                     const ParallelFor& pf) {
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
  const auto fields = std::make_tuple(
      rows(r.obs, n * s.obs_dim, out->obs), rows(r.states, n * s.state_dim, out->states),
      rows(r.actions, n, out->actions), rows(r.teacher_actions, n, out->teacher_actions),
      rows(r.logp, n, out->logp), rows(r.values, n, out->values),
      rows(r.advantages, n, out->advantages), rows(r.returns, n, out->returns),
      rows(r.actor_h, n * s.actor_hidden, out->actor_h),
      rows(r.actor_c, n * s.actor_hidden, out->actor_c),
      rows(r.critic_h, n * s.critic_hidden, out->critic_h),
      rows(r.critic_c, n * s.critic_hidden, out->critic_c), rows(r.keys, 1, out->keys),
      rows(r.avail, n * s.masked_actions, out->avail),
      rows(r.active, s.masked_actions > 0 ? n : 0, out->active));
  std::apply([&](const auto&... f) { (f.resize(count), ...); }, fields);
  // The samples cut into 8 ranges (4 per thread at 2 threads); each copies its rows of every field.
  parallelRanges(pf, size_t(count), 8, 1, [&](size_t b0, size_t b1) {
    std::apply([&](const auto&... f) { (f.copy(indices, int(b0), int(b1)), ...); }, fields);
  });
}

}  // namespace fcmnet::train
