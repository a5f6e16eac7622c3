<launch>
  <!-- Starts robot i's deploy_node (policy + deploy adapter, one process) in namespace robot_<i>,
       then includes itself for i + 1 until i = robots - 1. Used by deploy.launch. -->
  <arg name="i"/>
  <arg name="robots"/>
  <arg name="weights"/>
  <arg name="seed" default="0"/>
  <arg name="message_deadline_s" default="0.02"/>
  <arg name="wait_for_peers_s" default="10.0"/>
  <arg name="pose_source" default="odom"/>
  <arg name="world_frame" default="world"/>
  <arg name="scale_m" default="1.0"/>
  <arg name="origin_x_m" default="0.0"/>
  <arg name="origin_y_m" default="0.0"/>
  <arg name="origin_yaw_rad" default="0.0"/>
  <arg name="rate_hz" default="10.0"/>
  <arg name="max_speed_mps" default="2.0"/>
  <arg name="stale_s" default="0.5"/>
  <arg name="goal_stale_s" default="0.0"/>
  <arg name="max_missed_steps" default="3"/>
  <arg name="drop_robot" default="-1" doc="this robot drops all its outgoing messages (fault injection)"/>
  <arg name="drive" default="holonomic"/>
  <arg name="lookahead_m" default="0.2"/>
  <arg name="team_key_file" default="" doc="the team key file (docs/security.md); empty: unauthenticated"/>
  <arg name="make_team_key" default="false" doc="make the key file when it is missing"/>
  <arg name="require_auth" default="$(eval team_key_file != '')"/>
  <arg name="goal_auth" default="false" doc="goals only as tagged sets on goal_set (needs the key)"/>
  <arg name="goal_max_ahead_s" default="10.0"/>

  <group ns="robot_$(arg i)">
    <node pkg="fcmnet" type="deploy_node" name="deploy" output="log">
      <param name="index" value="$(arg i)"/>
      <param name="robots" value="$(arg robots)"/>
      <param name="weights" value="$(arg weights)"/>
      <param name="seed" value="$(arg seed)"/>
      <param name="message_deadline_s" value="$(arg message_deadline_s)"/>
      <param name="wait_for_peers_s" value="$(arg wait_for_peers_s)"/>
      <param name="pose_source" value="$(arg pose_source)"/>
      <param name="world_frame" value="$(arg world_frame)"/>
      <param name="scale_m" value="$(arg scale_m)"/>
      <param name="origin_x_m" value="$(arg origin_x_m)"/>
      <param name="origin_y_m" value="$(arg origin_y_m)"/>
      <param name="origin_yaw_rad" value="$(arg origin_yaw_rad)"/>
      <param name="rate_hz" value="$(arg rate_hz)"/>
      <param name="max_speed_mps" value="$(arg max_speed_mps)"/>
      <param name="stale_s" value="$(arg stale_s)"/>
      <param name="goal_stale_s" value="$(arg goal_stale_s)"/>
      <param name="max_missed_steps" value="$(arg max_missed_steps)"/>
      <param name="drive" value="$(arg drive)"/>
      <param name="lookahead_m" value="$(arg lookahead_m)"/>
      <param name="drop_outgoing_prob" value="$(eval 1.0 if i == drop_robot else 0.0)"/>
      <param if="$(eval team_key_file != '')" name="team_key_file" value="$(arg team_key_file)"/>
      <param name="make_team_key" value="$(arg make_team_key)"/>
      <param name="require_auth" value="$(arg require_auth)"/>
      <param name="goal_auth" value="$(arg goal_auth)"/>
      <param name="goal_max_ahead_s" value="$(arg goal_max_ahead_s)"/>
    </node>
  </group>

  <include if="$(eval i + 1 &lt; robots)" file="$(find fcmnet)/launch/deploy_robots.launch">
    <arg name="i" value="$(eval i + 1)"/>
    <arg name="robots" value="$(arg robots)"/>
    <arg name="weights" value="$(arg weights)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="message_deadline_s" value="$(arg message_deadline_s)"/>
    <arg name="wait_for_peers_s" value="$(arg wait_for_peers_s)"/>
    <arg name="pose_source" value="$(arg pose_source)"/>
    <arg name="world_frame" value="$(arg world_frame)"/>
    <arg name="scale_m" value="$(arg scale_m)"/>
    <arg name="origin_x_m" value="$(arg origin_x_m)"/>
    <arg name="origin_y_m" value="$(arg origin_y_m)"/>
    <arg name="origin_yaw_rad" value="$(arg origin_yaw_rad)"/>
    <arg name="rate_hz" value="$(arg rate_hz)"/>
    <arg name="max_speed_mps" value="$(arg max_speed_mps)"/>
    <arg name="stale_s" value="$(arg stale_s)"/>
    <arg name="goal_stale_s" value="$(arg goal_stale_s)"/>
    <arg name="max_missed_steps" value="$(arg max_missed_steps)"/>
    <arg name="drop_robot" value="$(arg drop_robot)"/>
    <arg name="drive" value="$(arg drive)"/>
    <arg name="lookahead_m" value="$(arg lookahead_m)"/>
    <arg name="team_key_file" value="$(arg team_key_file)"/>
    <arg name="make_team_key" value="$(arg make_team_key)"/>
    <arg name="require_auth" value="$(arg require_auth)"/>
    <arg name="goal_auth" value="$(arg goal_auth)"/>
    <arg name="goal_max_ahead_s" value="$(arg goal_max_ahead_s)"/>
  </include>
</launch>
