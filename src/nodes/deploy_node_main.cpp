// deploy_node: one robot's FCMNet policy driven by its base (PolicyNode + DeployAdapter in one
// process; see fcmnet/bridge/deploy_adapter.h).
#include <csignal>
#include <string>

#include "fcmnet/bridge/deploy_adapter.h"
#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/bridge/settings_pin.h"

namespace {
volatile std::sig_atomic_t g_quit = 0;
void onSignal(int) {
  g_quit = 1;
}
}  // namespace

int main(int argc, char** argv) {
  // Our own SIGINT / SIGTERM handling: the zero Twist must go out before roscpp shuts down.
  ros::init(argc, argv, "deploy", ros::init_options::NoSigintHandler);
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  ros::NodeHandle nh;
  ros::NodeHandle pnh("~");
  int status = 0;
  try {
    fcmnet::bridge::ParamReader params(pnh);
    fcmnet::bridge::DeployNodeOptions o = fcmnet::bridge::DeployNodeOptions::fromParams(params);
    // The peers are deploy nodes named as this one (/robot_<j>/<this name>) unless told otherwise.
    if (!pnh.hasParam("peer_node_name")) {
      const std::string name = ros::this_node::getName();
      o.policy.peer_node_name = name.substr(name.find_last_of('/') + 1);
    }
    // goal_auth beside the policy's settings, which PolicyNode pins (settings_pin.h).
    fcmnet::bridge::pinSecuritySettings("deploy " + std::to_string(o.policy.index),
                                        ros::this_node::getName(), nh.getNamespace(),
                                        fcmnet::bridge::deploySecuritySettings(o.deploy));
    ros::AsyncSpinner spinner(1);  // odometry, goals, ~stop, ~resume
    spinner.start();
    fcmnet::bridge::PolicyNode policy(nh, o.policy);
    fcmnet::bridge::DeployAdapter adapter(nh, pnh, o.deploy, o.policy.index, o.policy.robots,
                                          policy);
    while (!g_quit && ros::ok()) ros::WallDuration(0.01).sleep();
    adapter.shutdown();              // zero Twist
    ros::WallDuration(0.2).sleep();  // ... on its way before the connections close
  } catch (const std::exception& e) {
    ROS_FATAL("%s: %s", ros::this_node::getName().c_str(), e.what());
    status = 1;
  }
  ros::shutdown();
  return status;
}
