#pragma once
/// @file conversions.h
/// The one place where core types meet ROS messages (static conversion functions; channel messages
/// are tested in test/unit/test_bridge_conversions.cpp, observations, critic states, transforms and
/// colours in test_bridge_params.cpp, weights messages in test_bridge_trainer_node.cpp).

#include <geometry_msgs/TransformStamped.h>
#include <ros/time.h>
#include <std_msgs/ColorRGBA.h>

#include <Eigen/Core>
#include <string>
#include <vector>

#include "fcmnet/ChannelMessage.h"
#include "fcmnet/CriticState.h"
#include "fcmnet/Observation.h"
#include "fcmnet/PolicyStep.h"
#include "fcmnet/Weights.h"
#include "fcmnet/core/chain_protocol.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/core/weights_signing.h"
#include "fcmnet/sim/arena.h"

namespace fcmnet::bridge {

/// Robot i's observation of the arena's current state.
void fillObservation(const sim::Arena& arena, int i, const ros::Time& stamp,
                     const std::string& frame, fcmnet::Observation& msg);
/// Robot i's critic state of the arena's current state.
void fillCriticState(const sim::Arena& arena, int i, const ros::Time& stamp,
                     const std::string& frame, fcmnet::CriticState& msg);

/// Checks an incoming observation / critic state: team size, robot index, data size, finite values.
/// Returns an empty string when valid, else what is wrong.
std::string validateObservation(const fcmnet::Observation& msg, int robots, int robot);
/// The same for a task's sizes (a SMAC map's): data of `obs_dim` floats, and avail_actions empty
/// (every action) or `num_actions` values of 0 / 1 with at least one 1.
std::string validateObservation(const fcmnet::Observation& msg, int robots, int robot, int obs_dim,
                                int num_actions);
std::string validateCriticState(const fcmnet::CriticState& msg, int robots, int robot);

/// The critic state's own position, own goal and own velocity (its first six floats).
struct OwnState {
  Eigen::Vector2d position, goal, velocity;
};
OwnState ownStateFromCriticState(const fcmnet::CriticState& msg);

/// Payload of a channel message <-> the model's wire message (h and c, or packed bits).
void fillChannelPayload(const WireMessage& wire, fcmnet::ChannelMessage& msg);
WireMessage wireFromChannelMessage(const fcmnet::ChannelMessage& msg);
/// The most elements of a received channel message's h, c or bits that chainFromChannelMessage
/// copies (far above every model's: validateChainMessage then finds the message malformed by its
/// size), and of an observation's or critic state's data that a tag is computed over: a foreign
/// 80 MB message costs roscpp's deserialization, not a second copy or a tag.
constexpr size_t kMaxReceivedPayload = size_t{1} << 16;
/// A channel message <-> the chain protocol's (fcmnet/core/chain_protocol.h). `caller_id`: the
/// publishing node's name (ros::MessageEvent::getPublisherName(), a bag's getCallerId()). Of a
/// payload array longer than kMaxReceivedPayload only its first kMaxReceivedPayload + 1 elements
/// are copied (still of the wrong size for every model, so malformed).
ChainMessage chainFromChannelMessage(const fcmnet::ChannelMessage& msg,
                                     const std::string& caller_id);
/// Moves the payload out of `msg` (stamp: the header's).
void fillChannelMessage(ChainMessage&& msg, const ros::Time& stamp, fcmnet::ChannelMessage& out);
/// A finished step's report, as a policy node publishes it on robot_<i>/fcmnet/step.
void fillPolicyStep(const ChainProtocol::FinishedStep& step, int robot, const ros::Time& stamp,
                    double latency_s, fcmnet::PolicyStep& out);
/// Bounds of a real-valued channel message's payload. An LSTM cell's h = o * tanh(c) with the gate
/// o in (0, 1), so |h| <= 1 (Eigen's float tanh and logistic never leave [-1, 1]: checked over
/// every float of magnitude 2^-10..100). Its c_t = f * c_{t-1} + i * g with f, i in (0, 1) and
/// g = tanh(.), so |c_t| <= |c_{t-1}| + 1, exactly in float too (rounding is monotone, the bounds
/// are integers): after T cells from a zero state |c| <= T. A message of a chain carries the c of
/// the cell before the receiver, T = its chain position <= n - 1 <= 15 (each step's chain starts
/// from zero; the self-memory, which would grow with the episode, is never sent). 1e4 is a
/// generous bound on that: it would still hold for a chain carried through a few thousand cells.
/// (Defined in fcmnet/core/chain_protocol.h, whose validateChainMessage applies them.)
using fcmnet::kMaxChannelC;
using fcmnet::kMaxChannelH;

/// Checks a channel message's shape for a team of `robots`, cells of `hidden` floats and `bits`
/// encoded bits (0: real-valued), addressed to `receiver`: channel and position in range, the
/// receiver, payload sizes, finite values within kMaxChannelH / kMaxChannelC. Empty when valid,
/// else what is wrong (fcmnet::validateChainMessage of the message).
std::string validateChannelMessage(const fcmnet::ChannelMessage& msg, int robots, int hidden,
                                   int bits, int receiver);

/// A weights message: `version`, the weight-file bytes (saveWeightsToBytes) and their CRC-32.
void fillWeightsMessage(uint32_t version, const std::string& bytes, fcmnet::Weights& msg);
/// Checks a weights message (CRC-32 of the data, then the weight file inside: loadWeightsFromBytes,
/// which also checks the config against `expected` when given) and returns its content. Full and
/// actor-only weight files are both accepted (`has_critic` says which); robots use only the actor.
/// @throw fcmnet::WeightsError naming what is wrong.
WeightsFile weightsFromMessage(const fcmnet::Weights& msg, const ModelConfig* expected = nullptr);

/// Signed weights (docs/security.md): checks, before anything else of the message is looked at,
/// that its data is a weight file signed under `key` (verifyWeightsSignature) with the message's
/// `version`, and returns that version. @throw fcmnet::WeightsSignatureError: unsigned, signed
/// with another key, altered, or the message's version not the signed one.
uint32_t verifySignedWeightsMessage(const fcmnet::Weights& msg, const WeightsPublicKey& key);

/// A planar transform (z = 0, identity rotation) of `child` in `parent`, REP 105 / REP 103.
geometry_msgs::TransformStamped makeTransform(const std::string& parent, const std::string& child,
                                              const Eigen::Vector2d& xy, const ros::Time& stamp);

/// Distinct, matching colours for robot i and its goal (HSV wheel over n robots).
std_msgs::ColorRGBA robotColor(int i, int n);

}  // namespace fcmnet::bridge
