# Published by base_sim_node on ~status every control period.
std_msgs/Header header   # stamp: simulated time of this period; frame_id: the world frame
uint32 episode           # index of the goal set in progress (0-based)
uint32 steps             # control periods since this set began
bool all_at_goal         # every robot within the success radius of its goal
bool done                # the set ended at this period: all_at_goal, or ~max_steps reached
uint32 episodes_done     # goal sets finished so far (this one included when done)
uint32 successes         # of those, solved within ~max_steps
uint32 last_steps        # periods the last finished set took
bool last_success        # whether it was solved
bool finished            # ~episodes sets are done (the sim keeps the last goals and runs on)
float32[] distances      # each robot's distance to its goal [arena units]
