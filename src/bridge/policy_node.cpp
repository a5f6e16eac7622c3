// PolicyNode: the ROS adapter of one robot's ChainRobot (see fcmnet/bridge/policy_node.h). Its
// parameters are read in policy_node_params.cpp.
#include "fcmnet/bridge/policy_node.h"

#include <chrono>

#include "fcmnet/Action.h"
#include "fcmnet/bridge/bounded_messages.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/own_messages.h"
#include "fcmnet/bridge/settings_pin.h"
#include "fcmnet/bridge/team_queue.h"
#include "fcmnet/bridge/topic_setup.h"
#include "fcmnet/bridge/untrusted_text.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/core/weights_signing.h"

namespace fcmnet::bridge {

PolicyNode::PolicyNode(ros::NodeHandle nh, const PolicyNodeOptions& options)
    : nh_(nh),
      opt_(options),
      n_(options.robots),
      ns_prefix_(teamPrefix(nh.getNamespace(), options.index)),
      auth_(options.auth()),
      // Per sender: a step's n - 1 messages into this robot (in team_node all come from one
      // caller id) for the steps the protocol may buffer ahead, with room to spare; observations:
      // one a step.
      message_shares_(static_cast<size_t>(8 * options.robots)),
      observation_shares_(4),
      robot_(policyProtocolOptions(nh.getNamespace(), ros::this_node::getName(), options), *this) {
  pinPolicySettings(nh.getNamespace(), opt_);  // a weakened setting after a respawn: refused
  auth_.team_namespace = ns_prefix_;
  for (const std::string& id : robot_.peerCallerIds()) message_shares_.reserve(id);
  followWeights();
  loadWeights();
  auth_.logStartup("policy " + std::to_string(opt_.index),
                   "channel messages, observations and actions are");
  connectInboxes();
  waitForPeers();
  subscribeObservations();
  deadline_thread_ = std::thread([this] { robot_.runDeadlines(); });
  ROS_INFO("policy %d/%d: %s, message deadline %.1f ms per hop, weights version %u", opt_.index, n_,
           robot_.describe().c_str(), 1e3 * opt_.message_deadline_s, robot_.weightsVersion());
}

PolicyNode::~PolicyNode() {
  if (weights_spinner_) weights_spinner_->stop();
  weights_sub_.shutdown();
  run_sub_.shutdown();
  obs_sub_.shutdown();
  inbox_sub_.shutdown();
  // A callback still running in the poll thread holds the robot's lock; after stop() later ones
  // return at once.
  robot_.stop();
  // Handed-over messages not yet run (waits for one that is running).
  if (handoff_queue_) handoff_queue_->removeByID(reinterpret_cast<uint64_t>(this));
  if (deadline_thread_.joinable()) deadline_thread_.join();
}

void PolicyNode::followWeights() {
  if (opt_.weights_topic.empty()) return;
  // Relative names resolve in the team's namespace (where the trainer's fcmnet/weights is).
  const std::string topic =
      opt_.weights_topic[0] == '/' ? opt_.weights_topic : ns_prefix_ + opt_.weights_topic;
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

void PolicyNode::loadWeights() {
  if (!opt_.weights.empty() || opt_.init_seed >= 0) {
    ActorModel m = loadActorModel(opt_);
    robot_.installModel(std::make_unique<ActorModel>(m.config(), m.params()), 0);
    return;
  }
  ROS_INFO("policy %d: waiting for weights on %s", opt_.index, weights_sub_.getTopic().c_str());
  const auto wait = std::chrono::duration_cast<ChainRobot::Clock::duration>(
      std::chrono::duration<double>(opt_.wait_for_weights_s));
  if (!robot_.waitForModel(robot_.now() + wait, [] { return ros::ok(); }))
    throw std::runtime_error("no valid weights on " + weights_sub_.getTopic() + " within " +
                             std::to_string(opt_.wait_for_weights_s) + " s (~wait_for_weights_s)");
}

void PolicyNode::connectInboxes() {
  // In team_node the robots start side by side, each advertising its peers' inboxes while they
  // subscribe to their own: one lock keeps roscpp from linking an inbox twice (topic_setup.h).
  std::lock_guard<std::mutex> topics(topicSetupMutex());
  ros::NodeHandle root("/");
  inbox_pub_.resize(n_);  // [i] stays empty
  for (int j = 0; j < n_; ++j)
    if (j != opt_.index)
      inbox_pub_[j] = root.advertise<fcmnet::ChannelMessage>(
          ns_prefix_ + "robot_" + std::to_string(j) + "/fcmnet/inbox", 4 * n_);
  // Observations and channel messages are on the critical path: by default they are handled in
  // roscpp's poll thread as they are read, without a hand-off to a spinner thread (~callbacks).
  // The subscriptions always run in the receiving thread (no roscpp queue that a flood could
  // fill): inline, they do all the work there; with ~callbacks spinner / team a gate hands each
  // sender's messages to that queue within the sender's share (handoff.h).
  if (opt_.callbacks == CallbackMode::kSpinner) handoff_queue_ = ros::getGlobalCallbackQueue();
  if (opt_.callbacks == CallbackMode::kTeam) handoff_queue_ = teamCallbackQueue();
  robot_.useGate(handoff_queue_ != nullptr);
  ros::NodeHandle fast_nh(nh_);
  fast_nh.setCallbackQueue(&inline_queue_);
  const ros::TransportHints fast = ros::TransportHints().tcpNoDelay();
  // The bounded read (bounded_messages.h): an array over kMaxReceivedPayload is not allocated;
  // the message arrives with its arrays empty, malformed by its sizes (dropped_malformed).
  const auto on_inbox = handoff_queue_ ? &PolicyNode::gateMessage : &PolicyNode::onMessage;
  inbox_sub_ = subscribeBounded<fcmnet::ChannelMessage>(
      fast_nh, "fcmnet/inbox", 8 * n_,
      [this, on_inbox](const ros::MessageEvent<const fcmnet::ChannelMessage>& e) {
        (this->*on_inbox)(e);
      },
      fast);
  step_pub_ = nh_.advertise<fcmnet::PolicyStep>("fcmnet/step", 1000);  // lockstep bursts
}

void PolicyNode::waitForPeers() {
  if (robot_.channels() == 0) return;
  auto missing = [this](int j) {
    return j != opt_.index && inbox_pub_[j].getNumSubscribers() == 0;
  };
  const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(opt_.wait_for_peers_s);
  while (ros::ok() && ros::WallTime::now() < until) {
    bool any = false;
    for (int j = 0; j < n_ && !any; ++j) any = missing(j);
    if (!any) return;
    ros::WallDuration(0.005).sleep();
  }
  for (int j = 0; j < n_; ++j)
    if (missing(j))
      ROS_WARN(
          "policy %d: robot %d's inbox has no subscriber after %.1f s; its messages from this "
          "robot will be lost until it comes up",
          opt_.index, j, opt_.wait_for_peers_s);
}

void PolicyNode::subscribeObservations() {
  // The action topic is advertised last: the world starts stepping once it sees it, so by then
  // this robot's links to its peers are up and its observation subscription is registered.
  ros::NodeHandle fast_nh(nh_);
  fast_nh.setCallbackQueue(&inline_queue_);
  const ros::TransportHints fast = ros::TransportHints().tcpNoDelay();
  if (opt_.team_key) {
    // The world's run (latched; docs/security.md, "Runs"), before its observations: the world
    // waits for this subscription too.
    ros::NodeHandle root("/");
    root.setCallbackQueue(&inline_queue_);
    run_sub_ =
        root.subscribe(ns_prefix_ + "run_announcement", 4, &PolicyNode::onRunAnnouncement, this);
  }
  // Bounded as the inbox: an oversized one arrives untagged and without data.
  const auto on_obs =
      handoff_queue_ ? &PolicyNode::gateObservation : &PolicyNode::onObservationTopic;
  obs_sub_ = subscribeBounded<fcmnet::Observation>(
      fast_nh, "observation", 10,
      [this, on_obs](const ros::MessageEvent<const fcmnet::Observation>& e) { (this->*on_obs)(e); },
      fast);
  robot_.exclusive([&] { action_pub_ = nh_.advertise<fcmnet::Action>("action", 10); });
  robot_.start();
}

void PolicyNode::gateMessage(const ros::MessageEvent<const fcmnet::ChannelMessage>& event) {
  // roscpp's receiving thread (in team_node: a peer's publish, with its lock held): only the
  // gate's own lock; the protocol runs where the message is handed over.
  try {
    const fcmnet::ChannelMessage::ConstPtr in = event.getConstMessage();
    ChainMessage m = chainFromChannelMessage(*in, event.getPublisherName());
    if (robot_.gateMessage(m, ownMessage(in)) != GateVerdict::kPass) return;
    // Messages from other caller ids go to the protocol too (it counts them as spoofed or
    // malformed), within their own senders' shares.
    std::string share;
    if (!message_shares_.take(m.caller_id, &share)) return robot_.gateOverflow(true);
    auto held = std::make_shared<ChainMessage>(std::move(m));
    postCallback(
        handoff_queue_,
        [this, held, share] {
          message_shares_.give(share);
          const std::string caller = held->caller_id;
          receive(std::move(*held), caller);
        },
        reinterpret_cast<uint64_t>(this));
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling a message: %s", opt_.index, e.what());
  }
}

void PolicyNode::gateObservation(const ros::MessageEvent<const fcmnet::Observation>& event) {
  try {
    const fcmnet::Observation::ConstPtr msg = event.getConstMessage();
    const GateVerdict v = robot_.gateObservation(
        msg->episode, msg->step, msg->run_nonce, ownMessage(msg), !msg->mac.empty(),
        [&] { return verifyObservation(*opt_.team_key, *msg, ns_prefix_); });
    if (v != GateVerdict::kPass) return;
    std::string share;
    if (!observation_shares_.take(event.getPublisherName(), &share))
      return robot_.gateOverflow(false);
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
  const bool own = ownMessage(msg);
  if (!authenticObservation(auth_, *msg, own)) {
    robot_.observationUnauthenticated();
    ROS_WARN_THROTTLE(5.0, "policy %d: dropped unauthenticated observation (%s, step %u)",
                      opt_.index, clipUntrusted(event.getPublisherName()).c_str(), msg->step);
    return;
  }
  // An authentic one (tagged or the world's own object) must be of this robot's run.
  if (opt_.team_key && (own || !msg->mac.empty()) && !robot_.observationOfRun(msg->run_nonce)) {
    ROS_WARN_THROTTLE(5.0, "policy %d: dropped an observation of another run (%s, step %u)",
                      opt_.index, clipUntrusted(event.getPublisherName()).c_str(), msg->step);
    return;
  }
  onObservation(msg);
}

void PolicyNode::onRunAnnouncement(const fcmnet::RunAnnouncement::ConstPtr& msg) {
  try {
    const RunFollower::Verdict v =
        robot_.offerRunAnnouncement(runAnnouncementFrom(*msg), ownMessage(msg));
    if (v == RunFollower::Verdict::kAdopted)
      ROS_INFO("policy %d: following run %016llx of %s", opt_.index,
               static_cast<unsigned long long>(msg->run_nonce), ns_prefix_.c_str());
    else if (v != RunFollower::Verdict::kRepeat)
      ROS_WARN_THROTTLE(5.0, "policy %d: refused a run announcement (%s)", opt_.index,
                        v == RunFollower::Verdict::kOlder       ? "not newer than the run followed"
                        : v == RunFollower::Verdict::kOtherTeam ? "another team's namespace"
                                                                : "no valid tag");
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling a run announcement: %s", opt_.index,
                       e.what());
  }
}

void PolicyNode::onObservation(const fcmnet::Observation::ConstPtr& msg) {
  try {
    // The task's sizes are the model's (a SMAC map's observation and actions, or the arena's).
    const auto [obs_dim, num_actions] = robot_.inputSizes();
    const std::string why = obs_dim > 0
                                ? validateObservation(*msg, n_, opt_.index, obs_dim, num_actions)
                                : validateObservation(*msg, n_, opt_.index);
    if (why.empty())
      robot_.observe(msg->episode, msg->step, msg->data.data(),
                     msg->avail_actions.empty() ? nullptr : msg->avail_actions.data());
    else if (robot_.observationMalformed())
      ROS_WARN_THROTTLE(5.0, "policy %d: dropped observation: %s", opt_.index, why.c_str());
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling an observation: %s", opt_.index, e.what());
  }
}

void PolicyNode::onMessage(const ros::MessageEvent<const fcmnet::ChannelMessage>& event) {
  try {
    const fcmnet::ChannelMessage::ConstPtr m = event.getConstMessage();
    ChainMessage c = chainFromChannelMessage(*m, event.getPublisherName());
    c.tag_verified = ownMessage(m);  // a peer's object, in-process
    receive(std::move(c), event.getPublisherName());
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "policy %d: error handling a message: %s", opt_.index, e.what());
  }
}

void PolicyNode::receive(ChainMessage&& m, const std::string& publisher) {
  const uint16_t sender = m.sender;
  const ChainCheck check = robot_.receive(std::move(m));
  const std::string from = clipUntrusted(publisher);
  if (check.verdict == ChainCheck::kMalformed)
    ROS_WARN_THROTTLE(5.0, "policy %d: dropped malformed message from %s: %s", opt_.index,
                      from.c_str(), check.why.c_str());
  else if (check.verdict == ChainCheck::kSpoofed)
    ROS_WARN_THROTTLE(5.0, "policy %d: dropped spoofed message: sender %u but published by %s",
                      opt_.index, sender, from.c_str());
  else if (check.verdict == ChainCheck::kUnauthenticated)
    ROS_WARN_THROTTLE(5.0, "policy %d: dropped unauthenticated message (sender %u, %s): %s",
                      opt_.index, sender, from.c_str(), check.why.c_str());
}

void PolicyNode::onWeights(const fcmnet::Weights::ConstPtr& msg) {
  // Own callback thread: validating and packing the weights does not delay the steps.
  auto warn = [&](const char* what, const std::string& why) {
    ROS_WARN_THROTTLE(5.0, "policy %d: %s weights (keeping version %u): %s", opt_.index, what,
                      robot_.weightsVersion(), clipUntrusted(why, kMaxUntrustedErrorChars).c_str());
  };
  try {
    if (opt_.weights_key) {
      // The signature first, on every message (so that each forged one is counted), before the
      // version decides anything: only a signed version can be newer.
      try {
        verifySignedWeightsMessage(*msg, *opt_.weights_key);
      } catch (const WeightsSignatureError& e) {
        robot_.weightsUnsigned(msg->version);
        return warn("dropped", e.what());
      }
    }
    if (!robot_.weightsNewer(msg->version)) return;  // not newer (e.g. a latched repeat)
    WeightsFile w = weightsFromMessage(*msg);
    const ModelConfig config = effectivePolicyConfig(w.config, opt_);
    std::string why;
    if (robot_.offerModel(std::make_unique<ActorModel>(config, std::move(w.actor)), msg->version,
                          &why) == ChainProtocol::Offer::kMismatch)  // counted by the protocol
      warn("rejected", why);
  } catch (const std::exception& e) {
    robot_.weightsRejected();
    warn("rejected", e.what());
  }
}

void PolicyNode::send(ChainMessage&& c) {
  const int to = c.receiver;
  // team_node: the receiver recognises the object itself; the protocol leaves the tag to us, for
  // a reader outside the process (own_messages.h).
  auto msg = makeMessage<fcmnet::ChannelMessage>(ownHops());
  fillChannelMessage(std::move(c), ros::Time::now(), *msg);
  if (ownHops())
    publishTaggedWhenSerialized(inbox_pub_[to], msg,
                                [key = opt_.team_key, ns = ns_prefix_](fcmnet::ChannelMessage& m) {
                                  tagChannelMessage(*key, m, ns);
                                });
  else
    inbox_pub_[to].publish(msg);  // tagged by the protocol (with a key)
}

void PolicyNode::finished(const ChainProtocol::FinishedStep& f) {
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
    a->run_nonce = f.run_nonce;
    publishTeamMessage(
        action_pub_, a, opt_.team_key, ownHops(),
        [ns = ns_prefix_](const TeamKey& key, fcmnet::Action& m) { tagAction(key, m, ns); });
  }
  auto s = boost::make_shared<fcmnet::PolicyStep>();
  fillPolicyStep(f, opt_.index, stamp,
                 std::chrono::duration<double>(robot_.now() - f.observed_at).count(), *s);
  step_pub_.publish(s);
  if (f.publish_action && step_callback_) step_callback_(*s);
}

void PolicyNode::error(const char* doing, const std::exception& e) {
  ROS_ERROR_THROTTLE(5.0, "policy %d: error %s: %s", opt_.index, doing, e.what());
}

int runPolicyNode(ros::NodeHandle& nh, ros::NodeHandle& pnh) {
  ParamReader params(pnh);
  PolicyNode node(nh, PolicyNodeOptions::fromParams(params));
  ros::spin();
  return 0;
}

}  // namespace fcmnet::bridge
