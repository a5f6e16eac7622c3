# world_node defaults (private parameters, loaded by team.launch; every key documented in README.md).
robots: 5                # team size n, 2..16
seed: 0                  # arena seed
preset: reference        # reference | bullet_contacts (colliding spheres)
max_steps: 1024          # episode time limit [steps]
success_radius_m: 0.1    # all robots closer than this to their goals ends an episode [m]
goal_teleport_prob: 0.005  # per goal and step
walls: false             # bullet_contacts only: static walls
rate_hz: 0.0             # 0: lockstep (step as soon as every action is in); else fixed rate [Hz]
max_rate_hz: 0.0         # lockstep only: at most this many steps per second, wall clock [Hz]; 0 = no cap
deadline_s: 1.0          # wait at most this long for a step's actions [s]; missing ones are no-ops
wait_for_robots_s: 10.0  # at start, wait this long for all robots to connect [s]
max_episodes: 0          # stop after this many episodes (0 = run forever)
world_frame: world       # fixed frame for tf and markers
publish_markers: true    # visualization_msgs/MarkerArray on markers (only when subscribed)
marker_rate_hz: 30.0     # markers at most this often (wall clock) [Hz]; 0 = every step
