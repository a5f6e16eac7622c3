#include "fcmnet/bridge/team_node.h"

#include <iostream>
#include <stdexcept>
#include <thread>

namespace fcmnet::bridge {

TeamNodeOptions TeamNodeOptions::fromParams(ros::NodeHandle& nh, ros::NodeHandle& pnh) {
  TeamNodeOptions o;
  ParamReader world_params(pnh);
  o.world = WorldNodeOptions::fromParams(world_params);
  o.world.team_queue = true;
  const int n = o.world.arena.num_agents;
  for (int i = 0; i < n; ++i) {
    ros::NodeHandle rpnh(nh, "robot_" + std::to_string(i) + "/policy");
    if (!rpnh.hasParam("index"))
      throw std::invalid_argument(
          "no parameters for robot " + std::to_string(i) + " under " + rpnh.getNamespace() +
          " (team_node runs all ~robots robots: set each one's policy parameters there, as "
          "robots.launch does; a skipped robot is not supported in one process)");
    if (!rpnh.hasParam("callbacks")) rpnh.setParam("callbacks", "team");
    ParamReader params(rpnh);
    PolicyNodeOptions& r = o.robots.emplace_back(PolicyNodeOptions::fromParams(params));
    r.peers_in_process = true;
    if (r.robots != n)
      throw std::invalid_argument("parameter " + rpnh.resolveName("robots") + " = " +
                                  std::to_string(r.robots) +
                                  " does not match ~robots = " + std::to_string(n));
  }
  return o;
}

TeamNode::TeamNode(ros::NodeHandle nh, const TeamNodeOptions& options) {
  const size_t n = options.robots.size();
  robots_.resize(n);
  std::vector<std::string> errors(n);
  std::vector<std::thread> starts;
  for (size_t i = 0; i < n; ++i)
    starts.emplace_back([&, i] {
      try {
        robots_[i] = std::make_unique<PolicyNode>(ros::NodeHandle(nh, "robot_" + std::to_string(i)),
                                                  options.robots[i]);
      } catch (const std::exception& e) {
        errors[i] = e.what();
      }
    });
  for (auto& t : starts) t.join();
  for (size_t i = 0; i < n; ++i)
    if (!errors[i].empty())
      throw std::runtime_error("robot " + std::to_string(i) + ": " + errors[i]);
  world_ = std::make_unique<WorldNode>(nh, options.world);
}

int runTeamNode(ros::NodeHandle& nh, ros::NodeHandle& pnh) {
  const TeamNodeOptions options = TeamNodeOptions::fromParams(nh, pnh);
  ros::AsyncSpinner spinner(2);  // services, weights and the world's other callbacks
  spinner.start();
  TeamNode team(nh, options);
  team.run();
  std::cout << "fcmnet world summary: " << team.summaryJson() << std::endl;
  ROS_INFO("world: summary %s", team.summaryJson().c_str());
  return 0;
}

}  // namespace fcmnet::bridge
