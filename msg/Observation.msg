# One robot's observation for one control step, published by world_node on robot_<i>/observation.
# Path-finding layout (docs/design.md §3), obs_dim = 4 + 2(n-1) floats: own position [m] (x, y), own
# velocity [m/s] (x, y), then the goals [m] of the other robots in index order, skipping this robot's
# own goal. SMAC (world ~task smac): agent i's SMAC observation (docs/smac.md, "Observation").
std_msgs/Header header  # stamp: simulated time of the step (/clock); frame_id: the world frame
uint64 episode          # episode id, unique within a run; with step it keys random order and loss
uint32 step             # step within the episode, 0 = first observation after a reset
uint16 robot            # index i of the robot in robot_<i>
uint16 robots           # team size n
float32[] data
# The actions the robot may take this step, one 0/1 per action (SMAC's get_avail_agent_actions: a
# dead agent only its no-op, attacks only on enemies in range); empty: every action (path-finding).
# The policy chooses among them; the world replaces an unavailable one by stop / no-op.
uint8[] avail_actions
# The run (docs/security.md, "Runs"): the world's run nonce, announced on run_announcement; tagged
# with the rest, so a tag of one run never verifies as another's. 0: untagged (no team key).
uint64 run_nonce
# Authentication tag (docs/security.md): crypto_auth (HMAC-SHA512-256) under the team key of every
# field above except the header (fcmnet/core/team_auth.h encodeObservation; with avail_actions, the
# mask too, under the domain "fcmnet/Observation/3"), 32 bytes; empty when
# the world has no team key (~team_key_file).
uint8[] mac
