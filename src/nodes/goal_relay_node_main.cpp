// goal_relay_node: per-robot goal tools for deploy mode (see fcmnet/bridge/goal_relay.h).
#include "fcmnet/bridge/goal_relay.h"
#include "fcmnet/bridge/node_main.h"

int main(int argc, char** argv) {
  return fcmnet::bridge::runNode(
      argc, argv, "goal_relay", [](ros::NodeHandle& nh, ros::NodeHandle& pnh) {
        fcmnet::bridge::ParamReader params(pnh);
        fcmnet::bridge::GoalRelayNode node(
            nh, pnh, fcmnet::bridge::GoalRelayNodeOptions::fromParams(params));
        ros::spin();
        return 0;
      });
}
