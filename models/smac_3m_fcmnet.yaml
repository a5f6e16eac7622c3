# fcmnet training options (section.key; see include/fcmnet/train/train_options.h)
task: smac                                # the task: pathfinding (the arena, docs/design.md §3) or smac (docs/smac.md)
model:
  variant: fcmnet                         # network variant (docs/design.md §2)
  num_agents: 3                           # robots per team, n
  hidden: 64                              # LSTM size H
  order: fixed                            # channel order: fixed (ref) or a random permutation per step
  train_order: same                       # channel order while training only: same (= model.order) or random; evaluation and weights keep model.order
  critic_variant: same                    # the critic's network: same (= model.variant, ref) or nocomm (one LSTM per robot on the centralized state; its cost grows as n, not n^2)
  loss_prob: 0.0                          # probability that an actor message is dropped
  bits: 0                                 # 0: real messages; >0: binarized messages with this many bits
  train_binarizer: stochastic             # binarizer while training: stochastic (docs/design.md §2) or sign (straight-through); acting greedily uses model.binarizer
  binarizer: sign                         # binarizer the model acts with (evaluation, robots; stored in the weights): sign (docs/design.md §2) or stochastic (sampled from the step key)
  actor_input: observation                # (ours) what the actor reads: observation (a robot policy), state or own_state (privileged: a learned teacher, never a robot's)
  input_fourier: 0                        # (ours) actor input: sin/cos(2^k pi o) of every observation value, k < K (0 = the raw observation)
  commnet_rounds: 1                       # commnet only: communication rounds per step
  actor_embed: 128                        # actor encoder width
  critic_embed: 256                       # critic encoder width
arena:
  preset: reference                       # arena preset (docs/design.md §3)
  max_steps: 1024                         # episode time limit [steps]
  success_radius_m: 0.1                   # success radius [m]
ppo:
  num_arenas: 16                          # arenas per update, E
  rollout_steps: 512                      # steps per arena per update, T
  epochs: 10                              # epochs per update
  minibatches: 16                         # minibatches per epoch
  actor_lr: 0.0003                        # initial actor learning rate
  critic_lr: 0.0003                       # initial critic learning rate
  lr_schedule: linear                     # learning-rate schedule over total_steps
  lr_final_fraction: 0.0                  # final learning rate / initial (linear schedule)
  adam_eps: 1e-05                         # Adam epsilon
  adam_beta1: 0.9                         # Adam beta1
  adam_beta2: 0.999                       # Adam beta2
  clip_ratio: 0.2                         # PPO ratio clip epsilon
  clip_value: 0.2                         # value clip (0 = off)
  max_grad_norm: 2e+01                    # global gradient-norm clip per network (0 = off)
  entropy_coef: 0.01                      # entropy bonus coefficient
  entropy_schedule: constant              # entropy coefficient schedule
  entropy_coef_final: 0.01                # entropy coefficient at the end (linear schedule)
  gamma: 0.99                             # discount
  gae_lambda: 0.95                        # GAE lambda
  normalize_advantages: true              # normalise advantages per minibatch
  value_normalization: false              # (ours) running normalisation of the critic's targets
  value_norm_beta: 0.99999                # decay of the value normaliser's moments
  reward_scale: 1.0                       # (ours) reward multiplier
  bootstrap_timeouts: false               # (ours) bootstrap through time-limit ends
  critic_time_input: false                # (ours) time remaining as a critic input
  teacher: none                           # (ours) who labels the visited states for imitation: oracle (the scripted expert), learned (ppo.teacher_weights) or none
  teacher_weights: ""                     # (ours) ppo.teacher = learned: weight file of a privileged actor
  teacher_coef: 0.0                       # (ours) weight of the imitation loss on the actor (0 = off)
  teacher_decay_steps: 0                  # (ours) teacher_coef decays linearly to 0 at this many env steps (0 = constant)
  codec_recon_coef: 0.0                   # (ours) binarized messages: weight of the codec reconstruction loss (0 = off)
  bit_dropout_keep: 0                     # (ours) binarized messages: bits from this index on are dropped with a rising probability (0 = off)
  bit_dropout_steps: 0                    # (ours) env steps over which the bit-dropout probability rises 0 -> 1 (0 = 1 at once)
  goal_aux_coef: 0.0                      # (ours) weight of the goal probe's loss back-propagated into the actor (0 = the probe only measures)
  bit_noise_coef: 0.0                     # (ours) binarized messages: weight of the bit-noise penalty, the mean variance of the sampled bits (0 = off)
  bit_noise_start_steps: 0                # (ours) env step at which the bit-noise penalty starts (0 before it)
  bit_noise_ramp_steps: 0                 # (ours) env steps over which bit_noise_coef then rises from 0 (0 = at once)
curriculum:
  enabled: false                          # (ours) success-radius curriculum
  start_radius_m: 0.5                     # initial success radius [m]
  shrink_factor: 0.8                      # radius multiplier on promotion
  success_threshold: 0.5                  # success fraction that promotes
  window_episodes: 64                     # episodes in the success window
run:
  seed: 1                                 # master seed
  threads: 1                              # worker threads
  pool_spin_us: 100                       # idle worker threads poll this long before sleeping [us] (0 = sleep)
  total_steps: 10000000                   # arena steps of the run
  eval_interval_steps: 50000              # evaluate every this many arena steps
  eval_episodes: 32                       # greedy episodes per evaluation (0 = no evaluation)
  checkpoint_every_updates: 10            # checkpoint every this many updates
  keep_checkpoints: 3                     # checkpoints kept
  plot_every_updates: 10                  # redraw the learning curve every this many updates
  max_nonfinite_updates: 5                # stop after this many consecutive NaN/Inf updates
  stop_at_update: 0                       # stop after this update although total_steps is not reached (0 = off)
  snapshot_every_updates: 0               # write the actor to snapshots/ every this many updates (0 = off)
smac:
  map: "3m"                               # task smac: the map, one of config/smac/maps/<map>.json (docs/smac.md)
  data_dir: "config/smac"                 # task smac: the folder of units.json and maps/ (relative: to the working directory)
  critic_own_obs: true                    # task smac: the critic reads the agent's observation before the global state (the reference's)
