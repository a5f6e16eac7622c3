# Our default recipe: a faster starting point than the reference (to be tuned by measurement):
# shorter rollouts, fewer epochs, a higher decaying learning rate and value normalisation, as in
# the PyTorch peer run of DESIGN §4. Keys: include/fcmnet/train/train_options.h.
model:
  variant: fcmnet
  num_agents: 5
  hidden: 64
  order: fixed
  loss_prob: 0.0
  bits: 0
  commnet_rounds: 1
  actor_embed: 128
  critic_embed: 256
arena:
  preset: reference
  max_steps: 1024
  success_radius_m: 0.1
ppo:
  num_arenas: 16
  rollout_steps: 256
  epochs: 4
  minibatches: 4
  actor_lr: 1.0e-3
  critic_lr: 1.0e-3
  lr_schedule: linear
  lr_final_fraction: 0.0
  adam_eps: 1.0e-5
  clip_ratio: 0.2
  clip_value: 0.2
  max_grad_norm: 15.0
  entropy_coef: 0.01
  entropy_schedule: constant
  entropy_coef_final: 0.01
  gamma: 0.99
  gae_lambda: 0.95
  normalize_advantages: true
  value_normalization: true
  reward_scale: 1.0
  bootstrap_timeouts: false
  critic_time_input: false
curriculum:
  enabled: false
run:
  seed: 1
  threads: 2
  total_steps: 2e7
  eval_interval_steps: 100000
  eval_episodes: 16
  checkpoint_every_updates: 20
  keep_checkpoints: 3
  plot_every_updates: 10
  max_nonfinite_updates: 5
