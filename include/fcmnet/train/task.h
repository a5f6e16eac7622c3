#pragma once
/// @file task.h
/// A multi-agent task as the trainer, the evaluator and the CLI see it: E copies of one
/// environment stepped together (docs/design.md §4, "The task interface"). ROS-free.
///
/// Each copy has n agents; per step every agent gives one action in [0, numActions()). The task
/// says, after construction and after every step():
///  - observations() [E][n][obsDim()], the agents' own inputs;
///  - states() [E][n][stateDim()], the centralized critic state of every agent;
///  - availActions() [E][n][numActions()], 1 = the agent may take that action now, or null when
///    every action is always available (the path-finding arena);
///  - alive() [E][n], 1 = the agent acts, or null when every agent always does; a dead agent's
///    only available action is its no-op and its steps carry no loss;
///  - rewards() [E][n] of the last step (a shared team reward is the same for every agent);
///  - dones() [E] (the episode ended: terminated or truncated) and timeouts() [E] (truncated by
///    the episode limit); an ended copy starts its next episode at once (observations and states
///    are then the new episode's), and terminalStates() holds the states the end cut off;
///  - finished(): the episodes that ended in the last step, with their summary fields.
/// Everything is a function of the seed the task was made with and the actions given.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "fcmnet/train/train_options.h"

namespace fcmnet::sim {
class VecArena;
struct ArenaOptions;
}  // namespace fcmnet::sim

namespace fcmnet::train {

/// One ended episode's summary.
struct TaskEpisode {
  int env = 0;             ///< the copy it ran in
  int length = 0;          ///< [steps]
  bool success = false;    ///< path-finding: every robot at its goal; SMAC: won
  bool truncated = false;  ///< ended by the episode limit
  double team_return = 0;  ///< sum over its steps of the mean-over-agents reward
};

class Task {
 public:
  virtual ~Task() = default;
  /// "pathfinding" | "smac:<map>".
  virtual std::string name() const = 0;
  virtual int envs() const = 0;
  virtual int agents() const = 0;
  virtual int obsDim() const = 0;
  virtual int stateDim() const = 0;
  virtual int numActions() const = 0;
  /// The most steps an episode has (its time limit).
  virtual int episodeLimit() const = 0;

  virtual const float* observations() const = 0;
  virtual const float* states() const = 0;
  virtual const uint8_t* availActions() const = 0;
  virtual const uint8_t* alive() const = 0;
  /// Steps every copy with `actions` [E][n] (each available).
  virtual void step(const int* actions) = 0;
  virtual const float* rewards() const = 0;
  virtual const uint8_t* dones() const = 0;
  virtual const uint8_t* timeouts() const = 0;
  virtual const float* terminalStates() const = 0;
  virtual const std::vector<TaskEpisode>& finished() const = 0;

  /// Copy e's current episode: a unique id (the step keys' episode) and the steps it has run.
  virtual uint64_t episodeId(int e) const = 0;
  virtual int stepCount(int e) const = 0;

  /// A scripted expert's actions for copy e's agents (the path-finding oracle), into out[n];
  /// false when the task has none.
  virtual bool expertActions(int e, int32_t* out) const {
    (void)e;
    (void)out;
    return false;
  }
  /// Copy e's agent i's squared distance to its goal [m²] (0 for a task without goals).
  virtual double squaredGoalDistance(int e, int i) const {
    (void)e;
    (void)i;
    return 0.0;
  }
  /// The path-finding arenas behind the task, or null for another task.
  virtual const sim::VecArena* vecArena() const { return nullptr; }

  /// The complete state; restoreState() into a task of the same options and E continues
  /// bit-exactly. @throw std::invalid_argument for bytes of another shape.
  virtual std::string saveState() const = 0;
  virtual void restoreState(const std::string& bytes) = 0;
};

/// What a run's options make: `envs` copies of the task (TrainOptions::task) seeded `seed`;
/// for path-finding judged by success radius `success_radius_m` (the curriculum's).
/// @throw ConfigError (an unknown map, a missing data file) or std::invalid_argument.
std::unique_ptr<Task> makeTask(const TrainOptions& opts, int envs, uint64_t seed,
                               double success_radius_m);

/// The path-finding arenas as a Task: `envs` arenas of a VecArena seeded `seed` (one thread);
/// every call forwards to it, so a run through the interface is the run without it, bit for bit.
std::unique_ptr<Task> makeArenaTask(const sim::ArenaOptions& arena, int envs, uint64_t seed);

/// The sizes of a run's task (observations, states, actions, agents) without building it.
struct TaskSizes {
  int agents = 0, obs_dim = 0, state_dim = 0, num_actions = 0, episode_limit = 0;
  bool masks = false;  ///< availActions() / alive() are given
};
TaskSizes taskSizes(const TrainOptions& opts);

}  // namespace fcmnet::train
