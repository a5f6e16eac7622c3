// rollout_worker: experience for trainer_node's aggregate mode (see
// fcmnet/bridge/rollout_worker.h).
#include "fcmnet/bridge/node_main.h"
#include "fcmnet/bridge/rollout_worker.h"

int main(int argc, char** argv) {
  return fcmnet::bridge::runNode(
      argc, argv, "rollout_worker", [](ros::NodeHandle& nh, ros::NodeHandle& pnh) {
        fcmnet::bridge::ParamReader params(pnh);
        fcmnet::bridge::RolloutWorker worker(
            nh, fcmnet::bridge::RolloutWorkerOptions::fromParams(params));
        return worker.spin();
      });
}
