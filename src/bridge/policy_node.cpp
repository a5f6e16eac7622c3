#include "fcmnet/bridge/policy_node.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "fcmnet/Action.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/own_messages.h"
#include "fcmnet/bridge/settings_pin.h"
#include "fcmnet/bridge/team_queue.h"
#include "fcmnet/bridge/topic_setup.h"
#include "fcmnet/bridge/untrusted_text.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/core/weights_signing.h"

namespace fcmnet::bridge {

namespace {
/// Messages may arrive before this robot's own observation of their step; keep those that are at
/// most this many steps ahead (same episode) or at the start of the next episode.
constexpr uint64_t kMaxStepsAhead = 2;
constexpr size_t kMaxBuffered = 256;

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
  c.drop_outgoing_prob = o.drop_outgoing_prob;
  c.greedy = o.greedy;
  c.team_key = o.team_key;
  c.require_auth = o.require_auth;
  // In team_node the node tags a channel message itself, only when it leaves the process.
  c.tag_outgoing = !o.peers_in_process;
  // Peers live beside this robot's namespace: /robot_<i>/policy -> /robot_<j>/policy.
  const std::string prefix = teamPrefix(ns, o.index);
  for (int j = 0; j < o.robots; ++j)
    c.peer_caller_ids.push_back(
        peerCallerId(prefix, j, o.peer_node_name, o.peers_in_process, node_name));
  return c;
}

PolicyNode::PolicyNode(ros::NodeHandle nh, const PolicyNodeOptions& options)
    : nh_(nh),
      opt_(options),
      n_(options.robots),
      auth_(options.auth()),
      // Per sender: a step's n - 1 messages into this robot (in team_node all come from one
      // caller id) for the steps the protocol may buffer ahead, with room to spare; observations:
      // one a step.
      message_shares_(static_cast<size_t>(8 * options.robots)),
      observation_shares_(4),
      protocol_(policyProtocolOptions(nh.getNamespace(), ros::this_node::getName(), options)) {
  pinPolicySettings(nh.getNamespace(), opt_);  // a weakened setting after a respawn: refused
  for (const std::string& id : protocol_.peerCallerIds()) message_shares_.reserve(id);
  const std::string ns_prefix = teamPrefix(nh_.getNamespace(), opt_.index);
  if (!opt_.weights_topic.empty()) {
    // Relative names resolve in the team's namespace (where the trainer's fcmnet/weights is).
    const std::string topic =
        opt_.weights_topic[0] == '/' ? opt_.weights_topic : ns_prefix + opt_.weights_topic;
    ros::NodeHandle root("/");
    root.setCallbackQueue(&weights_queue_);
    weights_sub_ = root.subscribe(topic, 2, &PolicyNode::onWeights, this);
    weights_spinner_ = std::make_unique<ros::AsyncSpinner>(1, &weights_queue_);
    weights_spinner_->start();
    if (!opt_.weights_key)
      ROS_WARN(
          "policy %d: NO WEIGHTS PUBLIC KEY (~weights_public_key): weights on %s are not "
          "signature-checked; any node on the ROS graph can install its own (docs/security.md)",
          opt_.index, weights_sub_.getTopic().c_str());
    else
      ROS_INFO("policy %d: weights on %s must be signed (public key %s)", opt_.index,
               weights_sub_.getTopic().c_str(), opt_.weights_public_key.c_str());
  }
  if (!opt_.weights.empty() || opt_.init_seed >= 0) {
    ActorModel m = loadActorModel(opt_);
    std::lock_guard<std::mutex> lock(mutex_);
    protocol_.installModel(std::make_unique<ActorModel>(m.config(), m.params()), 0);
  } else {
    std::unique_lock<std::mutex> lock(mutex_);
    ROS_INFO("policy %d: waiting for weights on %s", opt_.index, weights_sub_.getTopic().c_str());
    // In slices, so that a shutdown (Ctrl-C) while waiting ends the node at once.
    const Clock::time_point until =
        Clock::now() + std::chrono::duration_cast<Clock::duration>(
                           std::chrono::duration<double>(opt_.wait_for_weights_s));
    while (!protocol_.hasModel() && ros::ok() && Clock::now() < until)
      cv_.wait_for(lock, std::chrono::milliseconds(100));
    if (!protocol_.hasModel())
      throw std::runtime_error("no valid weights on " + weights_sub_.getTopic() + " within " +
                               std::to_string(opt_.wait_for_weights_s) +
                               " s (~wait_for_weights_s)");
  }
  auth_.logStartup("policy " + std::to_string(opt_.index),
                   "channel messages, observations and actions are");
  // In team_node the robots start side by side, each advertising its peers' inboxes while they
  // subscribe to their own: one lock keeps roscpp from linking an inbox twice (topic_setup.h).
  std::unique_lock<std::mutex> topics(topicSetupMutex());
  ros::NodeHandle root("/");
  for (int j = 0; j < n_; ++j) {
    const std::string robot = ns_prefix + "robot_" + std::to_string(j);
    if (j == opt_.index) {
      inbox_pub_.emplace_back();
      continue;
    }
    inbox_pub_.push_back(root.advertise<fcmnet::ChannelMessage>(robot + "/fcmnet/inbox", 4 * n_));
  }
  ros::TransportHints fast = ros::TransportHints().tcpNoDelay();
  // Observations and channel messages are on the critical path: by default they are handled in
  // roscpp's poll thread as they are read, without a hand-off to a spinner thread (~callbacks).
  // The subscriptions always run in the receiving thread (no roscpp queue that a flood could
  // fill): inline, they do all the work there; with ~callbacks spinner / team a gate hands each
  // sender's messages to that queue within the sender's share (handoff.h).
  ros::NodeHandle fast_nh(nh_);
  fast_nh.setCallbackQueue(&inline_queue_);
  if (opt_.callbacks == CallbackMode::kSpinner) handoff_queue_ = ros::getGlobalCallbackQueue();
  if (opt_.callbacks == CallbackMode::kTeam) handoff_queue_ = teamCallbackQueue();
  if (handoff_queue_)
    inbox_sub_ = fast_nh.subscribe("fcmnet/inbox", 8 * n_, &PolicyNode::gateMessage, this, fast);
  else
    inbox_sub_ = fast_nh.subscribe("fcmnet/inbox", 8 * n_, &PolicyNode::onMessage, this, fast);
  step_pub_ = nh_.advertise<fcmnet::PolicyStep>("fcmnet/step", 1000);  // lockstep bursts
  topics.unlock();
  waitForPeers();
  // The action topic is advertised last: the world starts stepping once it sees it, so by then
  // this robot's links to its peers are up and its observation subscription is registered.
  if (handoff_queue_)
    obs_sub_ = fast_nh.subscribe("observation", 10, &PolicyNode::gateObservation, this, fast);
  else
    obs_sub_ = fast_nh.subscribe("observation", 10, &PolicyNode::onObservationTopic, this, fast);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    action_pub_ = nh_.advertise<fcmnet::Action>("action", 10);
  }
  deadline_thread_ = std::thread([this] { deadlineLoop(); });
  std::lock_guard<std::mutex> lock(mutex_);
  ROS_INFO("policy %d/%d: %s, message deadline %.1f ms per hop, weights version %u", opt_.index, n_,
           protocol_.model().config().describe().c_str(), 1e3 * opt_.message_deadline_s,
           protocol_.weightsVersion());
}

PolicyNode::~PolicyNode() {
  if (weights_spinner_) weights_spinner_->stop();
  weights_sub_.shutdown();
  obs_sub_.shutdown();
  inbox_sub_.shutdown();
  {
    // A callback still running in the poll thread holds mutex_; once stop_ is set, later ones
    // return at once.
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  // Handed-over messages not yet run (waits for one that is running).
  if (handoff_queue_) handoff_queue_->removeByID(reinterpret_cast<uint64_t>(this));
  cv_.notify_all();
  if (deadline_thread_.joinable()) deadline_thread_.join();
}

void PolicyNode::flushGateCounters() {
  if (!handoff_queue_) return;
  if (const uint64_t k = gate_unauthenticated_.exchange(0))
    protocol_.messageDropped(ChainCheck::kUnauthenticated, k);
  if (const uint64_t k = gate_stale_.exchange(0))
    protocol_.messageDropped(ChainCheck::kAccepted, k);
  const uint64_t om = gate_overflow_msgs_.exchange(0), oo = gate_overflow_obs_.exchange(0);
  if (om + oo) protocol_.overflowed(om, oo);
  if (const uint64_t k = gate_obs_unauthenticated_.exchange(0))
    protocol_.observationUnauthenticated(k);
  if (const uint64_t k = gate_obs_stale_.exchange(0)) protocol_.observationStale(k);
}

void PolicyNode::gateMessage(const ros::MessageEvent<const fcmnet::ChannelMessage>& event) {
  // roscpp's receiving thread (in team_node: a peer's publish, with its lock held): only this
  // gate's own lock; the protocol runs where the message is handed over.
  try {
    const fcmnet::ChannelMessage::ConstPtr in = event.getConstMessage();
    ChainMessage m = chainFromChannelMessage(*in, event.getPublisherName());
    const auto& peers = protocol_.peerCallerIds();  // fixed at construction
    const bool claims_peer = m.sender < peers.size() && m.caller_id == peers[m.sender];
    if (claims_peer && opt_.team_key) {
      // From a peer's caller id (which anyone can claim): its tag decides, here, so that a flood
      // of forgeries or replays never takes the peer's share. A peer's object handed over
      // in-process (team_node: own_messages.h) is authentic without a check.
      const bool own = ownMessage(in);
      const bool tagged = !m.mac.empty();
      const bool valid = own || (tagged && verifyChainMessage(*opt_.team_key, m));
      if (!own && !auth_.accepts(tagged, valid)) {
        ++gate_unauthenticated_;
        return;
      }
      m.tag_verified = valid;
      if (valid) {
        std::lock_guard<std::mutex> lock(gate_mutex_);
        if (!gate_replay_.accept(m.sender, m.episode, m.step, m.channel)) {
          ++gate_stale_;  // a repeat, or for a step before this robot's
          return;
        }
      }
    }
    // Messages from other caller ids go to the protocol too (it counts them as spoofed or
    // malformed), within their own senders' shares.
    std::string share;
    if (!message_shares_.take(m.caller_id, &share)) {
      ++gate_overflow_msgs_;
      return;
    }
    auto held = std::make_shared<ChainMessage>(std::move(m));
    postCallback(
        handoff_queue_, [this, held, share] { handleMessage(std::move(*held), share); },
        reinterpret_cast<uint64_t>(this));
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling a message: %s", opt_.index, e.what());
  }
}

void PolicyNode::handleMessage(ChainMessage&& m, const std::string& share) {
  message_shares_.give(share);
  try {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_) return;
    flushGateCounters();
    const std::string caller = m.caller_id;
    const uint16_t sender = m.sender;
    const ChainCheck check = protocol_.receive(std::move(m), decisions_);
    if (check.verdict != ChainCheck::kAccepted)
      ROS_WARN_THROTTLE(5.0, "policy %d: dropped message (sender %u, %s): %s", opt_.index, sender,
                        clipUntrusted(caller).c_str(), check.why.c_str());
    carryOut(decisions_);
  } catch (const std::exception& e) {
    decisions_.clear();
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling a message: %s", opt_.index, e.what());
  }
}

void PolicyNode::gateObservation(const ros::MessageEvent<const fcmnet::Observation>& event) {
  try {
    const fcmnet::Observation::ConstPtr msg = event.getConstMessage();
    if (opt_.team_key) {
      const bool own = ownMessage(msg);  // the world's, in-process
      if (!authenticObservation(auth_, *msg, own)) {
        ++gate_obs_unauthenticated_;
        return;
      }
      if (own || !msg->mac.empty()) {
        // Authentic observations are the world's, one per step in order: hand over only a newer
        // one (a replay is an older step's).
        std::lock_guard<std::mutex> lock(gate_mutex_);
        const bool newer = !gate_have_obs_ || msg->episode > gate_obs_episode_ ||
                           (msg->episode == gate_obs_episode_ && msg->step > gate_obs_step_);
        if (!newer) {
          ++gate_obs_stale_;
          return;
        }
        gate_have_obs_ = true;
        gate_obs_episode_ = msg->episode;
        gate_obs_step_ = msg->step;
      }
    }
    std::string share;
    if (!observation_shares_.take(event.getPublisherName(), &share)) {
      ++gate_overflow_obs_;
      return;
    }
    postCallback(
        handoff_queue_,
        [this, msg, share] {
          observation_shares_.give(share);
          onObservation(msg);
        },
        reinterpret_cast<uint64_t>(this));
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling an observation: %s", opt_.index, e.what());
  }
}

void PolicyNode::onObservationTopic(const ros::MessageEvent<const fcmnet::Observation>& event) {
  const fcmnet::Observation::ConstPtr msg = event.getConstMessage();
  if (!authenticObservation(auth_, *msg, ownMessage(msg))) {
    std::lock_guard<std::mutex> lock(mutex_);
    protocol_.observationUnauthenticated();
    ROS_WARN_THROTTLE(5.0, "policy %d: dropped unauthenticated observation (%s, step %u)",
                      opt_.index, clipUntrusted(event.getPublisherName()).c_str(), msg->step);
    return;
  }
  onObservation(msg);
}

void PolicyNode::waitForPeers() {
  int channels = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    channels = protocol_.channels();
  }
  if (channels == 0) return;
  const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(opt_.wait_for_peers_s);
  while (ros::ok() && ros::WallTime::now() < until) {
    bool all = true;
    for (int j = 0; j < n_; ++j)
      if (j != opt_.index) all = all && inbox_pub_[j].getNumSubscribers() > 0;
    if (all) return;
    ros::WallDuration(0.005).sleep();
  }
  for (int j = 0; j < n_; ++j)
    if (j != opt_.index && inbox_pub_[j].getNumSubscribers() == 0)
      ROS_WARN(
          "policy %d: robot %d's inbox has no subscriber after %.1f s; its messages from this "
          "robot will be lost until it comes up",
          opt_.index, j, opt_.wait_for_peers_s);
}

void PolicyNode::onWeights(const fcmnet::Weights::ConstPtr& msg) {
  // Own callback thread: validating and packing the weights does not delay the steps.
  try {
    if (opt_.weights_key) {
      // The signature first, on every message (so that each forged one is counted), before the
      // version decides anything: only a signed version can be newer.
      try {
        verifySignedWeightsMessage(*msg, *opt_.weights_key);
      } catch (const WeightsSignatureError& e) {
        std::lock_guard<std::mutex> lock(mutex_);
        protocol_.weightsOffered(msg->version);  // counted as received
        protocol_.weightsUnsigned();
        ROS_WARN_THROTTLE(5.0, "policy %d: dropped weights (keeping version %u): %s", opt_.index,
                          protocol_.weightsVersion(),
                          clipUntrusted(e.what(), kMaxUntrustedErrorChars).c_str());
        return;
      }
    }
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!protocol_.weightsOffered(msg->version)) return;  // not newer (e.g. a latched repeat)
    }
    WeightsFile w = weightsFromMessage(*msg);
    const ModelConfig config = effectivePolicyConfig(w.config, opt_);
    auto model = std::make_unique<ActorModel>(config, std::move(w.actor));
    std::lock_guard<std::mutex> lock(mutex_);
    std::string why;
    const uint32_t kept = protocol_.weightsVersion();
    switch (protocol_.offerModel(std::move(model), msg->version, &why)) {
      case ChainProtocol::Offer::kInstalled:
        cv_.notify_all();
        break;
      case ChainProtocol::Offer::kMismatch:  // counted by the protocol
        ROS_WARN_THROTTLE(5.0, "policy %d: rejected weights (keeping version %u): %s", opt_.index,
                          kept, clipUntrusted(why, kMaxUntrustedErrorChars).c_str());
        break;
      case ChainProtocol::Offer::kPending:  // at the end of the current step
      case ChainProtocol::Offer::kNotNewer:
        break;
    }
  } catch (const std::exception& e) {
    std::lock_guard<std::mutex> lock(mutex_);
    protocol_.weightsRejected();
    ROS_WARN_THROTTLE(5.0, "policy %d: rejected weights (keeping version %u): %s", opt_.index,
                      protocol_.weightsVersion(),
                      clipUntrusted(e.what(), kMaxUntrustedErrorChars).c_str());
  }
}

void PolicyNode::onMessage(const ros::MessageEvent<const fcmnet::ChannelMessage>& event) {
  try {
    const fcmnet::ChannelMessage::ConstPtr m = event.getConstMessage();
    ChainMessage c = chainFromChannelMessage(*m, event.getPublisherName());
    c.tag_verified = ownMessage(m);  // a peer's object, in-process
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_) return;
    const ChainCheck check = protocol_.receive(std::move(c), decisions_);
    if (check.verdict == ChainCheck::kMalformed)
      ROS_WARN_THROTTLE(5.0, "policy %d: dropped malformed message from %s: %s", opt_.index,
                        clipUntrusted(event.getPublisherName()).c_str(), check.why.c_str());
    else if (check.verdict == ChainCheck::kSpoofed)
      ROS_WARN_THROTTLE(5.0, "policy %d: dropped spoofed message: sender %u but published by %s",
                        opt_.index, m->sender, clipUntrusted(event.getPublisherName()).c_str());
    else if (check.verdict == ChainCheck::kUnauthenticated)
      ROS_WARN_THROTTLE(5.0, "policy %d: dropped unauthenticated message (sender %u, %s): %s",
                        opt_.index, m->sender, clipUntrusted(event.getPublisherName()).c_str(),
                        check.why.c_str());
    carryOut(decisions_);
  } catch (const std::exception& e) {
    decisions_.clear();
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling a message: %s", opt_.index, e.what());
  }
}

void PolicyNode::onObservation(const fcmnet::Observation::ConstPtr& msg) {
  try {
    const std::string why = validateObservation(*msg, n_, opt_.index);
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_ || !action_pub_) return;  // shutting down, or still starting up
    flushGateCounters();
    if (!why.empty()) {
      protocol_.observationMalformed();
      ROS_WARN_THROTTLE(5.0, "policy %d: dropped observation: %s", opt_.index, why.c_str());
      return;
    }
    protocol_.observe(msg->episode, msg->step, msg->data.data(), Clock::now(), decisions_);
    if (handoff_queue_ && opt_.team_key) {
      // The inbox gate's replay window follows this robot's steps.
      uint64_t e = 0;
      uint32_t st = 0;
      if (protocol_.referenceStep(&e, &st)) {
        std::lock_guard<std::mutex> gate(gate_mutex_);
        gate_replay_.advance(e, st);
      }
    }
    carryOut(decisions_);
    // The deadline thread sleeps until the earliest deadline it knew of, which is earlier than
    // this step's unless it had none (then it sleeps long): wake it only then, not on every step
    // (a thread wake per robot and step costs more than the step's cells on this machine).
    if (protocol_.nextDeadline() < armed_until_) cv_.notify_all();
  } catch (const std::exception& e) {
    decisions_.clear();
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling an observation: %s", opt_.index, e.what());
  }
}

void PolicyNode::carryOut(ChainProtocol::Decisions& d) {
  size_t sent = 0;
  auto sendUpTo = [&](size_t end) {
    for (; sent < end; ++sent) {
      ChainMessage& c = d.sends[sent];
      const int to = c.receiver;
      // team_node: the receiver recognises the object itself; the protocol leaves the tag to us,
      // for a reader outside the process (own_messages.h).
      auto msg = makeMessage<fcmnet::ChannelMessage>(ownHops());
      fillChannelMessage(std::move(c), ros::Time::now(), *msg);
      if (ownHops())
        publishTaggedWhenSerialized(
            inbox_pub_[to], msg,
            [key = opt_.team_key](fcmnet::ChannelMessage& m) { tagChannelMessage(*key, m); });
      else
        inbox_pub_[to].publish(msg);  // tagged by the protocol (with a key)
    }
  };
  for (const ChainProtocol::FinishedStep& f : d.finished) {
    sendUpTo(f.after_sends);
    const ros::Time stamp = ros::Time::now();
    if (f.publish_action) {
      // Shared pointers throughout: a subscriber in this process (team_node) gets it without a
      // copy, and the world there recognises the object and skips its check (own_messages.h).
      auto a = makeMessage<fcmnet::Action>(ownHops());
      a->header.stamp = stamp;
      a->episode = f.episode;
      a->step = f.step;
      a->robot = static_cast<uint16_t>(opt_.index);
      a->action = static_cast<uint8_t>(f.action);
      a->logits.assign(f.logits.begin(), f.logits.end());
      a->weights_version = f.weights_version;
      publishTeamMessage(action_pub_, a, opt_.team_key, ownHops(), tagAction);
    }
    auto s = boost::make_shared<fcmnet::PolicyStep>();
    fillPolicyStep(f, opt_.index, stamp,
                   std::chrono::duration<double>(Clock::now() - f.observed_at).count(), *s);
    step_pub_.publish(s);
    if (f.publish_action && step_callback_) step_callback_(*s);
  }
  sendUpTo(d.sends.size());
  d.clear();
}

void PolicyNode::deadlineLoop() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_) {
    Clock::time_point next = protocol_.nextDeadline();
    if (next == Clock::time_point::max()) next = Clock::now() + std::chrono::milliseconds(200);
    armed_until_ = next;
    cv_.wait_until(lock, next);
    armed_until_ = Clock::time_point::min();  // awake: it looks at the deadlines before sleeping
    if (stop_) break;
    try {
      flushGateCounters();
      protocol_.expire(Clock::now(), decisions_);
      carryOut(decisions_);
    } catch (const std::exception& e) {
      decisions_.clear();
      ROS_ERROR_THROTTLE(5.0, "policy %d: error at a deadline: %s", opt_.index, e.what());
    }
  }
}

}  // namespace fcmnet::bridge
