// team_node: the world and every robot's policy node in one process (see
// fcmnet/bridge/team_node.h).
#include "fcmnet/bridge/node_main.h"
#include "fcmnet/bridge/team_node.h"

int main(int argc, char** argv) {
  return fcmnet::bridge::runNode(argc, argv, "world", fcmnet::bridge::runTeamNode);
}
