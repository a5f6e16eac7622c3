# The reference recipe (docs/design.md §4, marmotlab/FCMNet pathfinding branch): MAPPO, 16 arenas x 2048
# steps, 8 epochs x 8 minibatches, Adam lr 4e-4 decayed linearly to 0 over 1e8 steps.
# Every (ours) improvement is off. Keys: include/fcmnet/train/train_options.h.
task: pathfinding                         # the task: pathfinding (the arena) | smac (docs/smac.md)
model:
  variant: fcmnet
  num_agents: 5
  hidden: 64
  order: fixed
  train_order: same
  critic_variant: same                    # (ours) the critic's network: same (= variant, ref) | nocomm (cost grows as n, not n^2)
  loss_prob: 0.0
  bits: 0
  train_binarizer: stochastic
  binarizer: sign
  actor_input: observation               # (ours) observation (a robot policy) | state | own_state (privileged teachers, never deployed)
  input_fourier: 0                        # (ours) actor input: sin/cos(2^k pi o) of every observation value, k < K (0 = the raw observation)
  commnet_rounds: 1
  actor_embed: 128
  critic_embed: 256
arena:
  preset: reference
  max_steps: 1024
  success_radius_m: 0.1
ppo:
  num_arenas: 16
  rollout_steps: 2048
  epochs: 8
  minibatches: 8
  actor_lr: 4.0e-4
  critic_lr: 4.0e-4
  lr_schedule: linear
  lr_final_fraction: 0.0
  adam_eps: 1.0e-5
  adam_beta1: 0.9
  adam_beta2: 0.999
  clip_ratio: 0.2
  clip_value: 0.2
  max_grad_norm: 15.0
  entropy_coef: 0.01
  entropy_schedule: constant
  entropy_coef_final: 0.01
  gamma: 0.99
  gae_lambda: 0.95
  normalize_advantages: true
  value_normalization: false
  value_norm_beta: 0.99999
  reward_scale: 1.0
  bootstrap_timeouts: false
  critic_time_input: false
  teacher: oracle                         # (ours) who labels visited states for imitation: oracle (scripted) | learned | none
  teacher_weights: ""                     # (ours) teacher = learned: the privileged actor's weight file
  teacher_coef: 0.0
  teacher_decay_steps: 0
  codec_recon_coef: 0.0
  bit_dropout_keep: 0                     # (ours) binarized: bits from this index on dropped with a rising probability (0 = off)
  bit_dropout_steps: 0                    # (ours) env steps over which that probability rises 0 -> 1
  goal_aux_coef: 0.0                      # (ours) weight of the goal probe's loss back-propagated into the actor (0 = the probe only measures)
  bit_noise_coef: 0.0                     # (ours) binarized messages: weight of the bit-noise penalty, the mean variance of the sampled bits (0 = off)
  bit_noise_start_steps: 0                # (ours) env step at which the bit-noise penalty starts (0 before it)
  bit_noise_ramp_steps: 0                 # (ours) env steps over which bit_noise_coef then rises from 0 (0 = at once)
curriculum:
  enabled: false
  start_radius_m: 0.5
  shrink_factor: 0.8
  success_threshold: 0.5
  window_episodes: 64
run:
  seed: 0
  threads: 2
  pool_spin_us: 100                       # idle worker threads poll this long before sleeping [us] (0 = sleep at once)
  total_steps: 1e8
  eval_interval_steps: 100000
  eval_episodes: 16
  checkpoint_every_updates: 10
  keep_checkpoints: 3
  plot_every_updates: 10
  max_nonfinite_updates: 5
  stop_at_update: 0                       # stop after this update although total_steps is not reached (0 = off)
  snapshot_every_updates: 0               # write the actor to snapshots/ every this many updates (0 = off)
smac:                                     # read with task: smac only (docs/smac.md; config/smac/<map>.yaml)
  map: 3m
  data_dir: config/smac
  critic_own_obs: true                    # the critic reads the agent's observation, then the global state (the reference's)
