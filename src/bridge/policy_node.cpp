#include "fcmnet/bridge/policy_node.h"

#include <algorithm>
#include <cmath>

#include "fcmnet/Action.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/team_queue.h"
#include "fcmnet/bridge/untrusted_text.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/weights_file.h"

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

PolicyNodeOptions PolicyNodeOptions::fromParams(ParamReader& p) {
  PolicyNodeOptions o;
  o.robots = static_cast<int>(p.integer("robots", 5, 2, 16));
  if (!p.has("index")) p.requiredStr("index");
  o.index = static_cast<int>(p.integer("index", 0, 0, 15));
  if (o.index >= o.robots)
    throw std::invalid_argument("parameter ~index = " + std::to_string(o.index) +
                                " is invalid: must be < ~robots = " + std::to_string(o.robots));
  o.weights = p.str("weights", "");
  o.init_seed = p.integer("init_seed", -1, -1, INT32_MAX);
  o.weights_topic = p.topicOrFlag("weights_topic", "fcmnet/weights");
  o.wait_for_weights_s = p.real("wait_for_weights_s", 60.0, 0.0, 3600.0);
  if (o.weights.empty() && o.init_seed < 0 && o.weights_topic.empty())
    throw std::invalid_argument(
        "parameter ~weights is not set: give a weight file (~weights), ~weights_topic to follow "
        "the trainer, or ~init_seed >= 0 for freshly initialised weights (testing)");
  o.variant = p.str("variant", "fcmnet", {"fcmnet", "nocomm"});
  o.bits = static_cast<int>(p.integer("bits", 0, 0, 64));
  // ~init_seed, ~variant and ~bits describe freshly initialised weights: given with a weight file
  // (which brings its own model) they would be ignored, so they are an error ("given" = set on
  // the parameter server, whatever the value).
  if (!o.weights.empty()) {
    const std::string file = "conflicts with ~weights = '" + o.weights + "': ";
    if (p.has("init_seed"))
      p.fail("init_seed", std::to_string(o.init_seed),
             file +
                 "~init_seed initialises fresh weights when there is no weight file; give one "
                 "of them");
    if (p.has("variant"))
      p.fail("variant", "'" + o.variant + "'",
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
    if (p.has("variant")) p.fail("variant", "'" + o.variant + "'", "~variant" + why);
    if (p.has("bits")) p.fail("bits", std::to_string(o.bits), "~bits" + why);
  }
  o.order = p.str("order", "", {"", "fixed", "random"});
  o.loss_prob = p.real("loss_prob", -1.0, -1.0, 1.0);
  o.binarizer = p.str("binarizer", "", {"", "sign", "stochastic"});
  o.drop_outgoing_prob = p.real("drop_outgoing_prob", 0.0, 0.0, 1.0);
  o.seed = static_cast<uint64_t>(p.integer("seed", 0, 0, INT32_MAX));
  o.message_deadline_s = p.real("message_deadline_s", 0.02, 1e-5, 10.0);
  o.wait_for_peers_s = p.real("wait_for_peers_s", 10.0, 0.0, 600.0);
  o.callbacks = p.str("callbacks", o.callbacks, {"inline", "spinner", "team"});
  o.greedy = p.boolean("greedy", true);
  o.peer_node_name = p.str("peer_node_name", "policy");
  // The spoof check expects each peer's caller id to be /robot_<j>/<name>: a malformed name would
  // make this robot drop every legitimate message.
  if (!isRelativeNodeName(o.peer_node_name))
    p.fail("peer_node_name", "'" + o.peer_node_name + "'",
           "the peers' node name under /robot_<j>/ (default policy): letters, digits and _, "
           "starting with a letter; '/' only between parts");
  p.finish();
  return o;
}

ModelConfig effectivePolicyConfig(ModelConfig config, const PolicyNodeOptions& o) {
  if (config.num_agents != o.robots)
    throw std::invalid_argument("parameter ~robots = " + std::to_string(o.robots) +
                                " does not match the weights, which are for " +
                                std::to_string(config.num_agents) + " robots");
  if (config.variant == "commnet")
    throw std::invalid_argument(
        "the commnet variant's communication is not a chain of messages: run it centrally "
        "(fcmnet eval), not as a ROS team");
  if (!o.order.empty()) config.order = o.order;
  if (o.loss_prob >= 0.0) {
    if (o.loss_prob >= 1.0 && o.loss_prob != 1.0)
      throw std::invalid_argument("parameter ~loss_prob must be in [0, 1]");
    config.loss_prob = o.loss_prob;
  }
  if (!o.binarizer.empty()) {
    config.binarizer = o.binarizer;
    try {
      config.validate();  // a real-valued model has nothing to binarize
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("parameter ~binarizer = " + o.binarizer +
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

PolicyNode::PolicyNode(ros::NodeHandle nh, const PolicyNodeOptions& options)
    : nh_(nh),
      opt_(options),
      n_(options.robots),
      deadline_(n_),
      status_(n_),
      pred_(n_),
      drop_rng_(counterHash(options.seed, 0x64726f70ULL, static_cast<uint64_t>(options.index))),
      order_tmp_(n_),
      chain_tmp_(n_) {
  // Peers live beside this robot's namespace: /robot_<i>/policy -> /robot_<j>/policy.
  std::string ns = nh_.getNamespace();  // e.g. "/robot_2" (also in team_node)
  const std::string mine = "robot_" + std::to_string(opt_.index);
  if (ns.size() >= mine.size() && ns.compare(ns.size() - mine.size(), mine.size(), mine) == 0)
    ns_prefix_ = ns.substr(0, ns.size() - mine.size());
  else
    ns_prefix_ = "/";
  if (ns_prefix_.empty() || ns_prefix_.back() != '/') ns_prefix_ += '/';
  if (!opt_.weights_topic.empty()) {
    // Relative names resolve in the team's namespace (where the trainer's fcmnet/weights is).
    const std::string topic =
        opt_.weights_topic[0] == '/' ? opt_.weights_topic : ns_prefix_ + opt_.weights_topic;
    ros::NodeHandle root("/");
    root.setCallbackQueue(&weights_queue_);
    weights_sub_ = root.subscribe(topic, 2, &PolicyNode::onWeights, this);
    weights_spinner_ = std::make_unique<ros::AsyncSpinner>(1, &weights_queue_);
    weights_spinner_->start();
  }
  if (!opt_.weights.empty() || opt_.init_seed >= 0) {
    ActorModel m = loadActorModel(opt_);
    std::lock_guard<std::mutex> lock(mutex_);
    installModel(std::make_unique<ActorModel>(m.config(), m.params()), 0);
  } else {
    std::unique_lock<std::mutex> lock(mutex_);
    ROS_INFO("policy %d: waiting for weights on %s", opt_.index, weights_sub_.getTopic().c_str());
    // In slices, so that a shutdown (Ctrl-C) while waiting ends the node at once.
    const Clock::time_point until =
        Clock::now() + std::chrono::duration_cast<Clock::duration>(
                           std::chrono::duration<double>(opt_.wait_for_weights_s));
    while (!model_ && ros::ok() && Clock::now() < until)
      cv_.wait_for(lock, std::chrono::milliseconds(100));
    if (!model_)
      throw std::runtime_error("no valid weights on " + weights_sub_.getTopic() + " within " +
                               std::to_string(opt_.wait_for_weights_s) +
                               " s (~wait_for_weights_s)");
  }
  channels_ = model_->spec().numChannels();
  H_ = model_->config().hidden;
  bits_ = model_->config().bits;
  ros::NodeHandle root("/");
  for (int j = 0; j < n_; ++j) {
    const std::string robot = ns_prefix_ + "robot_" + std::to_string(j);
    peer_names_.push_back(opt_.peers_in_process ? ros::this_node::getName()
                                                : robot + "/" + opt_.peer_node_name);
    if (j == opt_.index) {
      inbox_pub_.emplace_back();
      continue;
    }
    inbox_pub_.push_back(root.advertise<fcmnet::ChannelMessage>(robot + "/fcmnet/inbox", 4 * n_));
  }
  ros::TransportHints fast = ros::TransportHints().tcpNoDelay();
  // Observations and channel messages are on the critical path: by default they are handled in
  // roscpp's poll thread as they are read, without a hand-off to a spinner thread (~callbacks).
  ros::NodeHandle fast_nh(nh_);
  if (opt_.callbacks == "inline") fast_nh.setCallbackQueue(&inline_queue_);
  if (opt_.callbacks == "team") fast_nh.setCallbackQueue(teamCallbackQueue());
  inbox_sub_ = fast_nh.subscribe("fcmnet/inbox", 8 * n_, &PolicyNode::onMessage, this, fast);
  step_pub_ = nh_.advertise<fcmnet::PolicyStep>("fcmnet/step", 1000);  // lockstep bursts
  waitForPeers();
  // The action topic is advertised last: the world starts stepping once it sees it, so by then
  // this robot's links to its peers are up and its observation subscription is registered.
  obs_sub_ = fast_nh.subscribe("observation", 10, &PolicyNode::onObservation, this, fast);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    action_pub_ = nh_.advertise<fcmnet::Action>("action", 10);
  }
  counters_.robot = static_cast<uint16_t>(opt_.index);
  deadline_thread_ = std::thread([this] { deadlineLoop(); });
  ROS_INFO("policy %d/%d: %s, message deadline %.1f ms per hop, weights version %u", opt_.index, n_,
           model_->config().describe().c_str(), 1e3 * opt_.message_deadline_s, weights_version_);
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
  cv_.notify_all();
  if (deadline_thread_.joinable()) deadline_thread_.join();
}

void PolicyNode::waitForPeers() {
  if (channels_ == 0) return;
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
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++counters_.weights_received;
      if (msg->version <= newest_version_) return;  // not newer (e.g. a latched repeat)
    }
    WeightsFile w = weightsFromMessage(*msg);
    const ModelConfig config = effectivePolicyConfig(w.config, opt_);
    auto model = std::make_unique<ActorModel>(config, std::move(w.actor));
    std::lock_guard<std::mutex> lock(mutex_);
    if (model_ && !(model->config() == model_->config()))
      throw WeightsError("weights version " + std::to_string(msg->version) + " are for " +
                         model->config().describe() + ", this team runs " +
                         model_->config().describe());
    if (msg->version <= newest_version_) return;
    newest_version_ = msg->version;
    if (!model_ || !active_) {
      next_model_.reset();
      installModel(std::move(model), msg->version);
      cv_.notify_all();
    } else {
      next_model_ = std::move(model);  // at the end of the current step
      next_version_ = msg->version;
    }
  } catch (const std::exception& e) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++counters_.weights_rejected;
    ROS_WARN_THROTTLE(5.0, "policy %d: rejected weights (keeping version %u): %s", opt_.index,
                      weights_version_, clipUntrusted(e.what(), kMaxUntrustedErrorChars).c_str());
  }
}

void PolicyNode::installModel(std::unique_ptr<ActorModel> model, uint32_t version) {
  auto step = std::make_unique<RobotStep>(*model, opt_.index);
  if (step_) {
    step->setMemory(step_->memoryH().data(), step_->memoryC().data());
    ++counters_.weights_switches;
  }
  step_ = std::move(step);  // the old step (which uses the old model) goes first
  model_ = std::move(model);
  weights_version_ = version;
  newest_version_ = std::max(newest_version_, version);
}

std::string PolicyNode::malformed(const fcmnet::ChannelMessage& m) const {
  std::string why = validateChannelMessage(m, n_, H_, bits_, opt_.index);
  if (!why.empty()) return why;
  if (channels_ == 0) return "this model has no channels";
  // The sender must be this robot's predecessor in that step's chain, at the stated position.
  const StepKey key{opt_.seed, m.episode, m.step};
  int order[16], chain[16];
  robotOrder(key, n_, model_->config().randomOrder(), order);
  channelChain(m.channel, order, n_, chain);
  if (chain[m.position] != opt_.index || chain[m.position - 1] != m.sender)
    return "sender " + std::to_string(m.sender) + " at position " + std::to_string(m.position) +
           " is not this robot's predecessor on channel " + std::to_string(m.channel);
  return "";
}

void PolicyNode::onMessage(const ros::MessageEvent<const fcmnet::ChannelMessage>& event) {
  try {
    const fcmnet::ChannelMessage::ConstPtr m = event.getConstMessage();
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_) return;
    ++counters_.messages_received;
    const std::string why = malformed(*m);
    if (!why.empty()) {
      ++counters_.dropped_malformed;
      ROS_WARN_THROTTLE(5.0, "policy %d: dropped malformed message from %s: %s", opt_.index,
                        clipUntrusted(event.getPublisherName()).c_str(), why.c_str());
      return;
    }
    if (event.getPublisherName() != peer_names_[m->sender]) {
      ++counters_.dropped_spoofed;
      ROS_WARN_THROTTLE(5.0, "policy %d: dropped spoofed message: sender %u but published by %s",
                        opt_.index, m->sender, clipUntrusted(event.getPublisherName()).c_str());
      return;
    }
    const StepId id{m->episode, m->step};
    if (active_ && id == current_) {
      if (channelPending(m->channel)) {
        runChannel(m->channel, m.get(), fcmnet::PolicyStep::RECEIVED);
        if (pending_ == 0) finishStep(true);
      } else {
        ++counters_.dropped_stale;  // duplicate, late, or already given up on
      }
      return;
    }
    const StepId ref = active_ ? current_ : finished_;
    const bool have_ref = active_ || have_finished_;
    if (have_ref && !(ref < id)) {
      ++counters_.dropped_stale;
      return;
    }
    const bool near = !have_ref ||
                      (id.episode == ref.episode && id.step <= ref.step + kMaxStepsAhead) ||
                      (id.episode == ref.episode + 1 && id.step < kMaxStepsAhead);
    if (!near || early_.size() >= kMaxBuffered) {
      ++counters_.dropped_future;
      return;
    }
    early_[std::make_tuple(id.episode, id.step, static_cast<int>(m->channel))] = m;
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling a message: %s", opt_.index, e.what());
  }
}

void PolicyNode::onObservation(const fcmnet::Observation::ConstPtr& msg) {
  try {
    const std::string why = validateObservation(*msg, n_, opt_.index);
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_ || !action_pub_) return;  // shutting down, or still starting up
    if (!why.empty()) {
      ++counters_.dropped_malformed;
      ROS_WARN_THROTTLE(5.0, "policy %d: dropped observation: %s", opt_.index, why.c_str());
      return;
    }
    const StepId id{msg->episode, msg->step};
    if (active_) {
      if (!(current_ < id)) return;  // a repeat of the current step
      // The world moved on without this robot's action: complete the old step with zeros so the
      // self-memory stays consistent, but do not act on it.
      ++counters_.steps_abandoned;
      for (int k = 0; k < channels_; ++k)
        if (channelPending(k)) runChannel(k, nullptr, fcmnet::PolicyStep::LOST_DEADLINE);
      finishStep(false);
    } else if (have_finished_ && !(finished_ < id)) {
      return;
    }
    startStep(*msg);
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling an observation: %s", opt_.index, e.what());
  }
}

bool PolicyNode::channelPending(int k) const {
  return active_ && !step_->channelDone(k);
}

void PolicyNode::startStep(const fcmnet::Observation& obs) {
  if (!have_episode_ || obs.episode != episode_ || obs.step == 0) step_->resetMemory();
  have_episode_ = true;
  episode_ = obs.episode;
  current_ = {obs.episode, obs.step};
  key_ = StepKey{opt_.seed, obs.episode, obs.step};
  t_obs_ = Clock::now();
  step_->begin(obs.data.data(), key_, model_->config().stochasticBits());
  active_ = true;
  pending_ = channels_;
  // Forget buffered messages of steps before this one.
  for (auto it = early_.begin(); it != early_.end();) {
    const StepId id{std::get<0>(it->first), std::get<1>(it->first)};
    if (id < current_)
      it = early_.erase(it);
    else
      ++it;
  }
  for (int k = 0; k < channels_; ++k) {
    const int p = step_->position(k);
    pred_[k] = static_cast<int16_t>(step_->predecessor(k));
    deadline_[k] = t_obs_ + std::chrono::duration_cast<Clock::duration>(
                                std::chrono::duration<double>(p * opt_.message_deadline_s));
    if (p == 0) {
      runChannel(k, nullptr, fcmnet::PolicyStep::FIRST);
    } else if (step_->incomingLost(k)) {
      runChannel(k, nullptr, fcmnet::PolicyStep::LOST_INJECTED);
    } else {
      auto it = early_.find(std::make_tuple(current_.episode, current_.step, k));
      if (it != early_.end()) {
        const auto m = it->second;
        early_.erase(it);
        runChannel(k, m.get(), fcmnet::PolicyStep::RECEIVED);
      }
    }
  }
  if (pending_ == 0) {
    finishStep(true);
    return;
  }
  // The deadline thread sleeps until the earliest deadline it knew of, which is earlier than this
  // step's unless it had none (then it sleeps long): wake it only then, not on every step (a
  // thread wake per robot and step costs more than the step's cells on this machine).
  Clock::time_point earliest = Clock::time_point::max();
  for (int k = 0; k < channels_; ++k)
    if (channelPending(k)) earliest = std::min(earliest, deadline_[k]);
  if (earliest < armed_until_) cv_.notify_all();
}

void PolicyNode::runChannel(int k, const fcmnet::ChannelMessage* in, uint8_t status) {
  WireMessage out;
  if (in) {
    const WireMessage wire = wireFromChannelMessage(*in);
    out = step_->runChannel(k, &wire);
  } else {
    out = step_->runChannel(k, nullptr);
  }
  status_[k] = status;
  if (status == fcmnet::PolicyStep::LOST_DEADLINE) ++counters_.lost_deadline;
  if (status == fcmnet::PolicyStep::LOST_INJECTED) ++counters_.lost_injected;
  --pending_;
  const int succ = step_->successor(k);
  if (succ < 0 || out.empty()) return;
  if (opt_.drop_outgoing_prob > 0 && drop_rng_.uniform() < opt_.drop_outgoing_prob) return;
  auto msg = boost::make_shared<fcmnet::ChannelMessage>();
  msg->header.stamp = ros::Time::now();
  msg->episode = current_.episode;
  msg->step = static_cast<uint32_t>(current_.step);
  msg->channel = static_cast<uint8_t>(k);
  msg->sender = static_cast<uint16_t>(opt_.index);
  msg->receiver = static_cast<uint16_t>(succ);
  msg->position = static_cast<uint8_t>(step_->position(k) + 1);
  fillChannelPayload(out, *msg);
  inbox_pub_[succ].publish(msg);
  ++counters_.messages_sent;
  counters_.bytes_sent += 4 * (msg->h.size() + msg->c.size()) + msg->bits.size();
}

void PolicyNode::finishStep(bool publish_action) {
  const double u = actionUniform(key_, opt_.index);
  const RobotStep::Result r = step_->finish(opt_.greedy, u);
  active_ = false;
  finished_ = current_;
  have_finished_ = true;
  ++counters_.steps;
  const ros::Time stamp = ros::Time::now();
  if (publish_action) {
    // Shared pointers throughout: a subscriber in this process (team_node) gets it without a copy.
    auto a = boost::make_shared<fcmnet::Action>();
    a->header.stamp = stamp;
    a->episode = current_.episode;
    a->step = static_cast<uint32_t>(current_.step);
    a->robot = static_cast<uint16_t>(opt_.index);
    a->action = static_cast<uint8_t>(r.action);
    a->logits.assign(r.logits.begin(), r.logits.end());
    a->weights_version = weights_version_;
    action_pub_.publish(a);
  }
  auto s = boost::make_shared<fcmnet::PolicyStep>(counters_);
  s->header.stamp = stamp;
  s->episode = current_.episode;
  s->step = static_cast<uint32_t>(current_.step);
  s->action = static_cast<uint8_t>(r.action);
  s->logits.assign(r.logits.begin(), r.logits.end());
  s->predecessor.assign(pred_.begin(), pred_.begin() + channels_);
  s->status.assign(status_.begin(), status_.begin() + channels_);
  s->latency_s = std::chrono::duration<double>(Clock::now() - t_obs_).count();
  s->weights_version = weights_version_;
  step_pub_.publish(s);
  if (publish_action && step_callback_) step_callback_(*s);
  // Step boundary: weights accepted during the step take over now.
  if (next_model_) installModel(std::move(next_model_), next_version_);
}

void PolicyNode::expireDeadlines(Clock::time_point now) {
  if (!active_) return;
  // In chain order of deadlines: an expired input is replaced by zeros and the cell runs, so the
  // successor still gets this robot's message within its own (later) deadline.
  for (int k = 0; k < channels_; ++k)
    if (channelPending(k) && deadline_[k] <= now)
      runChannel(k, nullptr, fcmnet::PolicyStep::LOST_DEADLINE);
  if (pending_ == 0) finishStep(true);
}

void PolicyNode::deadlineLoop() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_) {
    Clock::time_point next = Clock::time_point::max();
    if (active_)
      for (int k = 0; k < channels_; ++k)
        if (channelPending(k)) next = std::min(next, deadline_[k]);
    if (next == Clock::time_point::max()) next = Clock::now() + std::chrono::milliseconds(200);
    armed_until_ = next;
    cv_.wait_until(lock, next);
    armed_until_ = Clock::time_point::min();  // awake: it looks at the deadlines before sleeping
    if (stop_) break;
    try {
      expireDeadlines(Clock::now());
    } catch (const std::exception& e) {
      ROS_ERROR_THROTTLE(5.0, "policy %d: error at a deadline: %s", opt_.index, e.what());
    }
  }
}

}  // namespace fcmnet::bridge
