# State of one rollout_worker, on fcmnet/worker_status: after every weights message it received or
# installed and every chunk it sent.
std_msgs/Header header     # stamp: wall-clock time of publication
string worker
uint64 session
uint32 policy_version      # the weights version it acts with now (0: none yet)
uint32 received_version    # the newest weights version received (installed at the next step)
uint32 first_received_version  # the first weights version this session received
uint32 versions_received   # weights messages received (= received_version -
                           # first_received_version + 1 when none was missed)
uint32 versions_installed  # weights messages installed (only the newest of those received is)
uint32 weights_rejected    # weights messages rejected (CRC, model, options)
uint64 chunks_sent
uint64 chunks_abandoned    # chunks dropped half-way (newer weights, or the trainer began learning)
uint64 pauses              # times it waited while a lag-0 trainer learnt from its version
uint64 env_steps           # team steps stepped (arenas x steps), abandoned ones included
float64 steps_per_s        # env steps per second of the last chunk (collection only) [1/s]
float64 publish_seconds    # time publish() took for the last chunk (serialisation) [s]
uint32 chunk_bytes         # serialized size of the last chunk [bytes]
float64 success_radius_m   # the arenas' success radius [m]
uint32 trainer_status_ignored  # trainer statuses ignored: untagged, forged or replayed (training key)
# Authenticated training (~training_key_file; 0 and empty without a key):
uint64 run_nonce           # the run the worker follows (adopted from the trainer's status; 0: none)
uint64 sequence            # 0, 1, 2, ... per session: a status is newer than the one before
uint8[] mac                # tag over (run, team namespace, sequence, every field but the header)
