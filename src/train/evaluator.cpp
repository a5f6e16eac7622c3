#include "fcmnet/train/evaluator.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/core/step_key.h"
#include "fcmnet/sim/vec_arena.h"
#include "fcmnet/train/rollout_collector.h"

namespace fcmnet::train {

EvalResult evaluateGreedy(const ModelConfig& config, const Parameters<float>& actor,
                          const sim::ArenaOptions& arena, int episodes, uint64_t seed,
                          int threads) {
  EvalResult res;
  if (episodes <= 0) return res;
  const NetworkSpec spec = actorSpec(config);
  if (actor.size() != spec.layout().size())
    throw std::invalid_argument("evaluateGreedy: actor has " + std::to_string(actor.size()) +
                                " parameters, the config's layout " +
                                std::to_string(spec.layout().size()));
  const int n = config.num_agents, H = config.hidden, A = config.num_actions;
  sim::VecArena vec(arena, episodes, seed, 1);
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
  res.arrivals.assign(size_t(episodes) * n, -1);
  // The last step at which each robot was outside its success radius (-1: never), tracked for the
  // first episode of every arena: a robot's arrival is the step after it.
  std::vector<int> last_out(size_t(episodes) * n, -1);
  auto markOutside = [&](int e) {
    for (int i = 0; i < n; ++i)
      if (!vec.arena(e).atGoal(i)) last_out[size_t(e) * n + i] = vec.stepCount(e);
  };
  for (int e = 0; e < episodes; ++e) markOutside(e);
  int left = episodes;
  for (int64_t guard = 0; left > 0 && guard <= int64_t(arena.max_steps) + 1; ++guard) {
    for (int e = 0; e < episodes; ++e)
      keys[e] = {seed, vec.episodeId(e), uint64_t(vec.stepCount(e))};
    ForwardArgs<float> fa = deployedActorArgs(config);
    fa.batch = episodes;
    fa.input = config.actorInput(int(rows), vec.observations(), vec.states(), input_scratch);
    fa.mem_h = h.data();
    fa.mem_c = c.data();
    fa.keys = keys.data();
    fa.head = logits.data();
    fa.new_mem_h = h2.data();
    fa.new_mem_c = c2.data();
    net.forward(actor.data(), fa);
    for (size_t r = 0; r < rows; ++r) actions[r] = argmaxAction(logits.data() + r * A, A);
    vec.step(actions.data());
    h.swap(h2);
    c.swap(c2);
    const uint8_t* done = vec.dones();
    for (int e = 0; e < episodes; ++e)
      if (done[e]) {
        std::fill_n(h.begin() + size_t(e) * n * H, size_t(n) * H, 0.0f);
        std::fill_n(c.begin() + size_t(e) * n * H, size_t(n) * H, 0.0f);
      }
    for (const auto& rec : vec.finished()) {
      if (finished[rec.arena]) continue;
      finished[rec.arena] = 1;
      --left;
      res.lengths[rec.arena] = rec.length;
      res.success[rec.arena] = rec.success;
      res.returns[rec.arena] = rec.mean_return;
      if (rec.success)
        for (int i = 0; i < n; ++i) {
          const size_t k = size_t(rec.arena) * n + i;
          res.arrivals[k] = last_out[k] + 1;
        }
    }
    for (int e = 0; e < episodes; ++e)
      if (!finished[e] && !done[e]) markOutside(e);
  }
  double len = 0, succ = 0, ret = 0;
  for (int e = 0; e < episodes; ++e) {
    len += res.lengths[e];
    succ += res.success[e] ? 1.0 : 0.0;
    ret += res.returns[e];
  }
  res.mean_length = len / episodes;
  res.success_rate = succ / episodes;
  res.mean_return = ret / episodes;
  return res;
}

}  // namespace fcmnet::train
