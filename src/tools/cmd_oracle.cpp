// `fcmnet oracle`: runs the scripted oracle (src/sim/oracle.cpp) for N episodes and prints a JSON
// summary of the episode lengths.
#include <cstdint>
#include <iostream>
#include <limits>
#include <vector>

#include <nlohmann/json.hpp>

#include "command.h"
#include "episode_summary.h"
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
  std::vector<bool> success;
  std::vector<double> returns;
  lengths.reserve(size_t(episodes));
  for (int64_t e = 0; e < episodes; ++e) {
    for (;;) {
      sim::oracleActions(arena, actions.data());
      const sim::StepResult r = arena.step(actions.data());
      if (!r.done) continue;
      lengths.push_back(arena.stepCount());
      success.push_back(r.success);
      returns.push_back(arena.episodeReturn());
      if (e + 1 < episodes) arena.reset();
      break;
    }
  }
  nlohmann::ordered_json j;
  j["command"] = "oracle";
  addArenaSettings(j, o, seed);
  addEpisodeStats(j, lengths, success, returns);  // the schema of episode_summary.h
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
     "JSON summary\n  (the keys of `fcmnet eval`'s: docs/training.md, \"Episode summaries\"); "
     "--lengths adds the\n  per-episode lengths.",
     &fcmnet::tools::runOracle,
     {"lengths"}});
