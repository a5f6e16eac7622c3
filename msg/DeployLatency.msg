# deploy_node's control-step latency in one period, on robot_<i>/deploy/latency: published with
# every cmd_vel that carries the policy's action for a step (not with zero or no-op Twists).
# Wall-clock (steady) intervals measured inside the node.
std_msgs/Header header  # stamp: the control tick's time (k / ~rate_hz of ros::Time)
uint64 episode
uint32 step
uint16 robot
float64 from_pose_s     # the newest pose the step used arriving -> cmd_vel published [s]
                        # (odom: the Odometry message's receipt; tf: when the adapter first saw
                        # the tick's transform, or the tick's start when it was there before)
float64 from_tick_s     # the control tick starting in the node -> cmd_vel published [s]
float64 tick_late_s     # ros::Time at the tick's start minus the tick's time [s]
