# Deploy mode: a whole goal set (docs/ros_api.md#goal_relay_node, docs/security.md, "Deploy mode:
# stop and goals"), goal_relay_node -> every deploy_node with ~goal_auth, latched on goal_set in
# the team's namespace. One message carries every robot's goal under one stamp; a robot uses the
# others' goals (never its own).
Header header                 # stamp: the set's stamp (it takes effect at the first tick at or
                              # after it); frame_id: the goals' frame (tf into the world frame)
geometry_msgs/Point[] goals   # robot j's goal, j = 0..n-1 (z unused)
uint8[] mac                   # team key tag (fcmnet::encodeGoalSet: the team namespace, stamp,
                              # frame, every goal's x and y); empty: untagged
