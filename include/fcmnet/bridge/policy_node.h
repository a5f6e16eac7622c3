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
/// What it decides is not here: the step state machine is fcmnet::ChainProtocol
/// (fcmnet/core/chain_protocol.h): step ids, which messages a step needs and from whom, the
/// early-message buffer, the deadlines, the acceptance rule (sizes, NaN/Inf, channel, receiver,
/// chain slot, step window, and the sender against the publishing node's caller id, with the
/// team's namespace prefix and, in team_node, the one process's caller id; with a team key,
/// ~team_key_file, the message's tag: docs/security.md), abandoning a step, the weights switch at
/// a step boundary and the counters; fcmnet::ChainRobot (fcmnet/core/chain_robot.h) runs it as a
/// node does: its lock and clock, the deadline thread's loop, the order in which decisions are
/// handed on, the inbox gate of ~callbacks spinner / team, what is ignored before start-up and
/// after shutdown, and the weights' outcomes. Both are ROS-free, tested with a fake clock
/// (test/unit/test_protocol_chain_*.cpp). PolicyNode is the ROS adapter: it reads the parameters
/// (policy_node_params.cpp), converts messages (conversions.h), subscribes, runs the deadline
/// thread, and publishes what the robot hands it (ChainOutputs: messages, then actions and step
/// reports in order).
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

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "fcmnet/ChannelMessage.h"
#include "fcmnet/Observation.h"
#include "fcmnet/PolicyStep.h"
#include "fcmnet/RunAnnouncement.h"
#include "fcmnet/Weights.h"
#include "fcmnet/bridge/handoff.h"
#include "fcmnet/bridge/inline_callback_queue.h"
#include "fcmnet/bridge/message_auth.h"
#include "fcmnet/bridge/own_messages.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/core/chain_protocol.h"
#include "fcmnet/core/chain_robot.h"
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
  /// The task the team acts in (~task: pathfinding | smac; the world's ~task). With smac, the map
  /// `smac_map` of `smac_data_dir` sizes freshly initialised weights (its observation, state and
  /// action counts, read at start-up into the task_* fields) and is checked against weights from a
  /// file or the topic; ~robots must be its agent count.
  std::string task = "pathfinding";
  std::string smac_map = "3m";
  std::string smac_data_dir;
  int task_obs_dim = 0, task_state_dim = 0, task_num_actions = 0;  ///< smac: the map's
  bool isSmac() const { return task == "smac"; }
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
  /// Out-of-window observations in a row that re-sync the robot (ChainProtocolOptions).
  int resync_after = 3;
  double wait_for_peers_s = 10.0;  ///< at start, wait for the peers' inboxes to connect [s]
  bool greedy = true;              ///< argmax (true) or sample from the policy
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

  /// The node's parameters (policy_node_params.cpp; the defaults are the initialisers above).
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

class PolicyNode : private ChainOutputs {
 public:
  PolicyNode(ros::NodeHandle nh, const PolicyNodeOptions& options);
  ~PolicyNode() override;
  PolicyNode(const PolicyNode&) = delete;
  PolicyNode& operator=(const PolicyNode&) = delete;

  /// Deploy mode (deploy_adapter.h): an adapter in this process hands in observations directly,
  /// as the `observation` topic would (from this process: not checked for a tag).
  void observe(const fcmnet::Observation::ConstPtr& msg) { onObservation(msg); }
  /// Called with the report of every step that acts (its action, its channels' statuses), after
  /// the action is published; with the robot's lock held, so it must not call into the node. Set
  /// it before the first observation.
  void setStepCallback(std::function<void(const fcmnet::PolicyStep&)> callback) {
    robot_.exclusive([&] { step_callback_ = std::move(callback); });
  }

 private:
  /// team_node with a team key: the robots' hops stay in the process and skip the key's work
  /// where it protects nothing (own_messages.h).
  bool ownHops() const { return opt_.peers_in_process && opt_.team_key; }
  /// A message this process made (a peer's or the world's object, handed over in-process).
  template <class M>
  bool ownMessage(const boost::shared_ptr<const M>& msg) const {
    return ownHops() && isOwn(msg);
  }

  // Start-up, in this order (the constructor).
  void followWeights();          ///< ~weights_topic: its subscription and spinner
  void loadWeights();            ///< ~weights / ~init_seed, else wait for the topic's
  void connectInboxes();         ///< the peers' inboxes, this robot's inbox, the step reports
  void waitForPeers();           ///< ~wait_for_peers_s for the peers' inboxes to connect
  void subscribeObservations();  ///< the observation topic, then the action topic

  void onObservation(const fcmnet::Observation::ConstPtr& msg);
  /// The observation topic: the tag (team key), then onObservation.
  void onObservationTopic(const ros::MessageEvent<const fcmnet::Observation>& event);
  void onMessage(const ros::MessageEvent<const fcmnet::ChannelMessage>& event);
  /// ~callbacks spinner / team: the gates in roscpp's receiving thread (ChainRobot's gate, then
  /// the sender's share of the hand-off: handoff.h).
  void gateMessage(const ros::MessageEvent<const fcmnet::ChannelMessage>& event);
  void gateObservation(const ros::MessageEvent<const fcmnet::Observation>& event);
  /// A message from `publisher` into the robot; logs a refusal.
  void receive(ChainMessage&& m, const std::string& publisher);
  void onWeights(const fcmnet::Weights::ConstPtr& msg);
  /// The world's run announcement (with a team key): adopted when newer (ChainRobot).
  void onRunAnnouncement(const fcmnet::RunAnnouncement::ConstPtr& msg);

  // ChainOutputs (under the robot's lock): publish what the robot decided.
  void send(ChainMessage&& msg) override;
  void finished(const ChainProtocol::FinishedStep& step) override;
  void error(const char* doing, const std::exception& e) override;

  ros::NodeHandle nh_;
  PolicyNodeOptions opt_;
  int n_;
  std::string ns_prefix_;  ///< the team's namespace (teamPrefix)

  InlineCallbackQueue inline_queue_;  ///< outlives the subscriptions that use it
  TeamAuthOptions auth_;              ///< the key, for observations and actions
  /// ~callbacks spinner / team: where the gates hand accepted messages over, and each sender's
  /// share of that queue.
  ros::CallbackQueueInterface* handoff_queue_ = nullptr;
  HandoffShares message_shares_, observation_shares_;
  ros::Subscriber obs_sub_, inbox_sub_, run_sub_;
  ros::Publisher action_pub_, step_pub_;
  std::vector<ros::Publisher> inbox_pub_;  ///< [j]: robot_<j>/fcmnet/inbox (unused for j = i)

  /// The robot: its protocol, its clock, deadlines, gate and weights (the one lock: its own).
  ChainRobot robot_;
  std::thread deadline_thread_;                                   ///< ChainRobot::runDeadlines
  std::function<void(const fcmnet::PolicyStep&)> step_callback_;  ///< under the robot's lock

  // Following the weights topic.
  ros::CallbackQueue weights_queue_;
  std::unique_ptr<ros::AsyncSpinner> weights_spinner_;
  ros::Subscriber weights_sub_;
};

/// policy_node's main body: the node from its `~` parameters, spun until shutdown.
int runPolicyNode(ros::NodeHandle& nh, ros::NodeHandle& pnh);

}  // namespace fcmnet::bridge
