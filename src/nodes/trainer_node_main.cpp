// trainer_node: MAPPO training over ROS, embedded mode (see fcmnet/bridge/trainer_node.h).
#include "fcmnet/bridge/node_main.h"
#include "fcmnet/bridge/trainer_node.h"

int main(int argc, char** argv) {
  return fcmnet::bridge::runNode(argc, argv, "trainer",
                                 [](ros::NodeHandle& nh, ros::NodeHandle& pnh) {
                                   fcmnet::bridge::ParamReader params(pnh);
                                   fcmnet::bridge::TrainerNode node(
                                       nh, fcmnet::bridge::TrainerNodeOptions::fromParams(params));
                                   return node.spin();
                                 });
}
