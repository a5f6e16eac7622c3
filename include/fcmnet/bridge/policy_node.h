#pragma once
/// @file policy_node.h
/// One robot's FCMNet policy over ROS (docs/design.md §5). Per step, on its observation, the node
/// starts every channel where it is first in the chain; for the others it waits for its
/// predecessor's message in its inbox `robot_<i>/fcmnet/inbox`; as each message arrives it runs
/// that channel's LSTM cell (fcmnet::RobotStep, the same code the trainer's batched forward is
/// tested against) and sends the cell's (h, c), or the 20 encoded bits, to its successor's inbox.
/// All channels proceed concurrently, event-driven (no busy waiting). When every channel and the
/// self-memory are done it publishes its action.
///
/// The step state machine is not here: it is fcmnet::ChainProtocol (fcmnet/core/chain_protocol.h,
/// ROS-free, tested with a fake clock in test/unit/test_protocol_chain.cpp): step ids, which
/// messages a step needs and from whom, the early-message buffer, the deadlines, the acceptance
/// rule (sizes, NaN/Inf, channel, receiver, chain slot, step window, and the sender against the
/// publishing node's caller id, with the team's namespace prefix and, in team_node, the one
/// process's caller id; with a team key, ~team_key_file, the message's tag: docs/security.md),
/// abandoning a step, the weights switch at a step boundary and the counters. PolicyNode is its
/// ROS adapter: it converts messages (conversions.h), calls the protocol under its mutex with the
/// steady clock's now, and publishes what the protocol decided (messages, then actions and step
/// reports in order); its deadline thread sleeps until the protocol's next deadline and then calls
/// ChainProtocol::expire.
///
/// Deadlines: the message into chain position p must arrive within p · message_deadline_s of the
/// observation (so a predecessor that gave up on its own input still reaches this robot in time);
/// otherwise it is lost (zeros), exactly as a message dropped in training. Late messages are
/// discarded and counted; bad ones are dropped and counted, never crash the node.
///
/// Following the trainer (`weights_topic`): the node subscribes to the latched fcmnet/Weights
/// topic (on a callback queue and thread of its own: checking 3 MB is kept off the step path),
/// checks each newer version (CRC, the weight file, the model config equal to the one it runs:
/// team size, variant, bits, sizes, order and loss after the overrides) and switches to it at a
/// step boundary only: at once when no step is in progress, else when the current step ends. The
/// self-memory is kept across a switch (as in training, where the memory runs on across updates).
/// Malformed weights are rejected, counted and logged; the node keeps running its old weights.
/// Every action and step report carries the version that computed it (0: a file or init_seed).

#include <ros/callback_queue.h>
#include <ros/ros.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "fcmnet/ChannelMessage.h"
#include "fcmnet/Observation.h"
#include "fcmnet/PolicyStep.h"
#include "fcmnet/Weights.h"
#include "fcmnet/bridge/handoff.h"
#include "fcmnet/bridge/inline_callback_queue.h"
#include "fcmnet/bridge/message_auth.h"
#include "fcmnet/bridge/own_messages.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/core/chain_protocol.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/team_auth.h"
#include "fcmnet/core/weights_signing.h"

namespace fcmnet::bridge {

/// Where a policy node handles observations and channel messages (~callbacks): inline | spinner |
/// team.
enum class CallbackMode { kInline, kSpinner, kTeam };
std::string toString(CallbackMode m);
/// The mode spelled `s`; else std::invalid_argument naming `field`, `s` and the words allowed.
CallbackMode parseCallbackMode(std::string_view field, const std::string& s);

struct PolicyNodeOptions {
  int index = 0;           ///< this robot, i in robot_<i>
  int robots = 5;          ///< team size n (must match the weights)
  std::string weights;     ///< weight file, full or actor-only; empty: init_seed (testing)
  int64_t init_seed = -1;  ///< with no weights file: initialise from this seed
  Variant variant = Variant::kFcmnet;  ///< init only: fcmnet | nocomm
  int bits = 0;                        ///< init only: 0 or 20 (binarized messages)
  std::optional<MessageOrder> order;   ///< unset keeps the weights' order; fixed | random overrides
  double loss_prob = -1.0;             ///< < 0 keeps the weights' loss_prob; else overrides it
  std::optional<Binarizer> binarizer;  ///< unset keeps the weights'; sign | stochastic overrides
  double drop_outgoing_prob = 0.0;     ///< fault injection: this robot fails to send a message
  uint64_t seed = 0;  ///< step-key seed (random order, loss, sampling); same on all robots
  double message_deadline_s = 0.02;  ///< per chain position [s]
  double wait_for_peers_s = 10.0;    ///< at start, wait for the peers' inboxes to connect [s]
  bool greedy = true;                ///< argmax (true) or sample from the policy
  /// Where observations and channel messages are handled: inline (roscpp's poll thread, as they
  /// are read: no thread hand-off), spinner (the node's own callback queue), team (the process's
  /// team queue: team_queue.h; the default in team_node).
  CallbackMode callbacks = CallbackMode::kInline;
  std::string peer_node_name = "policy";  ///< peers are /robot_<j>/<this name> (spoof check)
  /// The peers are node objects in this node's process (team_node): their messages come from
  /// this process's caller id, which the spoof check then expects.
  bool peers_in_process = false;
  /// fcmnet/Weights topic to follow ("" = off); relative names resolve in the team's namespace
  /// (the parent of robot_<i>). Without weights / init_seed the node waits for its first message.
  std::string weights_topic;
  double wait_for_weights_s = 60.0;  ///< at start without weights / init_seed [s]
  /// The weights public key file (docs/security.md, "Signed weights"; "" = weights from the topic
  /// are not signature-checked) and the key read from it at start-up: every message on
  /// weights_topic must carry a file signed under it with the message's version.
  std::string weights_public_key;
  std::shared_ptr<const WeightsPublicKey> weights_key;
  /// The team key file (docs/security.md; "" = an unauthenticated team) and the key read from it
  /// at start-up (fromParams): channel messages are tagged with it, and incoming ones checked.
  std::string team_key_file;
  std::shared_ptr<const TeamKey> team_key;
  /// With a key: refuse untagged messages (default); false also accepts them (a team part-way
  /// through adopting keys). Without a key it must be false.
  bool require_auth = false;
  /// Make the key file when it does not exist (the launch files' default key; message_auth.h).
  bool make_team_key = false;
  /// The key parameters as the world's and the oracle's (message_auth.h).
  TeamAuthOptions auth() const;

  /// The node's parameters (policy_node.cpp; the defaults are the initialisers above).
  static const ParamTable<PolicyNodeOptions>& paramTable();
  /// Reads the table, checks the rules across parameters and loads the keys, then finish().
  /// @throw std::invalid_argument naming the parameter, its value and what is allowed.
  static PolicyNodeOptions fromParams(ParamReader& params);
};

/// Loads (or, without a file, initialises) the weights named by the options and applies the
/// options' order / loss overrides. @throw std::invalid_argument / fcmnet::WeightsError.
ActorModel loadActorModel(const PolicyNodeOptions& options);
/// The config a robot runs for weights of `config`: checks the team size and variant against the
/// options and applies their order / loss overrides. @throw std::invalid_argument.
ModelConfig effectivePolicyConfig(ModelConfig config, const PolicyNodeOptions& options);

/// The chain protocol's options of robot `options.index` run by the node `node_name` (its caller
/// id) in namespace `robot_namespace` (e.g. "/robot_2", or "/team/robot_2" in team_node under
/// /team): the peers' caller ids are `<team prefix>robot_<j>/<peer_node_name>`, or `node_name`
/// itself with `options.peers_in_process`.
ChainProtocolOptions policyProtocolOptions(const std::string& robot_namespace,
                                           const std::string& node_name,
                                           const PolicyNodeOptions& options);

class PolicyNode {
 public:
  PolicyNode(ros::NodeHandle nh, const PolicyNodeOptions& options);
  ~PolicyNode();
  PolicyNode(const PolicyNode&) = delete;
  PolicyNode& operator=(const PolicyNode&) = delete;

  /// Deploy mode (deploy_adapter.h): an adapter in this process hands in observations directly,
  /// as the `observation` topic would (from this process: not checked for a tag).
  void observe(const fcmnet::Observation::ConstPtr& msg) { onObservation(msg); }
  /// Called with the report of every step that acts (its action, its channels' statuses), after
  /// the action is published; with the node's lock held, so it must not call into the node. Set
  /// it before the first observation.
  void setStepCallback(std::function<void(const fcmnet::PolicyStep&)> callback) {
    std::lock_guard<std::mutex> lock(mutex_);
    step_callback_ = std::move(callback);
  }

 private:
  using Clock = ChainProtocol::Clock;

  /// team_node with a team key: the robots' hops stay in the process and skip the key's work
  /// where it protects nothing (own_messages.h).
  bool ownHops() const { return opt_.peers_in_process && opt_.team_key; }
  /// A message this process made (a peer's or the world's object, handed over in-process).
  template <class M>
  bool ownMessage(const boost::shared_ptr<const M>& msg) const {
    return ownHops() && isOwn(msg);
  }

  void onObservation(const fcmnet::Observation::ConstPtr& msg);
  /// The observation topic: the tag (team key), then onObservation.
  void onObservationTopic(const ros::MessageEvent<const fcmnet::Observation>& event);
  void onMessage(const ros::MessageEvent<const fcmnet::ChannelMessage>& event);
  /// ~callbacks spinner / team: the gates in roscpp's receiving thread (handoff.h) that
  /// authenticate, drop replays and hand a sender's messages over within its share.
  void gateMessage(const ros::MessageEvent<const fcmnet::ChannelMessage>& event);
  void gateObservation(const ros::MessageEvent<const fcmnet::Observation>& event);
  /// A message the inbox gate handed over (mutex_ not held).
  void handleMessage(ChainMessage&& m, const std::string& share);
  /// Adds what the gates dropped to the protocol's counters (mutex_ held).
  void flushGateCounters();
  void deadlineLoop();
  void waitForPeers();
  void onWeights(const fcmnet::Weights::ConstPtr& msg);
  /// Publishes what the protocol decided (mutex_ held): the messages to send and, in their
  /// order, the finished steps' actions and reports; then clears `d`.
  void carryOut(ChainProtocol::Decisions& d);

  ros::NodeHandle nh_;
  PolicyNodeOptions opt_;
  int n_;

  InlineCallbackQueue inline_queue_;  ///< outlives the subscriptions that use it
  TeamAuthOptions auth_;              ///< the key, for observations and actions
  // The gates (~callbacks spinner / team): where accepted messages go, each sender's share of
  // that queue, the replay guard of authenticated messages and the newest observation handed
  // over, and what they dropped (until flushGateCounters).
  ros::CallbackQueueInterface* handoff_queue_ = nullptr;
  HandoffShares message_shares_, observation_shares_;
  std::mutex gate_mutex_;  ///< a leaf: nothing else is locked while it is held
  ReplayGuard gate_replay_;
  bool gate_have_obs_ = false;
  uint64_t gate_obs_episode_ = 0;
  uint32_t gate_obs_step_ = 0;
  std::atomic<uint64_t> gate_unauthenticated_{0}, gate_stale_{0}, gate_overflow_msgs_{0},
      gate_overflow_obs_{0}, gate_obs_unauthenticated_{0}, gate_obs_stale_{0};
  ros::Subscriber obs_sub_, inbox_sub_;
  ros::Publisher action_pub_, step_pub_;
  std::vector<ros::Publisher> inbox_pub_;  ///< [j]: robot_<j>/fcmnet/inbox (unused for j = i)

  std::mutex mutex_;  ///< guards protocol_ and decisions_
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread deadline_thread_;
  /// When the deadline thread wakes up next (min() while it is awake).
  Clock::time_point armed_until_ = Clock::time_point::min();

  ChainProtocol protocol_;  ///< the step state machine, the model and the counters
  ChainProtocol::Decisions decisions_;

  // Following the weights topic.
  ros::CallbackQueue weights_queue_;
  std::unique_ptr<ros::AsyncSpinner> weights_spinner_;
  ros::Subscriber weights_sub_;
  std::function<void(const fcmnet::PolicyStep&)> step_callback_;
};

}  // namespace fcmnet::bridge
