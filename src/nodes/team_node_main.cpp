// team_node: the world and every robot's policy node in one process (team.launch
// single_process:=true). Each robot is still its own PolicyNode with its own parameters
// (/robot_<i>/policy/*, where policy_node would read them) and topics; what changes is the
// transport: every message between them is handed over in-process (a shared pointer, no
// serialization, no socket) and handled on one team thread (team_queue.h), so a control step costs
// the cells plus a queue push per hop instead of a TCPROS hop per message. The world's parameters
// are this node's own (~robots, ~seed, ... as world_node's). Observers (rviz, rosbag, tests) still
// see every topic over TCPROS.
#include <iostream>
#include <memory>
#include <thread>
#include <vector>

#include "fcmnet/bridge/node_main.h"
#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/bridge/world_node.h"

int main(int argc, char** argv) {
  using namespace fcmnet::bridge;
  return runNode(argc, argv, "world", [](ros::NodeHandle& nh, ros::NodeHandle& pnh) {
    ParamReader world_params(pnh);
    WorldNodeOptions wo = WorldNodeOptions::fromParams(world_params);
    wo.team_queue = true;
    const int n = wo.arena.num_agents;
    // Every robot's options first, so that a bad value stops the node before anything starts.
    std::vector<PolicyNodeOptions> po;
    for (int i = 0; i < n; ++i) {
      ros::NodeHandle rpnh(nh, "robot_" + std::to_string(i) + "/policy");
      if (!rpnh.hasParam("index"))
        throw std::invalid_argument(
            "no parameters for robot " + std::to_string(i) + " under " + rpnh.getNamespace() +
            " (team_node runs all ~robots robots: set each one's policy parameters there, as "
            "robots.launch does; a skipped robot is not supported in one process)");
      if (!rpnh.hasParam("callbacks")) rpnh.setParam("callbacks", "team");
      ParamReader params(rpnh);
      po.push_back(PolicyNodeOptions::fromParams(params));
      po.back().peers_in_process = true;
      if (po.back().robots != n)
        throw std::invalid_argument("parameter " + rpnh.resolveName("robots") + " = " +
                                    std::to_string(po.back().robots) +
                                    " does not match ~robots = " + std::to_string(n));
    }
    ros::AsyncSpinner spinner(2);  // services, weights and the world's other callbacks
    spinner.start();
    // Each robot waits for its peers' inboxes while it starts: start them side by side.
    std::vector<std::unique_ptr<PolicyNode>> robots(n);
    std::vector<std::string> errors(n);
    std::vector<std::thread> starts;
    for (int i = 0; i < n; ++i)
      starts.emplace_back([&, i] {
        try {
          robots[i] = std::make_unique<PolicyNode>(
              ros::NodeHandle(nh, "robot_" + std::to_string(i)), po[i]);
        } catch (const std::exception& e) {
          errors[i] = e.what();
        }
      });
    for (auto& t : starts) t.join();
    for (int i = 0; i < n; ++i)
      if (!errors[i].empty())
        throw std::runtime_error("robot " + std::to_string(i) + ": " + errors[i]);
    WorldNode world(nh, wo);
    world.run();
    std::cout << "fcmnet world summary: " << world.summaryJson() << std::endl;
    ROS_INFO("world: summary %s", world.summaryJson().c_str());
    return 0;
  });
}
