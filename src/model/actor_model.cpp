#include "fcmnet/core/actor_model.h"

#include <stdexcept>
#include <string>
#include <utility>

namespace fcmnet {

ActorModel::ActorModel(const ModelConfig& config, Parameters<float> params)
    : config_(config), spec_(actorSpec(config)), params_(std::move(params)), net_(spec_) {
  if (params_.size() != net_.layout().size())
    throw std::invalid_argument("ActorModel: parameters have " + std::to_string(params_.size()) +
                                " values, the actor of this config needs " +
                                std::to_string(net_.layout().size()));
  packed_.resize(params_.size());
  net_.makePacked(params_.data(), packed_.data());
}

}  // namespace fcmnet
