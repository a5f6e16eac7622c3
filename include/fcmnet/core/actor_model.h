#pragma once
/// @file actor_model.h
/// The actor of a model as execution uses it: its config, its float parameters, its Network and
/// the parameters packed for the small-batch kernels (Network::makePacked), made once. RobotStep
/// (one robot) and TeamForward (the team, centralized) run their steps on it.

#include <vector>

#include "fcmnet/core/model_config.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/parameters.h"

namespace fcmnet {

/// The actor of a model: its config and float parameters.
class ActorModel {
 public:
  /// @throw std::invalid_argument when the parameters are not laid out for the config's actor.
  ActorModel(const ModelConfig& config, Parameters<float> params);
  const ModelConfig& config() const { return config_; }
  const NetworkSpec& spec() const { return spec_; }
  const Parameters<float>& params() const { return params_; }
  const Network<float>& network() const { return net_; }
  /// Network::makePacked() of the parameters (the small-batch kernels' weights).
  const float* packed() const { return packed_.data(); }

 private:
  ModelConfig config_;
  NetworkSpec spec_;
  Parameters<float> params_;
  Network<float> net_;
  std::vector<float> packed_;
};

}  // namespace fcmnet
