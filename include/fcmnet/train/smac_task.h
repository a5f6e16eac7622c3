#pragma once
/// @file smac_task.h
/// The StarCraft-style micromanagement task (fcmnet::smac, docs/smac.md) as a Task: E copies of
/// one map, copy e seeded seed + 100·e, each auto-reset when its episode ends. The team reward
/// is shared (every agent's reward is the team's); a copy's critic state per agent is the global
/// state (SMAC's get_state), after the agent's own observation when `critic_own_obs` (the
/// reference FCMNet's critic input, runner.py: concatenate(obs, state)).

#include <memory>
#include <string>
#include <vector>

#include "fcmnet/smac/env.h"
#include "fcmnet/train/task.h"

namespace fcmnet::train {

class SmacTask final : public Task {
 public:
  /// @throw std::invalid_argument for envs < 1.
  SmacTask(const smac::MapSpec& map, const smac::UnitCatalog& units, int envs, uint64_t seed,
           bool critic_own_obs);
  ~SmacTask() override;

  std::string name() const override;
  int envs() const override { return E_; }
  int agents() const override { return n_; }
  int obsDim() const override { return obs_dim_; }
  int stateDim() const override { return state_dim_; }
  int numActions() const override { return A_; }
  int episodeLimit() const override { return limit_; }
  const float* observations() const override { return obs_.data(); }
  const float* states() const override { return states_.data(); }
  const uint8_t* availActions() const override { return avail_.data(); }
  const uint8_t* alive() const override { return alive_.data(); }
  /// @throw std::invalid_argument for an unavailable action (smac::Env::step's message).
  void step(const int* actions) override;
  const float* rewards() const override { return rewards_.data(); }
  const uint8_t* dones() const override { return dones_.data(); }
  const uint8_t* timeouts() const override { return timeouts_.data(); }
  const float* terminalStates() const override { return term_states_.data(); }
  const std::vector<TaskEpisode>& finished() const override { return finished_; }
  uint64_t episodeId(int e) const override;
  int stepCount(int e) const override;
  /// Each copy's seed, episode index and the actions of its episode so far (restored by replay
  /// into a task of the same map and E, whatever its own seed).
  std::string saveState() const override;
  void restoreState(const std::string& bytes) override;

  const smac::Env& env(int e) const { return *envs_[e]; }

 private:
  void refresh(int e);
  void writeStates(int e, float* dst);

  std::string map_name_;
  int E_ = 0, n_ = 0, A_ = 0, obs_dim_ = 0, raw_state_dim_ = 0, state_dim_ = 0, limit_ = 0;
  bool own_obs_ = true;
  std::vector<std::unique_ptr<smac::Env>> envs_;
  std::vector<float> obs_, states_, term_states_, rewards_, scratch_, obs_scratch_;
  std::vector<uint8_t> avail_, alive_, dones_, timeouts_;
  std::vector<std::vector<int>> history_;
  std::vector<TaskEpisode> finished_;
};

}  // namespace fcmnet::train
