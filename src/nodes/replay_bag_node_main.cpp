// replay_bag_node: replays a recorded team run offline (no master needed) and checks every robot's
// decisions (see fcmnet/bridge/bag_replay.h).
//
//   rosrun fcmnet replay_bag_node run.bag robots:=5 weights:=models/fcmnet.safetensors [robot:=2]
//
// The key:=value arguments are the policy node's parameters (weights or init_seed, robots, seed,
// order, loss_prob, ...; validated the same way) plus robot (default: all). Prints one JSON line
// per robot; exit status 0 when every replayed action matches, 3 when one does not, 1 on errors.
#include <ros/time.h>

#include <cstdlib>
#include <iostream>

#include "fcmnet/bridge/bag_replay.h"

namespace {
XmlRpc::XmlRpcValue parseValue(const std::string& s) {
  if (s == "true" || s == "false") return XmlRpc::XmlRpcValue(s == "true");
  char* end = nullptr;
  const long i = std::strtol(s.c_str(), &end, 10);
  if (!s.empty() && *end == '\0') return XmlRpc::XmlRpcValue(static_cast<int>(i));
  const double d = std::strtod(s.c_str(), &end);
  if (!s.empty() && *end == '\0') return XmlRpc::XmlRpcValue(d);
  return XmlRpc::XmlRpcValue(s);
}
}  // namespace

int main(int argc, char** argv) {
  ros::Time::init();
  try {
    if (argc < 2) throw std::invalid_argument("usage: replay_bag_node BAG [key:=value ...]");
    const std::string bag = argv[1];
    XmlRpc::XmlRpcValue params;
    params["index"] = 0;  // unused: every robot is replayed in turn
    int robot = -1;
    for (int a = 2; a < argc; ++a) {
      const std::string kv = argv[a];
      const auto sep = kv.find(":=");
      if (sep == std::string::npos)
        throw std::invalid_argument("argument '" + kv + "' is not key:=value");
      const std::string key = kv.substr(0, sep), value = kv.substr(sep + 2);
      if (key == "robot")
        robot = std::atoi(value.c_str());
      else
        params[key] = parseValue(value);
    }
    fcmnet::bridge::ParamReader reader(params, "replay_bag");
    const auto opt = fcmnet::bridge::PolicyNodeOptions::fromParams(reader);
    if (robot >= opt.robots)
      throw std::invalid_argument("robot:=" + std::to_string(robot) + " is not in the team");
    int failures = 0;
    for (int i = 0; i < opt.robots; ++i) {
      if (robot >= 0 && i != robot) continue;
      const auto r = fcmnet::bridge::replayBag(bag, opt, i);
      std::cout << "{\"robot\": " << r.robot << ", \"steps\": " << r.steps
                << ", \"incomplete\": " << r.incomplete
                << ", \"action_mismatches\": " << r.action_mismatches
                << ", \"max_abs_logit_error\": " << r.max_abs_logit_error << ", \"team_prefix\": \""
                << r.team_prefix
                << "\", \"peers_in_process\": " << (r.peers_in_process ? "true" : "false") << "}"
                << std::endl;
      failures += r.action_mismatches + (r.steps == 0 ? 1 : 0);
    }
    return failures == 0 ? 0 : 3;
  } catch (const std::exception& e) {
    std::cerr << "replay_bag: " << e.what() << std::endl;
    return 1;
  }
}
