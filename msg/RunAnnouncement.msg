# The world's run (docs/security.md, "Runs"): published latched by world_node (and team_node) on
# run_announcement in the team's namespace when it starts. Robots adopt it and put its nonce into
# every tag they make (channel messages, actions) and check it in every tag they verify; a newer
# announcement (a restarted world) replaces it, an older one (a replay) is refused.
std_msgs/Header header
uint64 run_nonce       # random, drawn when the world starts (never 0)
string team_namespace  # the team's ROS namespace, ending in '/' ("/" for robots at /robot_<i>)
uint64 started_ns      # the world's start, wall clock [ns since the epoch]: only a newer one is adopted
# Authentication tag: crypto_auth under the team key (fcmnet/core/run_follow.h
# encodeRunAnnouncement: domain "fcmnet/RunAnnouncement/1", run_nonce, team_namespace, started_ns),
# 32 bytes; empty when the world has no team key.
uint8[] mac
