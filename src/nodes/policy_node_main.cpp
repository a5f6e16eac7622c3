// policy_node: one robot's FCMNet policy over ROS (see fcmnet/bridge/policy_node.h).
#include "fcmnet/bridge/node_main.h"
#include "fcmnet/bridge/policy_node.h"

int main(int argc, char** argv) {
  return fcmnet::bridge::runNode(argc, argv, "policy", fcmnet::bridge::runPolicyNode);
}
