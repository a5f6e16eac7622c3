#include "fcmnet/bridge/conversions.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "fcmnet/core/io.h"

namespace fcmnet::bridge {

namespace {
template <typename Msg>
void fillHeader(const sim::Arena& arena, int i, const ros::Time& stamp, const std::string& frame,
                Msg& msg) {
  msg.header.stamp = stamp;
  msg.header.frame_id = frame;
  msg.episode = arena.episode();
  msg.step = static_cast<uint32_t>(arena.stepCount());
  msg.robot = static_cast<uint16_t>(i);
  msg.robots = static_cast<uint16_t>(arena.numAgents());
}

template <typename Msg>
std::string validate(const Msg& msg, int robots, int robot, size_t dim) {
  if (msg.robots != robots)
    return "team size " + std::to_string(msg.robots) + " != " + std::to_string(robots);
  if (msg.robot != robot)
    return "robot index " + std::to_string(msg.robot) + " != " + std::to_string(robot);
  if (msg.data.size() != dim)
    return "data has " + std::to_string(msg.data.size()) + " floats, expected " +
           std::to_string(dim);
  for (size_t k = 0; k < msg.data.size(); ++k)
    if (!std::isfinite(msg.data[k])) return "data[" + std::to_string(k) + "] is not finite";
  return "";
}
}  // namespace

void fillObservation(const sim::Arena& arena, int i, const ros::Time& stamp,
                     const std::string& frame, fcmnet::Observation& msg) {
  fillHeader(arena, i, stamp, frame, msg);
  msg.data.resize(sim::obsDim(arena.numAgents()));
  arena.observation(i, msg.data.data());
}

void fillCriticState(const sim::Arena& arena, int i, const ros::Time& stamp,
                     const std::string& frame, fcmnet::CriticState& msg) {
  fillHeader(arena, i, stamp, frame, msg);
  msg.data.resize(sim::stateDim(arena.numAgents()));
  arena.criticState(i, msg.data.data());
}

std::string validateObservation(const fcmnet::Observation& msg, int robots, int robot) {
  return validate(msg, robots, robot, static_cast<size_t>(sim::obsDim(robots)));
}

std::string validateObservation(const fcmnet::Observation& msg, int robots, int robot, int obs_dim,
                                int num_actions) {
  const std::string why = validate(msg, robots, robot, static_cast<size_t>(obs_dim));
  if (!why.empty() || msg.avail_actions.empty()) return why;
  if (msg.avail_actions.size() != static_cast<size_t>(num_actions))
    return "avail_actions has " + std::to_string(msg.avail_actions.size()) + " values, expected " +
           std::to_string(num_actions) + " or none";
  bool any = false;
  for (size_t k = 0; k < msg.avail_actions.size(); ++k) {
    if (msg.avail_actions[k] > 1) return "avail_actions[" + std::to_string(k) + "] is not 0 or 1";
    any = any || msg.avail_actions[k] == 1;
  }
  return any ? "" : "avail_actions allows no action";
}

std::string validateCriticState(const fcmnet::CriticState& msg, int robots, int robot) {
  return validate(msg, robots, robot, static_cast<size_t>(sim::stateDim(robots)));
}

OwnState ownStateFromCriticState(const fcmnet::CriticState& msg) {
  OwnState s;
  s.position = {msg.data.at(0), msg.data.at(1)};
  s.goal = {msg.data.at(2), msg.data.at(3)};
  s.velocity = {msg.data.at(4), msg.data.at(5)};
  return s;
}

void fillChannelPayload(const WireMessage& wire, fcmnet::ChannelMessage& msg) {
  msg.h.assign(wire.h.begin(), wire.h.end());
  msg.c.assign(wire.c.begin(), wire.c.end());
  msg.bits.assign(wire.bits.begin(), wire.bits.end());
}

WireMessage wireFromChannelMessage(const fcmnet::ChannelMessage& msg) {
  WireMessage w;
  w.h.assign(msg.h.begin(), msg.h.end());
  w.c.assign(msg.c.begin(), msg.c.end());
  w.bits.assign(msg.bits.begin(), msg.bits.end());
  return w;
}

ChainMessage chainFromChannelMessage(const fcmnet::ChannelMessage& msg,
                                     const std::string& caller_id) {
  ChainMessage m;
  m.episode = msg.episode;
  m.step = msg.step;
  m.channel = msg.channel;
  m.sender = msg.sender;
  m.receiver = msg.receiver;
  m.position = msg.position;
  m.run_nonce = msg.run_nonce;
  // Size before cost: at most kMaxReceivedPayload + 1 elements of each array are copied.
  auto bounded = [](const auto& from, auto& to) {
    to.assign(from.begin(), from.begin() + std::min(from.size(), kMaxReceivedPayload + 1));
  };
  bounded(msg.h, m.payload.h);
  bounded(msg.c, m.payload.c);
  bounded(msg.bits, m.payload.bits);
  bounded(msg.mac, m.mac);
  m.caller_id = caller_id;
  return m;
}

void fillChannelMessage(ChainMessage&& msg, const ros::Time& stamp, fcmnet::ChannelMessage& out) {
  out.header.stamp = stamp;
  out.episode = msg.episode;
  out.step = msg.step;
  out.channel = msg.channel;
  out.sender = msg.sender;
  out.receiver = msg.receiver;
  out.position = msg.position;
  out.h = std::move(msg.payload.h);
  out.c = std::move(msg.payload.c);
  out.bits = std::move(msg.payload.bits);
  out.run_nonce = msg.run_nonce;
  out.mac = std::move(msg.mac);
}

void fillPolicyStep(const ChainProtocol::FinishedStep& f, int robot, const ros::Time& stamp,
                    double latency_s, fcmnet::PolicyStep& s) {
  const ChainProtocol::Counters& c = f.counters;
  s.header.stamp = stamp;
  s.episode = f.episode;
  s.step = f.step;
  s.robot = static_cast<uint16_t>(robot);
  s.action = static_cast<uint8_t>(f.action);
  s.logits.assign(f.logits.begin(), f.logits.end());
  s.weights_version = f.weights_version;
  s.predecessor.assign(f.predecessor.begin(), f.predecessor.end());
  s.status.assign(f.status.begin(), f.status.end());
  s.latency_s = latency_s;
  s.steps = c.steps;
  s.messages_sent = c.messages_sent;
  s.messages_received = c.messages_received;
  s.lost_deadline = c.lost_deadline;
  s.lost_injected = c.lost_injected;
  s.dropped_malformed = c.dropped_malformed;
  s.dropped_spoofed = c.dropped_spoofed;
  s.dropped_unauthenticated = c.dropped_unauthenticated;
  s.dropped_stale = c.dropped_stale;
  s.dropped_future = c.dropped_future;
  s.steps_abandoned = c.steps_abandoned;
  s.bytes_sent = c.bytes_sent;
  s.weights_received = c.weights_received;
  s.weights_rejected = c.weights_rejected;
  s.weights_unsigned = c.weights_unsigned;
  s.weights_switches = c.weights_switches;
  s.observations_unauthenticated = c.observations_unauthenticated;
  s.observations_stale = c.observations_stale;
  s.dropped_overflow = c.dropped_overflow;
  s.dropped_other_run = c.dropped_other_run;
  s.runs_adopted = c.runs_adopted;
  s.announcements_refused = c.announcements_refused;
}

std::string validateChannelMessage(const fcmnet::ChannelMessage& msg, int robots, int hidden,
                                   int bits, int receiver) {
  return validateChainMessage(chainFromChannelMessage(msg, ""), robots, hidden, bits, receiver);
}

geometry_msgs::TransformStamped makeTransform(const std::string& parent, const std::string& child,
                                              const Eigen::Vector2d& xy, const ros::Time& stamp) {
  geometry_msgs::TransformStamped t;
  t.header.stamp = stamp;
  t.header.frame_id = parent;
  t.child_frame_id = child;
  t.transform.translation.x = xy.x();
  t.transform.translation.y = xy.y();
  t.transform.translation.z = 0.0;
  t.transform.rotation.w = 1.0;
  return t;
}

std_msgs::ColorRGBA robotColor(int i, int n) {
  const double h = 6.0 * static_cast<double>(i) / std::max(n, 1);
  const double x = 1.0 - std::fabs(std::fmod(h, 2.0) - 1.0);
  double r = 0, g = 0, b = 0;
  switch (static_cast<int>(h) % 6) {
    case 0:
      r = 1, g = x;
      break;
    case 1:
      r = x, g = 1;
      break;
    case 2:
      g = 1, b = x;
      break;
    case 3:
      g = x, b = 1;
      break;
    case 4:
      r = x, b = 1;
      break;
    default:
      r = 1, b = x;
      break;
  }
  std_msgs::ColorRGBA c;
  c.r = static_cast<float>(0.15 + 0.85 * r);
  c.g = static_cast<float>(0.15 + 0.85 * g);
  c.b = static_cast<float>(0.15 + 0.85 * b);
  c.a = 1.0f;
  return c;
}

void fillWeightsMessage(uint32_t version, const std::string& bytes, fcmnet::Weights& msg) {
  msg.version = version;
  msg.data.assign(bytes.begin(), bytes.end());
  msg.crc32 = crc32(msg.data.data(), msg.data.size());
}

uint32_t verifySignedWeightsMessage(const fcmnet::Weights& msg, const WeightsPublicKey& key) {
  const uint32_t signed_version = verifyWeightsSignature(msg.data.data(), msg.data.size(), key);
  if (signed_version != msg.version)
    throw WeightsSignatureError("weights message version " + std::to_string(msg.version) +
                                " is not the version its file was signed with (" +
                                std::to_string(signed_version) + ")");
  return signed_version;
}

WeightsFile weightsFromMessage(const fcmnet::Weights& msg, const ModelConfig* expected) {
  const uint32_t crc = crc32(msg.data.data(), msg.data.size());
  if (crc != msg.crc32) {
    char buf[96];
    std::snprintf(buf, sizeof(buf), "weights version %u: CRC-32 %08x of %zu bytes != %08x",
                  msg.version, crc, msg.data.size(), msg.crc32);
    throw WeightsError(buf);
  }
  try {
    return loadWeightsFromBytes(msg.data.data(), msg.data.size(), expected);
  } catch (const WeightsError& e) {
    throw WeightsError("weights version " + std::to_string(msg.version) + ": " + e.what());
  }
}

}  // namespace fcmnet::bridge
