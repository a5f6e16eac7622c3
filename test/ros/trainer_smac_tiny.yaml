# A tiny SMAC run for the trainer_smac rostest (docs/training.md, "SMAC with rollout workers"):
# the map 3m, a small model, 2 arenas x 32 steps per update, 3 updates, no evaluation. The test
# passes smac.data_dir (the package's config/smac, absolute: the nodes run in ROS_HOME).
task: smac
smac:
  map: 3m
model:
  variant: fcmnet
  num_agents: 3
  hidden: 16
  actor_embed: 32
  critic_embed: 32
ppo:
  num_arenas: 2
  rollout_steps: 32
  epochs: 2
  minibatches: 2
  teacher: none
  teacher_coef: 0
run:
  seed: 7
  threads: 1
  total_steps: 192
  eval_episodes: 0
  checkpoint_every_updates: 100
  plot_every_updates: 1000
