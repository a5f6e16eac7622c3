#pragma once
/// @file smac_world.h
/// A SMAC map stepped as the world node steps a task (docs/ros_api.md#world_node, `~task smac`):
/// one smac::Env (docs/smac.md) seeded the world's ~seed, episode after episode, behind the
/// world's loop interface (sim::SteppedWorld, fcmnet/sim/world_stepper.h). ROS-free; tested in
/// test/unit/test_train_smac_world.cpp.
///
/// What it decides beyond the engine: an agent's action that is missing (the deadline passed) or
/// not available now (the mask, smac::Env::availAction) is replaced by the agent's default, stop
/// when it is alive and no-op when it is dead, so a late or faulty robot never stops the world
/// (a missing one is counted as missed by the gate, an unavailable one here). The episode id is
/// the engine's episode index, as SmacTask's for its copy 0 (so step keys match the trainer's).

#include <cstdint>
#include <string>
#include <vector>

#include "fcmnet/sim/world_stepper.h"
#include "fcmnet/smac/env.h"

namespace fcmnet::train {

/// A map and its unit catalog.
struct SmacMapData {
  smac::UnitCatalog units;
  smac::MapSpec map;
};
/// Loads `<data_dir>/units.json` and `<data_dir>/maps/<map>.json`.
/// @throw std::invalid_argument naming the map, the file and the paper's maps.
SmacMapData loadSmacMap(const std::string& data_dir, const std::string& map);

/// The pace and the run's length (WorldStepperOptions' fields of the same names).
struct SmacWorldOptions {
  uint64_t seed = 0;
  double rate_hz = 0.0;
  double max_rate_hz = 0.0;
  double deadline_s = 1.0;
  int64_t max_episodes = 0;
};

class SmacWorldStepper final : public sim::SteppedWorld {
 public:
  /// @throw std::invalid_argument for a negative rate or deadline.
  SmacWorldStepper(const SmacMapData& data, const SmacWorldOptions& options);

  const smac::Env& env() const { return env_; }
  /// The agent's action when its own is missing or unavailable: stop (alive), no-op (dead).
  int defaultAction(int agent) const;
  /// Actions replaced because they were not available (since start, per agent).
  const std::vector<uint32_t>& unavailableActions() const { return unavailable_; }
  /// The actions the last step applied (after replacement).
  const std::vector<int>& appliedActions() const { return applied_; }

  int numAgents() const override { return env_.numAgents(); }
  int numActions() const override { return env_.numActions(); }
  /// -1: a missing action, replaced by defaultAction in step().
  int missingAction() const override { return -1; }
  /// Total agent steps · one agent step of game time (step_mul / ticks_per_second) [s].
  double simTime() const override;
  uint64_t episodesDone() const override { return episodes_done_; }
  uint64_t successes() const override { return wins_; }
  bool finished() const override {
    return opt_.max_episodes > 0 && episodes_done_ >= static_cast<uint64_t>(opt_.max_episodes);
  }
  void start(TimePoint now) override;
  uint64_t currentEpisode() const override { return env_.episode(); }
  uint32_t currentStep() const override { return static_cast<uint32_t>(env_.episodeStep()); }
  double actionWaitS() const override;
  TimePoint actionDeadline(TimePoint published) const override;
  /// Applies `actions` (n values; -1 or an unavailable one: defaultAction, the latter counted);
  /// at an episode's end (a side dead, or the map's episode limit) records its result (success:
  /// won; returns: the team's return for every agent) and starts the next episode.
  /// @throw std::invalid_argument for another count than n.
  sim::StepOutcome step(const std::vector<int>& actions, uint32_t missed, TimePoint now) override;
  std::optional<sim::EpisodeEnd> reset(TimePoint now) override;
  TimePoint nextStepAt(TimePoint started, TimePoint now) override;
  /// WorldStepper's keys (success_rate: the win rate) plus "task" and "unavailable_actions".
  std::string summaryJson(const sim::ActionGate::Counters& counters) const override;

 private:
  sim::EpisodeEnd endEpisode(bool won, TimePoint now);

  SmacWorldOptions opt_;
  smac::Env env_;
  double step_s_ = 0.5;
  double period_s_ = 0.0, min_period_s_ = 0.0;
  TimePoint next_tick_{}, episode_start_{};
  uint64_t total_steps_ = 0, episodes_done_ = 0, wins_ = 0;
  double sum_lengths_ = 0, sum_sq_lengths_ = 0;
  uint32_t episode_missed_ = 0;
  std::vector<uint32_t> unavailable_;
  std::vector<int> applied_;
};

}  // namespace fcmnet::train
