// Greedy evaluation on any task (evaluator.h: evaluateGreedyOn), with masked greedy actions.
#include <algorithm>
#include <stdexcept>
#include <string>

#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/core/step_key.h"
#include "fcmnet/train/evaluator.h"
#include "fcmnet/train/masked_policy.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/task.h"

namespace fcmnet::train {

EvalResult evaluateGreedyOn(const ModelConfig& config, const Parameters<float>& actor, Task& task,
                            uint64_t seed, int threads) {
  EvalResult res;
  const int episodes = task.envs();
  const NetworkSpec spec = actorSpec(config);
  if (actor.size() != spec.layout().size())
    throw std::invalid_argument("evaluateGreedyOn: actor has " + std::to_string(actor.size()) +
                                " parameters, the config's layout " +
                                std::to_string(spec.layout().size()));
  const int n = config.num_agents, H = config.hidden, A = config.num_actions;
  if (task.agents() != n || task.numActions() != A || task.obsDim() != config.obsDim())
    throw std::invalid_argument(
        "evaluateGreedyOn: task " + task.name() + " has " + std::to_string(task.agents()) +
        " agents, " + std::to_string(task.numActions()) + " actions and observations of " +
        std::to_string(task.obsDim()) + "; the model " + config.describe());
  BatchRunner<float> net(spec, episodes, std::max(1, std::min(threads, episodes)));
  const size_t rows = size_t(episodes) * n;
  std::vector<float> h(rows * H, 0.0f), c(rows * H, 0.0f), h2(rows * H), c2(rows * H),
      logits(rows * A);
  std::vector<int> actions(rows, 0);
  std::vector<float> input_scratch;
  std::vector<StepKey> keys(episodes);
  std::vector<uint8_t> finished(episodes, 0);
  res.lengths.assign(episodes, 0);
  res.success.assign(episodes, false);
  res.returns.assign(episodes, 0.0);
  int left = episodes;
  for (int64_t guard = 0; left > 0 && guard <= int64_t(task.episodeLimit()) + 1; ++guard) {
    for (int e = 0; e < episodes; ++e)
      keys[e] = {seed, task.episodeId(e), uint64_t(task.stepCount(e))};
    ForwardArgs<float> fa = deployedActorArgs(config);
    fa.batch = episodes;
    fa.input = config.actorInput(int(rows), task.observations(), task.states(), input_scratch);
    fa.mem_h = h.data();
    fa.mem_c = c.data();
    fa.keys = keys.data();
    fa.head = logits.data();
    fa.new_mem_h = h2.data();
    fa.new_mem_c = c2.data();
    net.forward(actor.data(), fa);
    const uint8_t* avail = task.availActions();
    for (size_t r = 0; r < rows; ++r)
      actions[r] = avail ? maskedArgmax(logits.data() + r * A, avail + r * A, A)
                         : argmaxAction(logits.data() + r * A, A);
    task.step(actions.data());
    h.swap(h2);
    c.swap(c2);
    const uint8_t* done = task.dones();
    for (int e = 0; e < episodes; ++e)
      if (done[e]) {
        std::fill_n(h.begin() + size_t(e) * n * H, size_t(n) * H, 0.0f);
        std::fill_n(c.begin() + size_t(e) * n * H, size_t(n) * H, 0.0f);
      }
    for (const auto& rec : task.finished()) {
      if (finished[rec.env]) continue;
      finished[rec.env] = 1;
      --left;
      res.lengths[rec.env] = rec.length;
      res.success[rec.env] = rec.success;
      res.returns[rec.env] = rec.team_return;
    }
  }
  double len = 0, succ = 0, ret = 0;
  for (int e = 0; e < episodes; ++e) {
    len += res.lengths[e];
    succ += res.success[e] ? 1.0 : 0.0;
    ret += res.returns[e];
  }
  if (episodes > 0) {
    res.mean_length = len / episodes;
    res.success_rate = succ / episodes;
    res.mean_return = ret / episodes;
  }
  return res;
}

}  // namespace fcmnet::train
