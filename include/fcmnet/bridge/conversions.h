#pragma once
/// @file conversions.h
/// The one place where core types meet ROS messages (static conversion functions, each tested by a
/// round trip in test/unit/test_bridge_conversions.cpp).

#include <geometry_msgs/TransformStamped.h>
#include <ros/time.h>
#include <std_msgs/ColorRGBA.h>

#include <Eigen/Core>
#include <string>
#include <vector>

#include "fcmnet/ChannelMessage.h"
#include "fcmnet/CriticState.h"
#include "fcmnet/Observation.h"
#include "fcmnet/Weights.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/weights_file.h"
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
std::string validateCriticState(const fcmnet::CriticState& msg, int robots, int robot);

/// The critic state's own position, own goal and own velocity (its first six floats).
struct OwnState {
  Eigen::Vector2d position, goal, velocity;
};
OwnState ownStateFromCriticState(const fcmnet::CriticState& msg);

/// Payload of a channel message <-> the model's wire message (h and c, or packed bits).
void fillChannelPayload(const WireMessage& wire, fcmnet::ChannelMessage& msg);
WireMessage wireFromChannelMessage(const fcmnet::ChannelMessage& msg);
/// Checks a channel message's shape for a team of `robots`, cells of `hidden` floats and `bits`
/// encoded bits (0: real-valued), addressed to `receiver`: channel and position in range, the
/// receiver, payload sizes, finite values. Empty when valid, else what is wrong.
std::string validateChannelMessage(const fcmnet::ChannelMessage& msg, int robots, int hidden,
                                   int bits, int receiver);

/// A weights message: `version`, the weight-file bytes (saveWeightsToBytes) and their CRC-32.
void fillWeightsMessage(uint32_t version, const std::string& bytes, fcmnet::Weights& msg);
/// Checks a weights message (CRC-32 of the data, then the weight file inside: loadWeightsFromBytes,
/// which also checks the config against `expected` when given) and returns its content. Full and
/// actor-only weight files are both accepted (`has_critic` says which); robots use only the actor.
/// @throw fcmnet::WeightsError naming what is wrong.
WeightsFile weightsFromMessage(const fcmnet::Weights& msg, const ModelConfig* expected = nullptr);

/// A planar transform (z = 0, identity rotation) of `child` in `parent`, REP 105 / REP 103.
geometry_msgs::TransformStamped makeTransform(const std::string& parent, const std::string& child,
                                              const Eigen::Vector2d& xy, const ros::Time& stamp);

/// Distinct, matching colours for robot i and its goal (HSV wheel over n robots).
std_msgs::ColorRGBA robotColor(int i, int n);

}  // namespace fcmnet::bridge
