# Training progress of trainer_node, latched on fcmnet/trainer_status: at start, after every update
# and when training ends.
std_msgs/Header header   # stamp: wall-clock time of publication (also under /use_sim_time)
uint8 STARTING=0
uint8 RUNNING=1
uint8 FINISHED=2   # run.total_steps reached (final checkpoint written)
uint8 STOPPED=3    # stopped on shutdown after the current update (final checkpoint written)
uint8 FAILED=4     # see `message`
uint8 state
string message
uint32 weights_version        # newest version published on fcmnet/weights
uint64 updates
uint64 env_steps              # team steps so far
uint64 total_steps            # run.total_steps
uint64 episodes               # training episodes finished so far
float64 steps_per_s           # of the last update (collection + learning) [1/s]
float64 train_episode_length  # mean of the last 100 training episodes [steps] (NaN: none yet)
float64 train_success_rate
float64 eval_episode_length   # newest greedy evaluation [steps] (NaN: none yet)
float64 eval_success_rate
float64 wall_time_s           # of the run, including time before a resume [s]
float64 eta_s                 # (total_steps - env_steps) / steps_per_s [s] (NaN: unknown)
uint32 weights_bytes          # size of the newest weights message's data [bytes]
string mode                   # embedded | aggregate
uint32 max_policy_lag         # aggregate: its ~max_policy_lag
uint32 learning_version       # aggregate: the update in progress has all its chunks and learns
                              # from this version (0: it is collecting); published at that moment
                              # too, so that at lag 0 workers stop collecting chunks that would be stale
# Aggregate mode: experience chunks from rollout workers (counts since the start of the node).
uint64 chunks_received
uint64 chunks_used            # went into an update (the trainer's own, ~local_envs, included)
uint64 chunks_local           # collected by the trainer itself (~local_envs), all used
uint64 chunks_stale           # policy version older than ~max_policy_lag versions: discarded
uint64 chunks_duplicate       # sequence number already seen from that worker session
uint64 chunks_out_of_order    # sequence number lower than one seen: discarded
uint64 chunks_missing         # gaps in the sequence numbers (lost in transport)
uint64 chunks_malformed       # wrong shape, NaN/Inf, bad action, unknown version
uint64 chunks_oversized       # larger than any chunk of the run's shape can be (before any check)
uint64 chunks_unauthenticated # training key: no tag, or a tag that does not verify (forged)
uint64 chunks_other_run       # training key: tagged for another run (run_nonce not this run's)
uint64 chunks_replayed        # training key: valid tag, but its sequence number is not newer than
                              # its session's newest (or its session was replaced): a replay
uint32 workers                # worker sessions that sent a chunk in the last ~worker_timeout_s
uint32 worker_sessions        # worker sessions seen so far (a restarted worker is a new one)
uint32 update_min_version     # policy versions of the chunks the last update used (0: none)
uint32 update_max_version
string[] update_workers       # the workers whose chunks the last update used
uint32 chunk_bytes            # serialized size of the newest chunk received [bytes]
float64 chunk_delay_s         # mean over the chunks received since the last update of (arrival -
                              # header.stamp) [s]: publication, transport and deserialisation;
                              # needs the machines' wall clocks synchronised (NaN: none)
# Authenticated training (~training_key_file; false, 0 and empty without a key):
bool authenticated            # chunks, statuses and the workers' weights are tagged and checked
uint64 run_nonce              # this run's identity (drawn at the trainer's start): workers adopt it
uint64 sequence               # 0, 1, 2, ... per run: a status is newer than the one before
uint8[] mac                   # tag over (run, team namespace, sequence, every field but the header)
