# One fixed-size chunk of experience from a rollout_worker to trainer_node (aggregate mode), on
# fcmnet/experience: T steps of E arenas of n robots, every step acted by one weights version.
# Arrays are row-major as in fcmnet::train::RolloutStorage: [T][E][n][dim] per robot, [T][E] per
# arena. A task with action masks (SMAC) also carries, per step, what each agent was allowed and
# whether it was alive; a path-finding chunk leaves those empty (num_actions 0). The trainer rejects
# (and counts) chunks of another shape, with NaN/Inf, out-of-range actions, an action its mask
# does not allow, a mask that allows nothing, or an unknown version, duplicates and out-of-order chunks, and stale ones (older than
# ~max_policy_lag versions). With a training key (docs/security.md, "Authenticated training") it
# also drops (and counts) untagged or forged chunks, chunks of another run and replays.
std_msgs/Header header     # stamp: wall-clock time the chunk was finished
string worker              # the worker's id (its node name by default)
uint64 session             # drawn at the worker's start: a restarted worker is a new session
uint64 sequence            # 0, 1, 2, ... per (worker, session)
uint32 policy_version      # the fcmnet/weights version that acted every step of the chunk
uint32 steps               # T (= the trainer's ppo.rollout_steps)
uint32 arenas              # E (divides the trainer's ppo.num_arenas)
uint32 agents              # n
uint32 obs_dim
uint32 state_dim           # critic input per robot (incl. the time input with ppo.critic_time_input)
uint32 hidden              # self-memory size H of actor and critic
uint32 num_actions         # A of a task with action masks (SMAC: 6 + enemies); 0: none (path-finding)
float32[] observations     # [T][E][n][obs_dim]
float32[] states           # [T][E][n][state_dim]
int32[] actions            # [T][E][n], 0..4
int32[] teacher_actions    # [T][E][n] the scripted oracle's action (teacher label), 0..4; -1: none
float32[] log_probs        # [T][E][n] log π_behaviour(a)
float32[] values           # [T][E][n] V_behaviour(s), raw (denormalised)
float32[] rewards          # [T][E][n] (times ppo.reward_scale)
uint8[] dones              # [T][E] the step ended the episode
uint8[] timeouts           # [T][E] ... by the time limit
float32[] terminal_values  # [T][E][n] V(cut-off state) at time-outs (0 elsewhere)
float32[] actor_h          # [T][E][n][H] the actor's self-memory fed in at t
float32[] actor_c
float32[] critic_h         # [T][E][n][H] the critic's
float32[] critic_c
uint64[] keys              # [T][E][3] the StepKeys (seed, episode id, step)
uint8[] avail_actions      # [T][E][n][A] 1 = the agent could take that action at t (the actor
                           # sampled over these only); empty without masks (num_actions 0)
uint8[] alive              # [T][E][n] 1 = the agent was alive and acted at t (a 0 step carries no
                           # loss); empty: every agent always alive (path-finding)
float32[] last_values      # [E][n] V(s_T), raw
uint32[] episode_lengths   # episodes that ended in the chunk [steps] ...
uint8[] episode_success    # ... and whether they succeeded (same length)
float64 sq_dist_sum        # sum over steps, arenas and robots of |p_i - g_i|^2 [m^2]
float64 arena_seconds      # time the worker spent stepping the arenas [s]
float64 collect_seconds    # wall time of the chunk's collection [s]
# Authenticated training (~training_key_file; 0 and empty without a key):
uint64 run_nonce           # the run the chunk belongs to (the trainer's TrainerStatus.run_nonce)
uint8[] mac                # tag over (run, team namespace, sequence, every field above but the
                           # header; fcmnet::bridge::tagExperienceChunk), 32 bytes
