// world_node's parameters (one table, WorldNodeOptions::paramTable), the rules across them, and
// what they select: the task's stepper (the arena or a SMAC map).
#include "fcmnet/bridge/world_node.h"

namespace fcmnet::bridge {

const ParamTable<WorldNodeOptions>& WorldNodeOptions::paramTable() {
  static const ParamTable<WorldNodeOptions> table = [] {
    ParamTable<WorldNodeOptions> t;
    t.choice("task", FCMNET_PARAM_FIELD(task), {"pathfinding", "smac"},
             "the task: the path-finding arena or a SMAC map (docs/smac.md)");
    t.string("map", FCMNET_PARAM_FIELD(smac_map), "smac: the map (config/smac/maps/<map>.json)");
    t.string(
        "smac_data_dir", FCMNET_PARAM_FIELD(smac_data_dir),
        "smac: the directory of units.json and maps/ (team.launch: the package's config/smac)");
    t.integer("robots", FCMNET_PARAM_FIELD(arena.num_agents), 2, 16,
              "team size n (smac: the map's agent count)");
    t.choice("preset", FCMNET_PARAM_FIELD(arena.preset), {"reference", "bullet_contacts"},
             "arena preset");
    t.integer("max_steps", FCMNET_PARAM_FIELD(arena.max_steps), 1, 1000000,
              "episode time limit [steps]");
    t.real("success_radius_m", FCMNET_PARAM_FIELD(arena.success_radius_m), 1e-3, 10.0,
           "success when every robot is this close to its goal [m]");
    t.real("goal_teleport_prob", FCMNET_PARAM_FIELD(arena.goal_teleport_prob), 0.0, 1.0,
           "per goal and step");
    t.boolean("walls", FCMNET_PARAM_FIELD(arena.walls), "bullet_contacts only: static walls");
    t.integer("seed", FCMNET_PARAM_FIELD(seed), 0, INT32_MAX, "arena seed");
    t.real("rate_hz", FCMNET_PARAM_FIELD(rate_hz), 0.0, 10000.0,
           "0: lockstep; else a fixed control rate [Hz]");
    t.real("max_rate_hz", FCMNET_PARAM_FIELD(max_rate_hz), 0.0, 100000.0,
           "lockstep only: start a step at most this often, wall clock (0: no cap) [Hz]");
    t.real("deadline_s", FCMNET_PARAM_FIELD(deadline_s), 1e-4, 60.0,
           "wait at most this long for a step's actions [s]");
    t.real("wait_for_robots_s", FCMNET_PARAM_FIELD(wait_for_robots_s), 0.0, 600.0,
           "at start, wait this long for all robots to connect [s]");
    t.integer("max_episodes", FCMNET_PARAM_FIELD(max_episodes), 0, INT32_MAX,
              "exit after this many episodes (0: forever)");
    t.string("world_frame", FCMNET_PARAM_FIELD(world_frame), "fixed frame (not empty)");
    t.boolean("publish_markers", FCMNET_PARAM_FIELD(publish_markers), "markers for rviz");
    t.real("marker_rate_hz", FCMNET_PARAM_FIELD(marker_rate_hz), 0.0, 10000.0,
           "markers at most this often, wall clock (0: every step) [Hz]");
    teamAuthParamRows(t, FCMNET_PARAM_FIELD(auth));
    t.boolean("enable_services", FCMNET_PARAM_FIELD(enable_services),
              "offer ~pause and ~reset (unauthenticated)");
    return t;
  }();
  return table;
}

namespace {
// The rules across world_node's parameters.

void checkWorldFrame(const WorldNodeOptions& o) {
  if (o.world_frame.empty())
    throw std::invalid_argument("parameter ~world_frame must not be empty");
}

/// A fixed rate already paces the world; the cap is for lockstep.
void checkRateCap(ParamReader& p, const WorldNodeOptions& o) {
  if (o.rate_hz > 0 && o.max_rate_hz > 0)
    p.fail(
        "max_rate_hz", WorldNodeOptions::paramTable().row("max_rate_hz").value(o),
        "0 when ~rate_hz is set (a fixed rate already paces the world; the cap is for lockstep)");
}

/// A SMAC world: the map loads, and ~robots is its agent count.
void loadSmac(ParamReader& p, WorldNodeOptions& o) {
  if (!o.isSmac()) return;
  if (o.smac_data_dir.empty())
    p.fail("smac_data_dir", "''",
           "the directory of units.json and maps/ with ~task smac (team.launch passes the "
           "package's config/smac)");
  try {
    o.smac = std::make_shared<train::SmacMapData>(train::loadSmacMap(o.smac_data_dir, o.smac_map));
  } catch (const std::invalid_argument& e) {
    p.fail("map", o.smac_map, std::string("a map file under ~smac_data_dir (") + e.what() + ")");
  }
  if (o.arena.num_agents != o.smac->map.num_agents)
    p.fail("robots", std::to_string(o.arena.num_agents),
           std::to_string(o.smac->map.num_agents) + " (the agents of ~map " + o.smac_map + ")");
}
}  // namespace

WorldNodeOptions WorldNodeOptions::fromParams(ParamReader& p) {
  WorldNodeOptions o;
  paramTable().read(p, o);
  checkWorldFrame(o);
  o.auth.check(p);
  p.finish();
  checkRateCap(p, o);
  o.arena.validate();
  loadSmac(p, o);
  return o;
}

std::unique_ptr<sim::SteppedWorld> WorldNodeOptions::makeWorld() const {
  if (!isSmac()) return std::make_unique<sim::WorldStepper>(stepper());
  if (!smac) throw std::invalid_argument("world: ~task smac without a loaded map");
  train::SmacWorldOptions s;
  s.seed = seed;
  s.rate_hz = rate_hz;
  s.max_rate_hz = max_rate_hz;
  s.deadline_s = deadline_s;
  s.max_episodes = max_episodes;
  return std::make_unique<train::SmacWorldStepper>(*smac, s);
}

sim::WorldStepperOptions WorldNodeOptions::stepper() const {
  sim::WorldStepperOptions s;
  s.arena = arena;
  s.seed = seed;
  s.rate_hz = rate_hz;
  s.max_rate_hz = max_rate_hz;
  s.deadline_s = deadline_s;
  s.max_episodes = max_episodes;
  return s;
}

}  // namespace fcmnet::bridge
