// `fcmnet oracle`: runs the scripted oracle (src/sim/oracle.cpp) for N episodes and prints a JSON
// summary of the episode lengths.
#include <cmath>
#include <cstdint>
#include <iostream>
#include <limits>
#include <vector>

#include <nlohmann/json.hpp>

#include "command.h"
#include "fcmnet/sim/arena.h"
#include "fcmnet/sim/oracle.h"

namespace fcmnet::tools {
namespace {

int runOracle(Args& args) {
  sim::ArenaOptions o;
  const int64_t episodes = args.integer("episodes", 1000, 1, 10000000);
  const uint64_t seed = uint64_t(args.integer("seed", 0, 0, std::numeric_limits<int64_t>::max()));
  o.num_agents = int(args.integer("robots", 5, 2, 16));
  o.preset = args.choice("preset", "reference", {"reference", "bullet_contacts"});
  o.max_steps = int(args.integer("max-steps", o.max_steps, 1, 100000000));
  o.goal_teleport_prob = args.real("teleport-prob", o.goal_teleport_prob, 0.0, 1.0);
  o.success_radius_m = args.real("success-radius", o.success_radius_m, 1e-6, 10.0);
  const bool with_lengths = args.flag("lengths");
  args.finish();
  o.validate();

  sim::Arena arena(o, seed);
  std::vector<int> actions(o.num_agents);
  std::vector<int> lengths;
  lengths.reserve(size_t(episodes));
  int64_t successes = 0, steps = 0;
  double sum = 0, sum2 = 0, ret = 0;
  int min_len = std::numeric_limits<int>::max(), max_len = 0;
  for (int64_t e = 0; e < episodes; ++e) {
    for (;;) {
      sim::oracleActions(arena, actions.data());
      const sim::StepResult r = arena.step(actions.data());
      if (!r.done) continue;
      const int len = arena.stepCount();
      lengths.push_back(len);
      sum += len;
      sum2 += double(len) * len;
      steps += len;
      min_len = std::min(min_len, len);
      max_len = std::max(max_len, len);
      successes += r.success;
      ret += arena.episodeReturn();
      if (e + 1 < episodes) arena.reset();
      break;
    }
  }
  const double N = double(episodes);
  const double mean = sum / N;
  const double var = episodes > 1 ? std::max(0.0, (sum2 - N * mean * mean) / (N - 1)) : 0.0;
  const double sd = std::sqrt(var), half = 1.96 * sd / std::sqrt(N);
  nlohmann::ordered_json j;
  j["command"] = "oracle";
  j["robots"] = o.num_agents;
  j["preset"] = o.preset;
  j["seed"] = seed;
  j["episodes"] = episodes;
  j["steps"] = steps;
  j["mean_length"] = mean;
  j["std_length"] = sd;
  j["ci95"] = {mean - half, mean + half};
  j["ci95_half_width"] = half;
  j["min_length"] = min_len;
  j["max_length"] = max_len;
  j["success_rate"] = double(successes) / N;
  j["timeouts"] = episodes - successes;
  j["mean_return"] = ret / N;
  if (with_lengths) j["lengths"] = lengths;
  std::cout << j.dump(2) << "\n";
  return 0;
}

}  // namespace
}  // namespace fcmnet::tools

FCMNET_COMMAND(
    {"oracle",
     "run the scripted oracle controller, print episode-length statistics",
     "[--episodes N=1000] [--seed S=0] [--robots n=5] "
     "[--preset reference|bullet_contacts] [--max-steps 1024] [--teleport-prob 0.005] "
     "[--success-radius 0.1] [--lengths]\n"
     "  Episode e of the run is the arena's episode e for seed S (docs/design.md §3). Prints a "
     "JSON summary;\n  --lengths adds the per-episode lengths.",
     &fcmnet::tools::runOracle,
     {"lengths"}});
