// `fcmnet eval`: greedy evaluation of a weight file; prints a JSON summary.
#include <iostream>
#include <limits>
#include <string>

#include <nlohmann/json.hpp>

#include "command.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/sim/arena.h"
#include "fcmnet/train/trainer.h"

namespace fcmnet::tools {
namespace {

int runEval(Args& args) {
  const std::string path = args.requiredStr("weights");
  const int episodes = int(args.integer("episodes", 16, 1, 1000000));
  const uint64_t seed = uint64_t(args.integer("seed", 0, 0, std::numeric_limits<int64_t>::max()));
  sim::ArenaOptions arena;
  arena.preset = args.choice("preset", "reference", {"reference", "bullet_contacts"});
  arena.max_steps = int(args.integer("max-steps", arena.max_steps, 1, 100000000));
  arena.success_radius_m = args.real("success-radius", arena.success_radius_m, 1e-6, 10.0);
  const int threads = int(args.integer("threads", 2, 1, 256));
  args.finish();

  const WeightsFile w = loadWeights(path);
  arena.num_agents = w.config.num_agents;
  arena.validate();
  const train::EvalResult r =
      train::evaluateGreedy(w.config, w.actor, arena, episodes, seed, threads);
  nlohmann::ordered_json j;
  j["weights"] = path;
  j["model"] = w.config.describe();
  j["episodes"] = episodes;
  j["seed"] = seed;
  j["preset"] = arena.preset;
  j["max_steps"] = arena.max_steps;
  j["success_radius_m"] = arena.success_radius_m;
  j["mean_episode_length"] = r.mean_length;
  j["success_rate"] = r.success_rate;
  j["mean_return"] = r.mean_return;
  nlohmann::ordered_json per = nlohmann::ordered_json::array();
  for (size_t e = 0; e < r.lengths.size(); ++e)
    per.push_back(
        {{"length", r.lengths[e]}, {"success", bool(r.success[e])}, {"return", r.returns[e]}});
  j["per_episode"] = per;
  std::cout << j.dump(2) << "\n";
  return std::cout ? 0 : 1;
}

}  // namespace
}  // namespace fcmnet::tools

FCMNET_COMMAND({"eval",
                "greedy evaluation of a weight file (JSON summary)",
                "--weights FILE [--episodes 16] [--seed 0] [--preset reference|bullet_contacts]\n"
                "  [--max-steps 1024] [--success-radius 0.1] [--threads 2]\n"
                "  Runs N greedy episodes (argmax actions; binarized messages take sign(x);\n"
                "  the model's message loss applies) and prints mean episode length, success\n"
                "  rate, mean return and every episode. Only the actor is used: an actor-only\n"
                "  file works.",
                &fcmnet::tools::runEval,
                {}});
