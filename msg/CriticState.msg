# One robot's centralized critic state for one step, published by world_node on robot_<i>/critic_state.
# Layout (docs/design.md §3), state_dim = 6 + 6n floats: own position [m], own goal [m], own velocity [m/s],
# then all positions, all goals, all velocities (index order, self included). Used by the trainer and
# by the scripted oracle (which, unlike a learned robot, is allowed to know its own goal).
std_msgs/Header header
uint64 episode
uint32 step
uint16 robot
uint16 robots
float32[] data
uint64 run_nonce  # the world's run (as Observation's)
# Authentication tag (docs/security.md): as Observation's (team_auth.h encodeCriticState).
uint8[] mac
