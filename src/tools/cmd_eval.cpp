// `fcmnet eval`: greedy evaluation of a weight file; prints a JSON summary.
#include <algorithm>
#include <filesystem>
#include <iostream>
#include <limits>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "command.h"
#include "episode_summary.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/sim/arena.h"
#include "fcmnet/train/evaluator.h"
#include "fcmnet/train/task.h"
#include "fcmnet/train/trainer.h"
#include "run_weights.h"

namespace fcmnet::tools {
namespace {

/// `fcmnet eval --task smac`: greedy episodes on a SMAC map, one per copy of the task; the
/// summary's keys plus the task's (task, map, episode_limit, win_rate, win_rate_ci95).
int runEvalSmac(const std::string& path, RunWeights& rw, const train::TrainOptions& task_opts,
                int episodes, uint64_t seed, int threads, bool brief, train::EvalActions how) {
  WeightsFile& w = rw.weights;
  train::TrainOptions o = task_opts;
  o.task = train::TaskKind::kSmac;
  o.model.num_agents = w.config.num_agents;
  std::unique_ptr<train::Task> task;
  try {
    task = train::makeTask(o, episodes, seed, 0.1);
  } catch (const train::ConfigError& e) {  // the options' names are --map / --smac-data-dir here
    throw UsageError("--map " + o.smac.map + " (--smac-data-dir " + o.smac.data_dir +
                     "): " + e.what());
  }
  if (task->obsDim() != w.config.obsDim() || task->numActions() != w.config.num_actions)
    throw UsageError("--map " + o.smac.map + ": " + rw.source + " is a model of observations of " +
                     std::to_string(w.config.obsDim()) + " and " +
                     std::to_string(w.config.num_actions) + " actions; the map has " +
                     std::to_string(task->obsDim()) + " and " + std::to_string(task->numActions()));
  const train::EvalResult r = train::evaluateOn(w.config, w.actor, *task, seed, threads, how);
  nlohmann::ordered_json j;
  j["command"] = "eval";
  j["weights"] = path;
  j["source"] = rw.source;
  j["model"] = w.config.describe();
  j["actions"] = train::toString(how);
  j["task"] = "smac";
  j["map"] = o.smac.map;
  j["robots"] = w.config.num_agents;
  j["seed"] = seed;
  j["max_steps"] = task->episodeLimit();
  j["episode_limit"] = task->episodeLimit();
  addEpisodeStats(j, r.lengths, r.success, r.returns);  // success = won
  // A lost episode is not a time-out: those are the episodes the limit ended.
  int truncated = 0;
  for (size_t e = 0; e < r.lengths.size(); ++e)
    truncated += (!r.success[e] && r.lengths[e] >= task->episodeLimit()) ? 1 : 0;
  j["timeouts"] = truncated;
  j["win_rate"] = j["success_rate"];
  j["win_rate_ci95"] = j["success_rate_ci95"];
  if (!brief) {
    nlohmann::ordered_json per = nlohmann::ordered_json::array();
    for (size_t e = 0; e < r.lengths.size(); ++e)
      per.push_back(
          {{"length", r.lengths[e]}, {"won", bool(r.success[e])}, {"return", r.returns[e]}});
    j["per_episode"] = per;
  }
  std::cout << j.dump(2) << "\n";
  return std::cout ? 0 : 1;
}

int runEval(Args& args) {
  const std::string path = args.requiredStr("weights");
  // The task: --task, else a run directory's own (its options.yaml), else path-finding.
  train::TrainOptions task_opts;
  if (std::filesystem::is_regular_file(path + "/options.yaml"))
    task_opts = train::loadTrainOptions(path + "/options.yaml");
  const std::string task_word =
      args.choice("task", train::toString(task_opts.task), {"pathfinding", "smac"});
  task_opts.smac.map = args.str("map", task_opts.smac.map);
  task_opts.smac.data_dir = args.str("smac-data-dir", task_opts.smac.data_dir);
  const int episodes = int(args.integer("episodes", 16, 1, 1000000));
  const uint64_t seed = uint64_t(args.integer("seed", 0, 0, std::numeric_limits<int64_t>::max()));
  sim::ArenaOptions arena;
  arena.preset = args.choice("preset", "reference", {"reference", "bullet_contacts"});
  arena.max_steps = int(args.integer("max-steps", arena.max_steps, 1, 100000000));
  arena.success_radius_m = args.real("success-radius", arena.success_radius_m, 1e-6, 10.0);
  arena.goal_teleport_prob = args.real("teleport-prob", arena.goal_teleport_prob, 0.0, 1.0);
  const int threads = int(args.integer("threads", 2, 1, 256));
  const bool has_loss = args.has("loss-prob");
  const double loss_prob = args.real("loss-prob", 0.0, 0.0, 0.999);
  const bool has_order = args.has("order");
  const MessageOrder order =
      parseMessageOrder("--order", args.choice("order", "fixed", {"fixed", "random"}));
  const bool brief = args.flag("brief");
  const bool has_binarizer = args.has("binarizer");
  const Binarizer binarizer =
      parseBinarizer("--binarizer", args.choice("binarizer", "sign", {"sign", "stochastic"}));
  const bool has_team_size = args.has("robots");
  const int team_size = int(args.integer("robots", 5, 2, 16));
  const train::EvalActions how =
      args.choice("actions", "greedy", {"greedy", "sampled"}) == "sampled"
          ? train::EvalActions::kSampled
          : train::EvalActions::kGreedy;
  args.finish();

  RunWeights rw = loadWeightsOrRun(path);
  if (task_word == "smac")
    return runEvalSmac(path, rw, task_opts, episodes, seed, threads, brief, how);
  WeightsFile& w = rw.weights;
  const ModelConfig trained = w.config;
  // Evaluation-time overrides: the layout does not depend on them, only the execution does.
  if (has_loss) w.config.loss_prob = loss_prob;
  if (has_order) w.config.order = order;
  if (has_binarizer) replaceBinarizer(w.config, binarizer, rw.source);
  if (has_team_size && team_size != w.config.num_agents) {
    // Only a model whose layout does not depend on n runs another team size (a learned teacher
    // trained on small teams).
    if (!w.config.actorServesAnyTeamSize())
      throw UsageError("--robots " + std::to_string(team_size) + ": " + rw.source +
                       " is a model of " + std::to_string(w.config.num_agents) +
                       " robots, and only a nocomm model with actor_input own_state runs another "
                       "team size");
    w.config.num_agents = team_size;
  }
  w.config.validate();
  arena.num_agents = w.config.num_agents;
  arena.validate();
  const train::EvalResult r =
      train::evaluateGreedy(w.config, w.actor, arena, episodes, seed, threads, how);
  nlohmann::ordered_json j;
  j["command"] = "eval";
  j["weights"] = path;
  j["source"] = rw.source;
  j["model"] = trained.describe();
  j["actions"] = train::toString(how);
  j["loss_prob"] = w.config.loss_prob;
  j["order"] = toString(w.config.order);
  j["binarizer"] = w.config.bits > 0 ? toString(w.config.binarizer) : "none";
  addArenaSettings(j, arena, seed);
  addEpisodeStats(j, r.lengths, r.success, r.returns);  // the schema of episode_summary.h
  // Per robot, over the solved episodes: when it entered its success radius for the last time,
  // and how often it was (one of) the last to arrive (a tie shares the episode).
  const int n = w.config.num_agents;
  std::vector<double> arrival(n, 0.0), last(n, 0.0);
  int solved = 0;
  for (size_t e = 0; e < r.lengths.size(); ++e) {
    if (!r.success[e]) continue;
    ++solved;
    const int* a = r.arrivals.data() + e * n;
    const int latest = *std::max_element(a, a + n);
    const auto ties = double(std::count(a, a + n, latest));
    for (int i = 0; i < n; ++i) {
      arrival[i] += a[i];
      if (a[i] == latest) last[i] += 1.0 / ties;
    }
  }
  nlohmann::ordered_json robots = nlohmann::ordered_json::array();
  for (int i = 0; i < n; ++i) {  // null when no episode was solved
    nlohmann::ordered_json robot = {
        {"robot", i}, {"mean_arrival_step", nullptr}, {"last_to_arrive_share", nullptr}};
    if (solved > 0) {
      robot["mean_arrival_step"] = arrival[i] / solved;
      robot["last_to_arrive_share"] = last[i] / solved;
    }
    robots.push_back(robot);
  }
  j["per_robot"] = robots;
  if (brief) {
    std::cout << j.dump(2) << "\n";
    return std::cout ? 0 : 1;
  }
  nlohmann::ordered_json per = nlohmann::ordered_json::array();
  for (size_t e = 0; e < r.lengths.size(); ++e)
    per.push_back({{"length", r.lengths[e]},
                   {"success", bool(r.success[e])},
                   {"return", r.returns[e]},
                   {"arrivals", std::vector<int>(r.arrivals.begin() + e * n,
                                                 r.arrivals.begin() + (e + 1) * n)}});
  j["per_episode"] = per;
  std::cout << j.dump(2) << "\n";
  return std::cout ? 0 : 1;
}

}  // namespace
}  // namespace fcmnet::tools

FCMNET_COMMAND({"eval",
                "greedy (or sampled) evaluation of a weight file (JSON summary)",
                "--weights FILE|RUN_DIR [--episodes 16] [--seed 0]\n"
                "  [--loss-prob P] [--order fixed|random] [--preset reference|bullet_contacts]\n"
                "  [--max-steps 1024] [--success-radius 0.1] [--teleport-prob 0.005]\n"
                "  [--threads 2] [--brief]\n"
                "  [--binarizer sign|stochastic] [--robots N]\n"
                "  [--task pathfinding|smac] [--map 3m] [--smac-data-dir config/smac]\n"
                "  [--actions greedy|sampled]\n"
                "  Runs N greedy episodes (argmax actions; --actions sampled draws each action\n"
                "  from the policy instead, the uniform from the step key as a robot draws it:\n"
                "  on a SMAC map greedy episodes are nearly one episode, sampled ones differ;\n"
                "  the summary's \"actions\" says which; binarized messages use the model's\n"
                "  own binarizer unless --binarizer replaces it: sign(x), or bits sampled as in\n"
                "  training)\n"
                "  and prints mean episode length (with a 95% confidence half-width), success\n"
                "  rate, mean return (the keys of docs/training.md, \"Episode summaries\"), per\n"
                "  robot the mean step at which it reached its goal and\n"
                "  its share of being the last to (over solved episodes), and every episode\n"
                "  (with each robot's arrival step; not with --brief). RUN_DIR: the newest\n"
                "  checkpoint of an `fcmnet train` run. Message loss is the model's own unless\n"
                "  --loss-prob P replaces it; --order runs the channels in that order.\n"
                "  --robots N (2..16) runs a team of N robots: only for a nocomm model that\n"
                "  reads its own state (actor_input own_state, e.g. a learned teacher).\n"
                "  --teleport-prob: each goal's chance per step to jump to a new place (0: the\n"
                "  episodes' goals stay, as deploy mode's goal sets; episode e's starts and\n"
                "  goals do not depend on it).\n"
                "  Only the actor is used: actor-only files work.\n"
                "  --task smac (a run directory's options.yaml chooses by default) plays the\n"
                "  SMAC map --map (docs/smac.md): one greedy episode per copy, masked argmax\n"
                "  actions; the summary adds task, map, episode_limit, win_rate and\n"
                "  win_rate_ci95 (= success_rate: the episodes won).",
                &fcmnet::tools::runEval,
                {"brief"}});
