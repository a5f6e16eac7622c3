#pragma once
/// @file evaluator.h
/// Greedy evaluation of an actor in the arena: what the trainer's evaluations, `fcmnet eval` and
/// the results tables measure.

#include <cstdint>
#include <vector>

#include "fcmnet/core/model_config.h"
#include "fcmnet/core/parameters.h"
#include "fcmnet/sim/arena.h"

namespace fcmnet::train {

struct EvalResult {
  double mean_length = 0;    ///< mean episode length [steps] (time-outs count max_steps)
  double success_rate = 0;   ///< fraction of episodes solved
  double mean_return = 0;    ///< mean over episodes of the summed mean-over-robots reward
  std::vector<int> lengths;  ///< per episode
  std::vector<bool> success;
  std::vector<double> returns;
  /// Per episode and robot (row-major, episodes x n): the step at which the robot entered its
  /// success radius for the last time (0 if it never left it); -1 in episodes not solved. The
  /// largest entry of a solved episode is its length; the robots holding it arrived last.
  std::vector<int> arrivals;
};

/// Greedy evaluation: `episodes` episodes, one per arena of a VecArena seeded `seed`; actions are
/// the argmax of the logits; binarized messages take the model's own binarizer
/// (config.binarizer: sign, or bits sampled from the StepKeys as in training), and message loss
/// (config.loss_prob) is applied as in execution, drawn from the StepKeys (seed, episode id, step).
/// @throw std::invalid_argument when `actor` does not match the config's actor layout.
EvalResult evaluateGreedy(const ModelConfig& config, const Parameters<float>& actor,
                          const sim::ArenaOptions& arena, int episodes, uint64_t seed, int threads);

class Task;
/// Greedy evaluation on any task (train/task.h): the first episode of each of `task`'s copies
/// (one per episode; make it with makeTask(opts, episodes, seed, ...)), keys (seed, episode id,
/// step) as evaluateGreedy's; actions are the argmax over the available actions (masks), a dead
/// agent's its no-op. `success` is the task's (SMAC: the episode was won, so success_rate is
/// the win rate); `arrivals` stays empty.
/// @throw std::invalid_argument when `actor` or the task does not match the config.
EvalResult evaluateGreedyOn(const ModelConfig& config, const Parameters<float>& actor, Task& task,
                            uint64_t seed, int threads);

}  // namespace fcmnet::train
