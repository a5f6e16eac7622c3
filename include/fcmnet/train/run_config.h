#pragma once
/// @file run_config.h
/// The model and arena configurations a training run's options describe.

#include "fcmnet/core/model_config.h"
#include "fcmnet/sim/arena.h"
#include "fcmnet/train/train_options.h"

namespace fcmnet::train {

/// The model configuration of a run.
ModelConfig modelConfigFrom(const TrainOptions& o);
/// The arena options of a run, with the given success radius (curriculum) [m].
sim::ArenaOptions arenaOptionsFrom(const TrainOptions& o, double success_radius_m);

}  // namespace fcmnet::train
