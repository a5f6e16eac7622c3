#pragma once
/// @file evaluator.h
/// Greedy evaluation of an actor on a task: what the trainer's evaluations, `fcmnet eval` and
/// the results tables measure. One greedy loop (evaluateGreedyOn) serves every task; what a task
/// adds to its result (path-finding: each robot's arrival step) is an EvalExtras.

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
  /// Path-finding only (evaluateGreedy); empty for another task.
  std::vector<int> arrivals;
};

class Task;
struct TaskEpisode;

/// What a task adds to the greedy loop's result, told at three points of the loop. Every copy of
/// the task runs one episode; `finished` [E] marks the copies whose episode has ended.
class EvalExtras {
 public:
  virtual ~EvalExtras() = default;
  /// Before the first step.
  virtual void start(const Task& task, EvalResult& res) = 0;
  /// Copy ep.env's episode ended (its record is already in res).
  virtual void episodeEnded(const Task& task, const TaskEpisode& ep, EvalResult& res) = 0;
  /// After every step, once its ended episodes are recorded.
  virtual void stepped(const Task& task, const uint8_t* finished, EvalResult& res) = 0;
};

/// How the evaluation loop chooses actions from the logits.
enum class EvalActions {
  kGreedy,   ///< the argmax over the available actions (the issue's and the paper's metric)
  kSampled,  ///< a draw from the policy over the available actions, the uniform from the step
             ///< key (actionUniform(key, robot), as a robot and the rollout collector draw)
};
/// "greedy" / "sampled".
const char* toString(EvalActions a);

/// Greedy evaluation on the path-finding arena: `episodes` episodes, one per arena of a VecArena
/// seeded `seed` (makeArenaTask), through evaluateGreedyOn, with each robot's arrival step
/// (EvalResult::arrivals). Binarized messages take the model's own binarizer (config.binarizer:
/// sign, or bits sampled from the StepKeys as in training), and message loss (config.loss_prob)
/// is applied as in execution, drawn from the StepKeys (seed, episode id, step).
/// @throw std::invalid_argument when `actor` does not match the config's actor layout.
/// `actions` kSampled draws each action instead (the same episodes, step keys and extras).
EvalResult evaluateGreedy(const ModelConfig& config, const Parameters<float>& actor,
                          const sim::ArenaOptions& arena, int episodes, uint64_t seed, int threads,
                          EvalActions actions = EvalActions::kGreedy);

/// The greedy loop, on any task (train/task.h): the first episode of each of `task`'s copies
/// (one per episode; make it with makeTask(opts, episodes, seed, ...)), step keys (seed, episode
/// id, step); actions are the argmax of the logits, over the available actions where the task
/// has masks (a dead agent's: its no-op). `success` is the task's (SMAC: the episode was won, so
/// success_rate is the win rate). `extras` (may be null) adds the task's own statistics.
/// @throw std::invalid_argument when `actor` or the task does not match the config.
EvalResult evaluateGreedyOn(const ModelConfig& config, const Parameters<float>& actor, Task& task,
                            uint64_t seed, int threads, EvalExtras* extras = nullptr);

/// The same loop with the actions chosen as `actions` says. Sampled actions matter where greedy
/// play repeats one trajectory: on a SMAC map the start is fixed and the engine's only
/// randomness (the order of units within a tick) rarely changes a fight, so all greedy episodes
/// are one episode; sampled ones differ, and their win rate is the policy's robustness
/// (docs/smac.md, "What the runs show so far").
EvalResult evaluateOn(const ModelConfig& config, const Parameters<float>& actor, Task& task,
                      uint64_t seed, int threads, EvalActions actions,
                      EvalExtras* extras = nullptr);

}  // namespace fcmnet::train
