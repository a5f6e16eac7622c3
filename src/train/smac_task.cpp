// The StarCraft-style micromanagement task (docs/smac.md) behind the Task interface: E copies of
// one fcmnet::smac::Env map, each auto-reset when its episode ends.
#include "fcmnet/train/smac_task.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

namespace fcmnet::train {

namespace {
constexpr uint32_t kSmacTaskMagic = 0x32434D53;  // "SMC2"
}

SmacTask::SmacTask(const smac::MapSpec& map, const smac::UnitCatalog& units, int envs,
                   uint64_t seed, bool critic_own_obs)
    : map_name_(map.name), E_(envs), own_obs_(critic_own_obs) {
  if (envs < 1) throw std::invalid_argument("SmacTask: envs = " + std::to_string(envs) + " < 1");
  for (int e = 0; e < E_; ++e)
    envs_.push_back(std::make_unique<smac::Env>(map, units, seed + 100 * uint64_t(e)));
  const smac::Env& env = *envs_[0];
  n_ = env.numAgents();
  A_ = env.numActions();
  obs_dim_ = env.obsDim();
  raw_state_dim_ = env.stateDim();
  state_dim_ = raw_state_dim_ + (own_obs_ ? obs_dim_ : 0);
  limit_ = env.episodeLimit();
  const size_t rows = size_t(E_) * n_;
  obs_.assign(rows * obs_dim_, 0.0f);
  states_.assign(rows * state_dim_, 0.0f);
  term_states_.assign(rows * state_dim_, 0.0f);
  avail_.assign(rows * A_, 0);
  alive_.assign(rows, 0);
  rewards_.assign(rows, 0.0f);
  dones_.assign(E_, 0);
  timeouts_.assign(E_, 0);
  history_.resize(E_);
  scratch_.assign(raw_state_dim_, 0.0f);
  obs_scratch_.assign(size_t(n_) * obs_dim_, 0.0f);
  for (int e = 0; e < E_; ++e) refresh(e);
}

SmacTask::~SmacTask() = default;

std::string SmacTask::name() const {
  return "smac:" + map_name_;
}

void SmacTask::writeStates(int e, float* dst) {
  const smac::Env& env = *envs_[e];
  env.state(scratch_.data());
  if (own_obs_) env.observations(obs_scratch_.data());
  for (int a = 0; a < n_; ++a) {
    float* s = dst + (size_t(e) * n_ + a) * state_dim_;
    if (own_obs_) {  // the reference's critic input: the agent's observation, then the state
      std::memcpy(s, obs_scratch_.data() + size_t(a) * obs_dim_, sizeof(float) * obs_dim_);
      s += obs_dim_;
    }
    std::memcpy(s, scratch_.data(), sizeof(float) * raw_state_dim_);
  }
}

void SmacTask::refresh(int e) {
  const smac::Env& env = *envs_[e];
  env.observations(obs_.data() + size_t(e) * n_ * obs_dim_);
  writeStates(e, states_.data());
  env.availActions(avail_.data() + size_t(e) * n_ * A_);
  for (int a = 0; a < n_; ++a) alive_[size_t(e) * n_ + a] = env.ally(a).alive() ? 1 : 0;
}

void SmacTask::step(const int* actions) {
  finished_.clear();
  for (int e = 0; e < E_; ++e) {
    smac::Env& env = *envs_[e];
    const int* act = actions + size_t(e) * n_;
    const smac::StepResult r = env.step(act);
    history_[e].insert(history_[e].end(), act, act + n_);
    std::fill_n(rewards_.begin() + size_t(e) * n_, n_, static_cast<float>(r.reward));
    const bool end = r.terminated || r.truncated;
    dones_[e] = end ? 1 : 0;
    timeouts_[e] = r.truncated ? 1 : 0;
    if (end) {
      writeStates(e, term_states_.data());
      finished_.push_back({e, env.episodeStep(), r.won, r.truncated, env.episodeReturn()});
      env.reset();
      history_[e].clear();
    }
    refresh(e);
  }
}

uint64_t SmacTask::episodeId(int e) const {
  return (uint64_t(e) << 32) | (envs_[e]->episode() & 0xffffffffu);
}

int SmacTask::stepCount(int e) const {
  return envs_[e]->episodeStep();
}

std::string SmacTask::saveState() const {
  // Each copy's seed, episode index and the actions of its episode so far: restoring replays them
  // from the episode's start, which the engine reproduces bitwise (docs/smac.md).
  std::string out;
  auto put = [&out](const void* p, size_t n) { out.append(static_cast<const char*>(p), n); };
  const uint32_t head[4] = {kSmacTaskMagic, uint32_t(E_), uint32_t(n_), uint32_t(A_)};
  put(head, sizeof(head));
  for (int e = 0; e < E_; ++e) {
    const uint64_t seed = envs_[e]->seed(), ep = envs_[e]->episode(), len = history_[e].size();
    put(&seed, sizeof(seed));
    put(&ep, sizeof(ep));
    put(&len, sizeof(len));
    put(history_[e].data(), sizeof(int) * len);
  }
  return out;
}

void SmacTask::restoreState(const std::string& bytes) {
  auto fail = [&](const std::string& why) {
    throw std::invalid_argument("SmacTask::restoreState: " + why + " (this task: " + name() + ", " +
                                std::to_string(E_) + " copies)");
  };
  size_t at = 0;
  auto get = [&](void* p, size_t n) {
    if (bytes.size() - at < n) fail("the state is too short");
    std::memcpy(p, bytes.data() + at, n);
    at += n;
  };
  uint32_t head[4];
  get(head, sizeof(head));
  if (head[0] != kSmacTaskMagic || int(head[1]) != E_ || int(head[2]) != n_ || int(head[3]) != A_)
    fail("not a state of this task's shape");
  for (int e = 0; e < E_; ++e) {
    uint64_t seed = 0, ep = 0, len = 0;
    get(&seed, sizeof(seed));
    get(&ep, sizeof(ep));
    get(&len, sizeof(len));
    if (len % uint64_t(n_) != 0 || len > uint64_t(limit_) * n_) fail("a bad action history");
    std::vector<int> h(len);
    get(h.data(), sizeof(int) * len);
    smac::Env& env = *envs_[e];
    env.reset(seed);
    for (uint64_t k = 0; k < ep; ++k) env.reset();
    for (uint64_t t = 0; t < len; t += n_) env.step(h.data() + t);
    history_[e] = std::move(h);
    dones_[e] = timeouts_[e] = 0;
    refresh(e);
  }
  if (at != bytes.size()) fail("trailing bytes");
  std::fill(rewards_.begin(), rewards_.end(), 0.0f);
  finished_.clear();
}

}  // namespace fcmnet::train
