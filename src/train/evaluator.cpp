// Evaluation (docs/design.md §4, "The trainer's parts"): one loop over a Task, masked greedy (or
// sampled) actions where the task has masks; the path-finding arrivals as the arena's extras.
#include "fcmnet/train/evaluator.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/core/step_key.h"
#include "fcmnet/sim/vec_arena.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/task.h"

namespace fcmnet::train {

namespace {

/// Path-finding's extras: when each robot entered its success radius for the last time, in the
/// first episode of every arena. It tracks the last step at which each robot was outside its
/// radius (-1: never); a robot's arrival is the step after it.
class ArrivalSteps final : public EvalExtras {
 public:
  void start(const Task& task, EvalResult& res) override {
    vec_ = task.vecArena();
    n_ = task.agents();
    const size_t rows = size_t(task.envs()) * n_;
    res.arrivals.assign(rows, -1);
    last_out_.assign(rows, -1);
    for (int e = 0; e < task.envs(); ++e) markOutside(e);
  }
  void episodeEnded(const Task&, const TaskEpisode& ep, EvalResult& res) override {
    if (!ep.success) return;
    for (int i = 0; i < n_; ++i) {
      const size_t k = size_t(ep.env) * n_ + i;
      res.arrivals[k] = last_out_[k] + 1;
    }
  }
  void stepped(const Task& task, const uint8_t* finished, EvalResult&) override {
    const uint8_t* done = task.dones();
    for (int e = 0; e < task.envs(); ++e)
      if (!finished[e] && !done[e]) markOutside(e);
  }

 private:
  void markOutside(int e) {
    for (int i = 0; i < n_; ++i)
      if (!vec_->arena(e).atGoal(i)) last_out_[size_t(e) * n_ + i] = vec_->stepCount(e);
  }
  const sim::VecArena* vec_ = nullptr;
  int n_ = 0;
  std::vector<int> last_out_;
};

}  // namespace

const char* toString(EvalActions a) {
  return a == EvalActions::kSampled ? "sampled" : "greedy";
}

EvalResult evaluateGreedy(const ModelConfig& config, const Parameters<float>& actor,
                          const sim::ArenaOptions& arena, int episodes, uint64_t seed, int threads,
                          EvalActions actions) {
  if (episodes <= 0) return EvalResult{};
  const auto task = makeArenaTask(arena, episodes, seed);
  ArrivalSteps arrivals;
  return evaluateOn(config, actor, *task, seed, threads, actions, &arrivals);
}

EvalResult evaluateGreedyOn(const ModelConfig& config, const Parameters<float>& actor, Task& task,
                            uint64_t seed, int threads, EvalExtras* extras) {
  return evaluateOn(config, actor, task, seed, threads, EvalActions::kGreedy, extras);
}

EvalResult evaluateOn(const ModelConfig& config, const Parameters<float>& actor, Task& task,
                      uint64_t seed, int threads, EvalActions how, EvalExtras* extras) {
  EvalResult res;
  const int episodes = task.envs();
  const NetworkSpec spec = actorSpec(config);
  if (actor.size() != spec.layout().size())
    throw std::invalid_argument("evaluateOn: actor has " + std::to_string(actor.size()) +
                                " parameters, the config's layout " +
                                std::to_string(spec.layout().size()));
  const int n = config.num_agents, H = config.hidden, A = config.num_actions;
  if (task.agents() != n || task.numActions() != A || task.obsDim() != config.obsDim())
    throw std::invalid_argument(
        "evaluateOn: task " + task.name() + " has " + std::to_string(task.agents()) + " agents, " +
        std::to_string(task.numActions()) + " actions and observations of " +
        std::to_string(task.obsDim()) + "; the model " + config.describe());
  if (episodes <= 0) return res;
  BatchRunner<float> net(spec, episodes, std::max(1, std::min(threads, episodes)));
  const size_t rows = size_t(episodes) * n;
  std::vector<float> h(rows * H, 0.0f), c(rows * H, 0.0f), h2(rows * H), c2(rows * H),
      logits(rows * A);
  std::vector<int> chosen(rows, 0);
  std::vector<float> input_scratch;
  std::vector<StepKey> keys(episodes);
  std::vector<uint8_t> finished(episodes, 0);
  res.lengths.assign(episodes, 0);
  res.success.assign(episodes, false);
  res.returns.assign(episodes, 0.0);
  if (extras) extras->start(task, res);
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
    for (size_t r = 0; r < rows; ++r) {
      const float* z = logits.data() + r * A;
      const uint8_t* av = avail ? avail + r * A : nullptr;
      chosen[r] = how == EvalActions::kSampled
                      ? maskedSampleAction(z, av, A, actionUniform(keys[r / n], int(r % n)))
                      : maskedArgmaxAction(z, av, A);
    }
    task.step(chosen.data());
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
      if (extras) extras->episodeEnded(task, rec, res);
    }
    if (extras) extras->stepped(task, finished.data(), res);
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
