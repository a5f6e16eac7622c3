#include "fcmnet/train/run_config.h"

#include "fcmnet/train/task.h"

namespace fcmnet::train {

ModelConfig modelConfigFrom(const TrainOptions& o) {
  ModelConfig c;
  c.variant = o.model.variant;
  c.num_agents = o.model.num_agents;
  c.hidden = o.model.hidden;
  c.actor_embed = o.model.actor_embed;
  c.critic_embed = o.model.critic_embed;
  c.num_actions = sim::kNumActions;
  c.order = o.model.order;
  c.loss_prob = o.model.loss_prob;
  c.bits = o.model.bits;
  c.commnet_rounds = o.model.commnet_rounds;
  c.binarizer = o.model.binarizer;
  c.input_fourier = o.model.input_fourier;
  c.actor_input = o.model.actor_input;
  if (o.task != TaskKind::kPathfinding) {  // the task's sizes (its map's, for SMAC)
    const TaskSizes z = taskSizes(o);
    c.num_actions = z.num_actions;
    c.task_obs_dim = z.obs_dim;
    c.task_state_dim = z.state_dim;
  }
  c.validate();
  return c;
}

sim::ArenaOptions arenaOptionsFrom(const TrainOptions& o, double success_radius_m) {
  sim::ArenaOptions a;
  a.num_agents = o.model.num_agents;
  a.preset = o.arena.preset;
  a.max_steps = o.arena.max_steps;
  a.success_radius_m = success_radius_m;
  a.validate();
  return a;
}

}  // namespace fcmnet::train
