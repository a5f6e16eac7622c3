// The tasks a run can train on (train/task.h): the path-finding arenas (sim::VecArena) and the
// micromanagement maps (SmacTask), made from a run's options.
#include "fcmnet/train/task.h"

#include <fstream>

#include "fcmnet/sim/oracle.h"
#include "fcmnet/sim/vec_arena.h"
#include "fcmnet/smac/data.h"
#include "fcmnet/train/run_config.h"
#include "fcmnet/train/smac_task.h"

namespace fcmnet::train {

namespace {

/// The path-finding arenas as a Task: every call forwards to the VecArena, so a run through the
/// interface is the run without it, bit for bit (every action is always available, every robot
/// always acts).
class ArenaTask final : public Task {
 public:
  ArenaTask(const sim::ArenaOptions& a, int envs, uint64_t seed)
      : vec_(a, envs, seed, 1), limit_(a.max_steps) {}
  std::string name() const override { return "pathfinding"; }
  int envs() const override { return vec_.size(); }
  int agents() const override { return vec_.numAgents(); }
  int obsDim() const override { return vec_.obsDim(); }
  int stateDim() const override { return vec_.stateDim(); }
  int numActions() const override { return sim::kNumActions; }
  int episodeLimit() const override { return limit_; }
  const float* observations() const override { return vec_.observations(); }
  const float* states() const override { return vec_.states(); }
  const uint8_t* availActions() const override { return nullptr; }
  const uint8_t* alive() const override { return nullptr; }
  void step(const int* actions) override {
    vec_.step(actions);
    finished_.clear();
    for (const auto& r : vec_.finished())
      finished_.push_back({r.arena, r.length, r.success, !r.success, r.mean_return});
  }
  const float* rewards() const override { return vec_.rewards(); }
  const uint8_t* dones() const override { return vec_.dones(); }
  const uint8_t* timeouts() const override { return vec_.timeouts(); }
  const float* terminalStates() const override { return vec_.terminalStates(); }
  const std::vector<TaskEpisode>& finished() const override { return finished_; }
  uint64_t episodeId(int e) const override { return vec_.episodeId(e); }
  int stepCount(int e) const override { return vec_.stepCount(e); }
  bool expertActions(int e, int32_t* out) const override {
    sim::oracleActions(vec_.arena(e), out);
    return true;
  }
  double squaredGoalDistance(int e, int i) const override {
    return vec_.arena(e).squaredDistance(i);
  }
  const sim::VecArena* vecArena() const override { return &vec_; }
  std::string saveState() const override { return vec_.saveState(); }
  void restoreState(const std::string& bytes) override {
    vec_.restoreState(bytes);
    finished_.clear();
  }

 private:
  sim::VecArena vec_;
  int limit_;
  std::vector<TaskEpisode> finished_;
};

/// The units and the map of a SMAC run, with errors naming the option.
struct SmacData {
  smac::UnitCatalog units;
  smac::MapSpec map;
};

SmacData loadSmac(const TrainOptions& o) {
  const std::string path = smac::mapPath(o.smac.data_dir, o.smac.map);
  if (!std::ifstream(path)) {
    std::string known;
    for (const auto& m : smac::paperMaps()) known += (known.empty() ? "" : " | ") + m;
    throw ConfigError("smac.map = '" + o.smac.map + "': no map file " + path +
                      " (smac.data_dir = '" + o.smac.data_dir + "'); the paper's maps: " + known);
  }
  try {
    SmacData d;
    d.units = smac::loadUnits(o.smac.data_dir + "/units.json");
    d.map = smac::loadMap(path, d.units);
    return d;
  } catch (const smac::DataError& e) {
    throw ConfigError(std::string("smac.map = '") + o.smac.map + "': " + e.what());
  }
}

void checkAgents(const TrainOptions& o, int agents) {
  if (o.model.num_agents != agents)
    throw ConfigError("model.num_agents = " + std::to_string(o.model.num_agents) +
                      ": smac.map = '" + o.smac.map + "' has " + std::to_string(agents) +
                      " agents; set model.num_agents = " + std::to_string(agents));
}

}  // namespace

std::unique_ptr<Task> makeArenaTask(const sim::ArenaOptions& arena, int envs, uint64_t seed) {
  return std::make_unique<ArenaTask>(arena, envs, seed);
}

std::unique_ptr<Task> makeTask(const TrainOptions& opts, int envs, uint64_t seed,
                               double success_radius_m) {
  if (opts.task == TaskKind::kPathfinding)
    return makeArenaTask(arenaOptionsFrom(opts, success_radius_m), envs, seed);
  const SmacData d = loadSmac(opts);
  checkAgents(opts, d.map.num_agents);
  return std::make_unique<SmacTask>(d.map, d.units, envs, seed, opts.smac.critic_own_obs);
}

TaskSizes taskSizes(const TrainOptions& opts) {
  TaskSizes s;
  if (opts.task == TaskKind::kPathfinding) {
    const int n = opts.model.num_agents;
    s.agents = n;
    ModelConfig c;
    c.num_agents = n;
    s.obs_dim = c.obsDim();
    s.state_dim = c.stateDim();
    s.num_actions = sim::kNumActions;
    s.episode_limit = opts.arena.max_steps;
    return s;
  }
  const SmacData d = loadSmac(opts);
  const smac::Sizes z = smac::sizesOf(d.map);
  checkAgents(opts, z.n_agents);
  s.agents = z.n_agents;
  s.obs_dim = z.obs_dim;
  s.state_dim = z.state_dim + (opts.smac.critic_own_obs ? z.obs_dim : 0);
  s.num_actions = z.n_actions;
  s.episode_limit = d.map.episode_limit;
  s.masks = true;
  return s;
}

}  // namespace fcmnet::train
