// deploy_resume_node: the operator's tool that lifts a deploy_node's stop (docs/security.md,
// "Deploy mode: stop and goals"). It asks robot_<~robot>/<~node_name>/resume for the stop's
// challenge, tags it with the team key (fcmnet::tagStopLift) and sends the tag; exits 0 when the
// robot runs again (or was not stopped), 1 otherwise.
//   rosrun fcmnet deploy_resume_node _robot:=2 _team_key_file:=/etc/fcmnet/team.key
#include <ros/ros.h>

#include <string>

#include "fcmnet/DeployResume.h"
#include "fcmnet/bridge/node_main.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/core/deploy_auth.h"

int main(int argc, char** argv) {
  return fcmnet::bridge::runNode(
      argc, argv, "deploy_resume", [](ros::NodeHandle& nh, ros::NodeHandle& pnh) {
        fcmnet::bridge::ParamReader p(pnh);
        const int robot = static_cast<int>(p.integer("robot", -1, 0, 15));
        if (robot < 0) p.fail("robot", "(not set)", "the robot whose stop to lift, 0..15");
        const std::string key_file = p.requiredStr("team_key_file");
        const std::string node = p.str("node_name", "deploy");
        const double timeout_s = p.real("timeout_s", 10.0, 0.1, 600.0);
        p.finish();
        fcmnet::TeamKey key;
        try {
          key = fcmnet::loadTeamKey(key_file);
        } catch (const fcmnet::TeamAuthError& e) {
          p.fail("team_key_file", "'" + key_file + "'", e.what());
        }
        std::string ns = nh.getNamespace();
        if (ns.empty() || ns.back() != '/') ns += '/';
        const std::string srv = ns + "robot_" + std::to_string(robot) + "/" + node + "/resume";
        if (!ros::service::waitForService(srv, ros::Duration(timeout_s)))
          throw std::runtime_error("no service " + srv + " within " + std::to_string(timeout_s) +
                                   " s");
        fcmnet::DeployResume ask;
        if (!ros::service::call(srv, ask)) throw std::runtime_error(srv + ": the call failed");
        if (!ask.response.stopped) {
          ROS_INFO("robot %d: %s", robot, ask.response.message.c_str());
          return 0;
        }
        if (ask.response.challenge.size() != fcmnet::kStopChallengeBytes)
          throw std::runtime_error(srv + ": a challenge of " +
                                   std::to_string(ask.response.challenge.size()) + " bytes");
        fcmnet::StopChallenge c{};
        std::copy(ask.response.challenge.begin(), ask.response.challenge.end(), c.begin());
        const fcmnet::AuthTag tag = fcmnet::tagStopLift(key, ns, static_cast<uint16_t>(robot), c);
        fcmnet::DeployResume lift;
        lift.request.mac.assign(tag.begin(), tag.end());
        if (!ros::service::call(srv, lift)) throw std::runtime_error(srv + ": the call failed");
        if (lift.response.success) {
          ROS_INFO("robot %d: %s", robot, lift.response.message.c_str());
          return 0;
        }
        ROS_ERROR("robot %d: %s", robot, lift.response.message.c_str());
        return 1;
      });
}
