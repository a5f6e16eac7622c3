# A robot's discrete action for one step, published on robot_<i>/action and consumed by world_node.
# The world applies it only if (episode, step) match the step it is waiting for.
std_msgs/Header header
uint64 episode
uint32 step
uint16 robot
uint8 action             # 0 no-op, 1 -x, 2 +x, 3 -y, 4 +y (force 5 N along the axis)
float32[] logits         # the policy's logits (empty for scripted controllers)
uint32 weights_version   # version of the weights that chose the action (0: from a file or scripted)
# The run the robot follows (the world's announced run nonce; docs/security.md, "Runs"): the world
# refuses a tagged action of another run (other_run_actions in world_stats).
uint64 run_nonce
# Authentication tag (docs/security.md): crypto_auth (HMAC-SHA512-256) under the team key of every
# field above except the header (fcmnet/core/team_auth.h encodeAction: episode, step, robot,
# action, logits, weights_version), 32 bytes; empty when the robot has no team key.
uint8[] mac
