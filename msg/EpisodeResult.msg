# Published by world_node on episode_result when an episode ends.
std_msgs/Header header
uint64 episode
uint32 length            # steps taken
bool success             # all robots within the success radius (false: time limit, or a reset)
float32[] returns        # undiscounted return per robot
uint32 missed_actions    # actions that did not arrive by the deadline in this episode (applied as no-ops)
float64 wall_time_s      # wall-clock duration of the episode [s]
