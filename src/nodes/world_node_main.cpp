// world_node: the Bullet arena in lockstep with the team (see fcmnet/bridge/world_node.h).
#include "fcmnet/bridge/node_main.h"
#include "fcmnet/bridge/world_node.h"

int main(int argc, char** argv) {
  return fcmnet::bridge::runNode(argc, argv, "world", fcmnet::bridge::runWorldNode);
}
