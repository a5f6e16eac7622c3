// oracle_robot_node: a scripted robot that knows its own goal (see fcmnet/bridge/oracle_robot.h).
#include "fcmnet/bridge/node_main.h"
#include "fcmnet/bridge/oracle_robot.h"

int main(int argc, char** argv) {
  return fcmnet::bridge::runNode(argc, argv, "oracle_robot",
                                 [](ros::NodeHandle& nh, ros::NodeHandle& pnh) {
                                   fcmnet::bridge::ParamReader params(pnh);
                                   fcmnet::bridge::OracleRobot node(
                                       nh, fcmnet::bridge::OracleRobotOptions::fromParams(params));
                                   ros::spin();
                                   return 0;
                                 });
}
