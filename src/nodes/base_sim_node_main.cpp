// base_sim_node: simulated holonomic bases for deploy mode (see fcmnet/bridge/base_sim.h).
#include "fcmnet/bridge/base_sim.h"
#include "fcmnet/bridge/node_main.h"

int main(int argc, char** argv) {
  return fcmnet::bridge::runNode(argc, argv, "base_sim",
                                 [](ros::NodeHandle& nh, ros::NodeHandle& pnh) {
                                   fcmnet::bridge::ParamReader params(pnh);
                                   fcmnet::bridge::BaseSimNode node(
                                       nh, pnh, fcmnet::bridge::BaseSimOptions::fromParams(params));
                                   ros::AsyncSpinner spinner(1);
                                   spinner.start();
                                   ros::waitForShutdown();
                                   return 0;
                                 });
}
