// replay_bag_node: replays a recorded team run offline (no master needed) and checks every robot's
// decisions (see fcmnet/bridge/bag_replay.h).
//
//   rosrun fcmnet replay_bag_node run.bag robots:=5 weights:=models/fcmnet.safetensors [robot:=2]
//
// The key:=value arguments are the policy node's parameters (weights or init_seed, robots, seed,
// order, loss_prob, ...; validated the same way) plus robot (default: all). Prints one JSON line
// per robot; exit status 0 when every replayed action matches, 3 when one does not, 1 on errors.
#include <ros/time.h>

#include <iostream>

#include "fcmnet/bridge/bag_replay.h"

int main(int argc, char** argv) {
  ros::Time::init();
  try {
    return fcmnet::bridge::runReplayBag(
        fcmnet::bridge::parseReplayBagCommand({argv + 1, argv + argc}), std::cout);
  } catch (const std::exception& e) {
    std::cerr << "replay_bag: " << e.what() << std::endl;
    return 1;
  }
}
