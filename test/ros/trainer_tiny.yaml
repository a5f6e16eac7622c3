# A tiny training run for the trainer rostests: 2 robots, the default model sizes (so a team of
# policy nodes runs the trained weights), 4 arenas x 64 steps per update, 8 updates.
model:
  num_agents: 2
arena:
  max_steps: 48
ppo:
  num_arenas: 4
  rollout_steps: 64
  epochs: 4
  minibatches: 2
run:
  seed: 3
  threads: 1
  total_steps: 2048
  eval_interval_steps: 256
  eval_episodes: 2
  checkpoint_every_updates: 2
  plot_every_updates: 1000
