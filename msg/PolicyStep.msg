# What a policy node did in one step, published on robot_<i>/fcmnet/step when it acts: which
# messages flowed into its cells and which were lost (for rviz and for the rostests that replay the
# team centrally), plus counters since start.
std_msgs/Header header
uint64 episode
uint32 step
uint16 robot
uint8 action
float32[] logits
uint32 weights_version  # of the weights that computed this step (0: a file or ~init_seed)
# Per channel k (n entries): the robot whose message came in, and what happened to it.
uint8 FIRST=0          # this robot is first in the chain: nothing to receive
uint8 RECEIVED=1
uint8 LOST_DEADLINE=2  # not there by its deadline: zeros were used
uint8 LOST_INJECTED=3  # dropped by loss injection (~loss_prob / the model's loss_prob): zeros
int16[] predecessor    # -1 where FIRST
uint8[] status
float64 latency_s      # observation received -> action published [s]
# Counters since the node started.
uint64 steps
uint64 messages_sent
uint64 messages_received
uint64 lost_deadline
uint64 lost_injected
uint64 dropped_malformed   # wrong sizes, NaN/Inf, unknown channel, not for me, wrong sender slot
uint64 dropped_spoofed     # sender field does not match the publishing node
uint64 dropped_unauthenticated  # no valid tag under the team key (~team_key_file, ~require_auth)
uint64 dropped_stale       # for a step already finished (late) or from the past
uint64 dropped_future      # for a step too far ahead
uint64 steps_abandoned     # a newer observation came before this step finished
uint64 bytes_sent          # payload bytes of channel messages (h, c or bits)
uint64 weights_received    # fcmnet/Weights messages received (~weights_topic)
uint64 weights_rejected    # of those: malformed (CRC, weight file) or for another model config
uint64 weights_unsigned    # of the rejected: no valid signature (~weights_public_key)
uint64 weights_switches    # switches from one weights version to a newer one (at step boundaries)
uint64 observations_unauthenticated  # observations without a valid tag under the team key
uint64 observations_stale  # observations of the current or an older step again (replays)
uint64 dropped_overflow    # a sender's share of the hand-off queue full (~callbacks spinner/team)
uint64 dropped_other_run   # tagged messages and observations of another run (docs/security.md, "Runs")
uint64 runs_adopted        # run announcements adopted (a restarted world is a new run)
uint64 announcements_refused  # run announcements refused: untagged, forged, other team, not newer
