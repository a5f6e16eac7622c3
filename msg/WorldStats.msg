# Published by world_node on world_stats after every step: counters since start.
std_msgs/Header header
uint64 episode
uint32 step
uint64 total_steps
uint64 episodes_done
uint64 successes
uint32[] missed_actions        # per robot: deadline passed without an action (applied as a no-op)
uint32[] rejected_actions      # per robot: malformed, for another step or a repeat (dropped)
uint32[] unauthenticated_actions  # per robot: no valid tag under the team key (dropped)
uint32[] other_run_actions      # per robot: validly tagged, but of another run (a replay; dropped)
uint32[] future_actions         # per robot: for a step beyond the step window ahead (dropped)
float64 last_step_wait_s       # wall time from publishing observations to the last action (or deadline)
