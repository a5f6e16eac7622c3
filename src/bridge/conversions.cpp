#include "fcmnet/bridge/conversions.h"

#include <cmath>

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
  if (msg.robot != robot) return "robot index " + std::to_string(msg.robot) + " != " + std::to_string(robot);
  if (msg.data.size() != dim)
    return "data has " + std::to_string(msg.data.size()) + " floats, expected " + std::to_string(dim);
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
    case 0: r = 1, g = x; break;
    case 1: r = x, g = 1; break;
    case 2: g = 1, b = x; break;
    case 3: g = x, b = 1; break;
    case 4: r = x, b = 1; break;
    default: r = 1, b = x; break;
  }
  std_msgs::ColorRGBA c;
  c.r = static_cast<float>(0.15 + 0.85 * r);
  c.g = static_cast<float>(0.15 + 0.85 * g);
  c.b = static_cast<float>(0.15 + 0.85 * b);
  c.a = 1.0f;
  return c;
}

}  // namespace fcmnet::bridge
