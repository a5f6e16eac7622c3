#include "fcmnet/bridge/deploy_control.h"

#include <stdexcept>
#include <string>

namespace fcmnet::bridge {

const char* toString(DeploySend s) {
  switch (s) {
    case DeploySend::kNothing:
      return "nothing";
    case DeploySend::kZero:
      return "zero";
    case DeploySend::kNoop:
      return "noop";
    case DeploySend::kAction:
      return "action";
  }
  return "?";
}

DeployControl::DeployControl(int max_missed_steps) : max_missed_(max_missed_steps) {
  if (max_missed_steps < 1)
    throw std::invalid_argument("DeployControl: max_missed_steps " +
                                std::to_string(max_missed_steps) + " is below 1");
}

DeploySend DeployControl::missedOne(bool stopped) {
  ++missed_;
  just_reached_ = missed_ == max_missed_;
  return stopped || hold_ || missed_ >= max_missed_ ? DeploySend::kZero : DeploySend::kAction;
}

DeploySend DeployControl::tickStart(bool stopped) {
  just_reached_ = false;
  if (!pending_) return DeploySend::kNothing;
  pending_ = false;
  return missedOne(stopped) == DeploySend::kZero ? DeploySend::kZero : DeploySend::kNoop;
}

bool DeployControl::observe(DeployInputs inputs) {
  pending_ = inputs != DeployInputs::kNone;
  hold_ = inputs == DeployInputs::kHeld;
  return pending_;
}

DeploySend DeployControl::stepDone(bool lost, bool stopped) {
  just_reached_ = false;
  if (!pending_) return DeploySend::kNothing;
  pending_ = false;
  if (lost) return missedOne(stopped);
  missed_ = 0;
  return stopped || hold_ ? DeploySend::kZero : DeploySend::kAction;
}

}  // namespace fcmnet::bridge
