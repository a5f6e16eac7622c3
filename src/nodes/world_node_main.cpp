// world_node: the Bullet arena in lockstep with the team (see fcmnet/bridge/world_node.h).
#include <iostream>

#include "fcmnet/bridge/node_main.h"
#include "fcmnet/bridge/world_node.h"

int main(int argc, char** argv) {
  return fcmnet::bridge::runNode(
      argc, argv, "world", [](ros::NodeHandle& nh, ros::NodeHandle& pnh) {
        fcmnet::bridge::ParamReader params(pnh);
        fcmnet::bridge::WorldNode node(nh, fcmnet::bridge::WorldNodeOptions::fromParams(params));
        ros::AsyncSpinner spinner(2);
        spinner.start();
        node.run();
        std::cout << "fcmnet world summary: " << node.summaryJson() << std::endl;
        ROS_INFO("world: summary %s", node.summaryJson().c_str());
        return 0;
      });
}
