// `fcmnet rollout`: steps one arena with joint actions read from a file (or stdin) and prints one
// JSON line per step. The whole input is read and checked before the first step.
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "command.h"
#include "fcmnet/sim/arena.h"

namespace fcmnet::tools {
namespace {

/// Parses joint actions: one line per step, n integers in 0..4 separated by spaces, tabs or
/// commas; blank lines and lines starting with '#' are skipped.
std::vector<std::vector<int>> parseActions(std::istream& in, const std::string& name, int n) {
  std::vector<std::vector<int>> steps;
  std::string line;
  for (int64_t lineno = 1; std::getline(in, line); ++lineno) {
    for (char& c : line)
      if (c == ',' || c == '\t' || c == '\r') c = ' ';
    const size_t first = line.find_first_not_of(' ');
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream ls(line);
    std::string tok;
    std::vector<int> a;
    while (ls >> tok) {
      const std::string where = name + " line " + std::to_string(lineno) + ": ";
      errno = 0;
      char* end = nullptr;
      const long v = std::strtol(tok.c_str(), &end, 10);
      if (*end != '\0' || errno == ERANGE)
        throw UsageError(where + "action '" + tok + "' of robot " + std::to_string(a.size()) +
                         " is not an integer");
      if (v < 0 || v >= sim::kNumActions)
        throw UsageError(where + "action " + tok + " of robot " + std::to_string(a.size()) +
                         ": must be in 0..4");
      a.push_back(int(v));
    }
    if (int(a.size()) != n)
      throw UsageError(name + " line " + std::to_string(lineno) + ": " + std::to_string(a.size()) +
                       " actions, expected " + std::to_string(n) + " (one per robot)");
    steps.push_back(std::move(a));
  }
  if (in.bad()) throw std::runtime_error("reading " + name + " failed");
  return steps;
}

nlohmann::ordered_json points(const sim::Arena& a, sim::Vec2 (sim::Arena::*get)(int) const) {
  nlohmann::ordered_json j = nlohmann::ordered_json::array();
  for (int i = 0; i < a.numAgents(); ++i) {
    const sim::Vec2 p = (a.*get)(i);
    j.push_back({p.x(), p.y()});
  }
  return j;
}

int runRollout(Args& args) {
  sim::ArenaOptions o;
  const uint64_t seed = uint64_t(args.integer("seed", 0, 0, std::numeric_limits<int64_t>::max()));
  const std::string file = args.requiredStr("actions");
  o.num_agents = int(args.integer("robots", 5, 2, 16));
  o.preset = args.choice("preset", "reference", {"reference", "bullet_contacts"});
  o.max_steps = int(args.integer("max-steps", o.max_steps, 1, 100000000));
  o.goal_teleport_prob = args.real("teleport-prob", o.goal_teleport_prob, 0.0, 1.0);
  const bool initial = args.flag("initial");
  args.finish();
  o.validate();

  std::vector<std::vector<int>> steps;
  if (file == "-") {
    steps = parseActions(std::cin, "stdin", o.num_agents);
  } else {
    std::ifstream in(file);
    if (!in) throw UsageError("--actions " + file + ": cannot open");
    steps = parseActions(in, file, o.num_agents);
  }

  sim::Arena arena(o, seed);
  auto line = [&](int64_t t) {
    nlohmann::ordered_json j;
    j["t"] = t;
    j["episode"] = arena.episode();
    j["step"] = arena.stepCount();
    j["positions"] = points(arena, &sim::Arena::position);
    j["velocities"] = points(arena, &sim::Arena::velocity);
    j["goals"] = points(arena, &sim::Arena::goal);
    return j;
  };
  if (initial) {
    nlohmann::ordered_json j = line(0);
    j["rewards"] = nlohmann::ordered_json(arena.rewards());
    j["done"] = false;
    std::cout << j.dump() << "\n";
  }
  for (size_t t = 0; t < steps.size(); ++t) {
    const sim::StepResult r = arena.step(steps[t].data());
    nlohmann::ordered_json j = line(int64_t(t) + 1);
    j["rewards"] = nlohmann::ordered_json(arena.rewards());
    j["done"] = r.done;
    j["success"] = r.success;
    j["timeout"] = r.timeout;
    std::cout << j.dump() << "\n";
    if (r.done) arena.reset();  // the next line starts the next episode
  }
  std::cout.flush();
  return std::cout ? 0 : 1;
}

}  // namespace
}  // namespace fcmnet::tools

FCMNET_COMMAND({"rollout",
                "step one arena with joint actions from a file, print JSON per step",
                "--actions FILE|- [--seed S=0] [--robots n=5] "
                "[--preset reference|bullet_contacts] [--max-steps 1024] [--teleport-prob 0.005] "
                "[--initial]\n"
                "  FILE: one line per step with n actions in 0..4 (0 no-op, 1 -x, 2 +x, 3 -y, 4 "
                "+y), separated\n  by spaces or commas; '#' lines and blank lines are skipped; "
                "'-' reads stdin. The whole\n  input is checked first. Prints one JSON line per "
                "step (t, episode, step, positions,\n  velocities, goals, rewards, done, success, "
                "timeout); after done the arena resets.\n  --initial also prints the state before "
                "the first step (t = 0).",
                &fcmnet::tools::runRollout,
                {"initial"}});
