// policy_node's parameters (one table, PolicyNodeOptions::paramTable), the rules across them, and
// what they select: the weights a robot starts with and its chain protocol's options.
#include <stdexcept>

#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/core/weights_signing.h"
#include "fcmnet/smac/env.h"
#include "fcmnet/train/smac_world.h"

namespace fcmnet::bridge {

namespace {

/// A node name relative to a robot's namespace: parts of letters, digits and '_', each starting
/// with a letter, joined by single '/' (no leading or trailing '/', no '~').
bool isRelativeNodeName(const std::string& s) {
  bool part_start = true;
  for (const char ch : s) {
    const bool alpha = (ch >= 'a' && ch <= 'z') || (ch >= 'A' && ch <= 'Z');
    const bool digit = ch >= '0' && ch <= '9';
    if (ch == '/') {
      if (part_start) return false;
      part_start = true;
    } else if (part_start ? alpha : (alpha || digit || ch == '_')) {
      part_start = false;
    } else {
      return false;
    }
  }
  return !part_start;  // not empty, not ending in '/'
}
}  // namespace

std::string toString(CallbackMode m) {
  switch (m) {
    case CallbackMode::kInline:
      return "inline";
    case CallbackMode::kSpinner:
      return "spinner";
    case CallbackMode::kTeam:
      return "team";
  }
  throw std::invalid_argument("not a CallbackMode value: " + std::to_string(static_cast<int>(m)));
}

CallbackMode parseCallbackMode(std::string_view field, const std::string& s) {
  return parseEnumWord(field, s,
                       {CallbackMode::kInline, CallbackMode::kSpinner, CallbackMode::kTeam});
}

const ParamTable<PolicyNodeOptions>& PolicyNodeOptions::paramTable() {
  static const ParamTable<PolicyNodeOptions> table = [] {
    ParamTable<PolicyNodeOptions> t;
    t.choice("task", FCMNET_PARAM_FIELD(task), {"pathfinding", "smac"},
             "the task (the world's ~task): sizes ~init_seed's weights, checks the weights'");
    t.string("map", FCMNET_PARAM_FIELD(smac_map), "smac: the map (the world's ~map)");
    t.string("smac_data_dir", FCMNET_PARAM_FIELD(smac_data_dir),
             "smac: the directory of units.json and maps/ (the world's ~smac_data_dir)");
    t.integer("robots", FCMNET_PARAM_FIELD(robots), 2, 16, "team size (must match the weights)");
    t.integer("index", FCMNET_PARAM_FIELD(index), 0, 15, "this robot (< ~robots)").required();
    t.string("weights", FCMNET_PARAM_FIELD(weights), "weight file, full or actor-only");
    t.integer("init_seed", FCMNET_PARAM_FIELD(init_seed), -1, INT32_MAX,
              "without ~weights: freshly initialised weights from this seed (testing); -1: none");
    t.topicOrFlag("weights_topic", FCMNET_PARAM_FIELD(weights_topic), "fcmnet/weights",
                  "follow the trainer's weights on this topic (true: fcmnet/weights)");
    t.real("wait_for_weights_s", FCMNET_PARAM_FIELD(wait_for_weights_s), 0.0, 3600.0,
           "with only ~weights_topic: wait this long for the first weights [s]");
    t.enumChoice("variant", FCMNET_PARAM_FIELD(variant), {Variant::kFcmnet, Variant::kNocomm},
                 "with ~init_seed: the variant of the initialised weights");
    t.integer("bits", FCMNET_PARAM_FIELD(bits), 0, 64,
              "with ~init_seed: the message bits of the initialised weights (0: real-valued)");
    t.enumChoice("order", FCMNET_PARAM_FIELD(order), {MessageOrder::kFixed, MessageOrder::kRandom},
                 "override the weights' channel order (\"\": keep it)");
    t.real("loss_prob", FCMNET_PARAM_FIELD(loss_prob), -1.0, 1.0,
           "override the weights' message-loss probability (< 0: keep it)");
    t.enumChoice("binarizer", FCMNET_PARAM_FIELD(binarizer),
                 {Binarizer::kSign, Binarizer::kStochastic},
                 "binarized weights: override their binarizer (\"\": keep it)");
    t.real("drop_outgoing_prob", FCMNET_PARAM_FIELD(drop_outgoing_prob), 0.0, 1.0,
           "fault injection: fail to send each message with this probability");
    t.integer("seed", FCMNET_PARAM_FIELD(seed), 0, INT32_MAX,
              "step-key seed (random order, loss, sampling): the same on every robot");
    t.real("message_deadline_s", FCMNET_PARAM_FIELD(message_deadline_s), 1e-5, 10.0,
           "deadline per chain position [s]");
    t.integer("resync_after", FCMNET_PARAM_FIELD(resync_after), 2, 1000,
              "out-of-window observations in a row (each following the one before) that "
              "re-sync the robot to them: a restarted world");
    t.real("wait_for_peers_s", FCMNET_PARAM_FIELD(wait_for_peers_s), 0.0, 600.0,
           "at start, wait for the peers' inboxes [s]");
    t.enumChoice("callbacks", FCMNET_PARAM_FIELD(callbacks),
                 {CallbackMode::kInline, CallbackMode::kSpinner, CallbackMode::kTeam},
                 "where observations and channel messages are handled");
    t.boolean("greedy", FCMNET_PARAM_FIELD(greedy), "argmax actions; false samples");
    t.string("peer_node_name", FCMNET_PARAM_FIELD(peer_node_name),
             "peers are /robot_<j>/<name> (the spoof check)");
    t.string("weights_public_key", FCMNET_PARAM_FIELD(weights_public_key),
             "with ~weights_topic: weights must be signed under this public key file");
    teamAuthParamRows(t, FCMNET_PARAM_SELF);
    return t;
  }();
  return table;
}

namespace {
// The rules across policy_node's parameters, in the order fromParams checks them.

void checkIndexInTeam(const PolicyNodeOptions& o) {
  if (o.index >= o.robots)
    throw std::invalid_argument("parameter ~index = " + std::to_string(o.index) +
                                " is invalid: must be < ~robots = " + std::to_string(o.robots));
}

/// One of ~weights, ~init_seed >= 0 and ~weights_topic gives the weights.
void checkWeightsSource(const PolicyNodeOptions& o) {
  if (o.weights.empty() && o.init_seed < 0 && o.weights_topic.empty())
    throw std::invalid_argument(
        "parameter ~weights is not set: give a weight file (~weights), ~weights_topic to follow "
        "the trainer, or ~init_seed >= 0 for freshly initialised weights (testing)");
}

/// ~init_seed, ~variant and ~bits describe freshly initialised weights: given with a weight file
/// (which brings its own model), or ~variant and ~bits without ~init_seed, they would be ignored,
/// so they are an error ("given" = set on the parameter server, whatever the value).
void checkInitParameters(ParamReader& p, const PolicyNodeOptions& o) {
  if (!o.weights.empty()) {
    const std::string file = "conflicts with ~weights = '" + o.weights + "': ";
    if (p.has("init_seed"))
      p.fail("init_seed", std::to_string(o.init_seed),
             file +
                 "~init_seed initialises fresh weights when there is no weight file; give one "
                 "of them");
    if (p.has("variant"))
      p.fail("variant", "'" + toString(o.variant) + "'",
             file +
                 "~variant describes weights initialised from ~init_seed; the weight "
                 "file has its own variant (remove ~variant)");
    if (p.has("bits"))
      p.fail("bits", std::to_string(o.bits),
             file +
                 "~bits describes weights initialised from ~init_seed; the weight "
                 "file has its own message bits (remove ~bits)");
  } else if (o.init_seed < 0) {
    const std::string why =
        " describes weights initialised from ~init_seed, which is not set: the weights from "
        "~weights_topic have their own (remove it, or set ~init_seed >= 0)";
    if (p.has("variant")) p.fail("variant", "'" + toString(o.variant) + "'", "~variant" + why);
    if (p.has("bits")) p.fail("bits", std::to_string(o.bits), "~bits" + why);
  }
}

/// The wait for the first weights happens only when the topic is the one source of weights.
void checkWaitForWeights(ParamReader& p, const PolicyNodeOptions& o) {
  if (p.has("wait_for_weights_s") &&
      (!o.weights.empty() || o.init_seed >= 0 || o.weights_topic.empty()))
    p.fail("wait_for_weights_s", PolicyNodeOptions::paramTable().row("wait_for_weights_s").value(o),
           std::string("bounds the wait for the first weights from ~weights_topic, which happens "
                       "only without ~weights and ~init_seed; here ") +
               (!o.weights.empty() ? "~weights gives them"
                : o.init_seed >= 0 ? "~init_seed gives them"
                                   : "~weights_topic is off") +
               " (remove ~wait_for_weights_s)");
}

/// The spoof check expects each peer's caller id to be /robot_<j>/<name>: a malformed name would
/// make this robot drop every legitimate message.
void checkPeerNodeName(ParamReader& p, const PolicyNodeOptions& o) {
  if (!isRelativeNodeName(o.peer_node_name))
    p.fail("peer_node_name", "'" + o.peer_node_name + "'",
           "the peers' node name under /robot_<j>/ (default policy): letters, digits and _, "
           "starting with a letter; '/' only between parts");
}

/// A SMAC team: the map loads, ~robots is its agent count; its sizes are kept for the weights.
void loadSmacSizes(ParamReader& p, PolicyNodeOptions& o) {
  if (!o.isSmac()) return;
  if (o.smac_data_dir.empty())
    p.fail("smac_data_dir", "''",
           "the directory of units.json and maps/ with ~task smac (team.launch passes the "
           "package's config/smac)");
  smac::Sizes z;
  try {
    z = smac::sizesOf(train::loadSmacMap(o.smac_data_dir, o.smac_map).map);
  } catch (const std::invalid_argument& e) {
    p.fail("map", o.smac_map, std::string("a map file under ~smac_data_dir (") + e.what() + ")");
  }
  if (o.robots != z.n_agents)
    p.fail("robots", std::to_string(o.robots),
           std::to_string(z.n_agents) + " (the agents of ~map " + o.smac_map + ")");
  o.task_obs_dim = z.obs_dim;
  // The trainer's critic input (smac.critic_own_obs, its default): own observation, then state.
  o.task_state_dim = z.state_dim + z.obs_dim;
  o.task_num_actions = z.n_actions;
}

/// Signed weights (docs/security.md): weights from ~weights_topic must be signed under this key,
/// read here.
void readWeightsPublicKey(ParamReader& p, PolicyNodeOptions& o) {
  if (o.weights_public_key.empty()) return;
  if (o.weights_topic.empty())
    p.fail("weights_public_key", "'" + o.weights_public_key + "'",
           "checks the weights from ~weights_topic, which is off: set ~weights_topic, or "
           "remove ~weights_public_key");
  try {
    o.weights_key =
        std::make_shared<const WeightsPublicKey>(loadWeightsPublicKey(o.weights_public_key));
  } catch (const WeightsKeyError& e) {
    p.fail("weights_public_key", "'" + o.weights_public_key + "'", e.what());
  }
}
}  // namespace

PolicyNodeOptions PolicyNodeOptions::fromParams(ParamReader& p) {
  PolicyNodeOptions o;
  paramTable().read(p, o);
  checkIndexInTeam(o);
  checkWeightsSource(o);
  checkInitParameters(p, o);
  checkWaitForWeights(p, o);
  checkPeerNodeName(p, o);
  loadSmacSizes(p, o);
  readWeightsPublicKey(p, o);
  TeamAuthOptions auth = o.auth();
  auth.check(p);
  o.team_key = auth.team_key;
  p.finish();
  return o;
}

TeamAuthOptions PolicyNodeOptions::auth() const {
  TeamAuthOptions a;
  a.team_key_file = team_key_file;
  a.make_team_key = make_team_key;
  a.require_auth = require_auth;
  a.team_key = team_key;
  return a;
}

ModelConfig effectivePolicyConfig(ModelConfig config, const PolicyNodeOptions& o) {
  if (config.num_agents != o.robots)
    throw std::invalid_argument("parameter ~robots = " + std::to_string(o.robots) +
                                " does not match the weights, which are for " +
                                std::to_string(config.num_agents) + " robots");
  if (o.isSmac() && (config.obsDim() != o.task_obs_dim || config.num_actions != o.task_num_actions))
    throw std::invalid_argument(
        "parameter ~map = " + o.smac_map + " does not match the weights: the map has " +
        std::to_string(o.task_obs_dim) + " observation values and " +
        std::to_string(o.task_num_actions) + " actions, the weights " +
        std::to_string(config.obsDim()) + " and " + std::to_string(config.num_actions) +
        " (weights of a run on this map: task smac, smac.map " + o.smac_map + ")");
  if (config.variant == Variant::kCommnet)
    throw std::invalid_argument(
        "the commnet variant's communication is not a chain of messages: run it centrally "
        "(fcmnet eval), not as a ROS team");
  if (o.order) config.order = *o.order;
  if (o.loss_prob >= 0.0) {
    if (o.loss_prob >= 1.0 && o.loss_prob != 1.0)
      throw std::invalid_argument("parameter ~loss_prob must be in [0, 1]");
    config.loss_prob = o.loss_prob;
  }
  if (o.binarizer) {
    config.binarizer = *o.binarizer;
    try {
      config.validate();  // a real-valued model has nothing to binarize
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("parameter ~binarizer = " + toString(*o.binarizer) +
                                  " is invalid for these weights: " + e.what());
    }
  }
  return config;
}

ActorModel loadActorModel(const PolicyNodeOptions& o) {
  ModelConfig config;
  Parameters<float> actor;
  if (!o.weights.empty()) {
    WeightsFile w = loadWeights(o.weights);
    if (!w.integrity_note.empty())
      ROS_INFO("policy: %s: %s", o.weights.c_str(), w.integrity_note.c_str());
    config = w.config;
    actor = std::move(w.actor);
  } else {
    config.variant = o.variant;
    config.num_agents = o.robots;
    config.bits = o.bits;
    if (o.isSmac()) {
      config.num_actions = o.task_num_actions;
      config.task_obs_dim = o.task_obs_dim;
      config.task_state_dim = o.task_state_dim;
    }
    config.validate();
    const NetworkSpec spec = actorSpec(config);
    actor = Parameters<float>(spec.layout());
    initParameters(spec, actor, static_cast<uint64_t>(o.init_seed));
  }
  return ActorModel(effectivePolicyConfig(config, o), std::move(actor));
}

ChainProtocolOptions policyProtocolOptions(const std::string& ns, const std::string& node_name,
                                           const PolicyNodeOptions& o) {
  ChainProtocolOptions c;
  c.index = o.index;
  c.robots = o.robots;
  c.seed = o.seed;
  c.message_deadline_s = o.message_deadline_s;
  c.resync_after = static_cast<uint32_t>(o.resync_after);
  c.drop_outgoing_prob = o.drop_outgoing_prob;
  c.greedy = o.greedy;
  c.team_key = o.team_key;
  c.require_auth = o.require_auth;
  // In team_node the node tags a channel message itself, only when it leaves the process.
  c.tag_outgoing = !o.peers_in_process;
  // Peers live beside this robot's namespace: /robot_<i>/policy -> /robot_<j>/policy.
  const std::string prefix = teamPrefix(ns, o.index);
  c.team_namespace = prefix;  // in every tag (docs/security.md, "Runs")
  for (int j = 0; j < o.robots; ++j)
    c.peer_caller_ids.push_back(
        peerCallerId(prefix, j, o.peer_node_name, o.peers_in_process, node_name));
  return c;
}
}  // namespace fcmnet::bridge
