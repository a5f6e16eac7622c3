# FCMNet on the SMAC map 3s_vs_3z (docs/smac.md), the reference FCMNet's SMAC recipe
# (marmotlab/FCMNet main branch, alg_parameters.py): lr 3e-4 for actor and critic, gamma 0.99,
# GAE lambda 0.95, clip 0.2, grad-norm 20, entropy 0.01, 16 envs x 512 steps, 10 epochs x 16
# minibatches, 1e7 env steps, 16 greedy episodes per evaluation; the critic reads each agent's
# observation and the global state (runner.py). Plain MAPPO: no teacher. Ours: evaluation every
# 50 000 env steps with 32 episodes (the issue's win-rate metric), seed 1.
task: smac
smac:
  map: 3s_vs_3z
model:
  variant: fcmnet
  num_agents: 3
  order: fixed
ppo:
  num_arenas: 16
  rollout_steps: 512
  epochs: 10
  minibatches: 16
  actor_lr: 3e-4
  critic_lr: 3e-4
  max_grad_norm: 20
  entropy_coef: 0.01
  gamma: 0.99
  gae_lambda: 0.95
  clip_ratio: 0.2
  teacher: none
  teacher_coef: 0
run:
  seed: 1
  total_steps: 1e7
  eval_interval_steps: 50000
  eval_episodes: 32
