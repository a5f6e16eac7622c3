<launch>
  <!-- Deploy mode: one deploy_node per robot (the FCMNet policy driven by its base: pose from
       odometry or tf, goals of the others from robot_<j>/goal, geometry_msgs/Twist on
       robot_<i>/cmd_vel). sim:=true adds base_sim_node (simulated holonomic bases, goal sets,
       /clock); sim:=false starts only the robots, for real bases (README "Run it on robots").
       relay:=true (default) adds goal_relay_node: rviz's per-robot goal tools (robot_<i>/goal_tool)
       become whole goal sets with one stamp, and robot -> goal markers on /goal_relay/markers.
       goal_auth:=true: the relay tags its sets with the team key and the robots take only those
       (goals:= gives the relay its first set, also with sim:=true). A stop (~stop true) is
       lifted by `rosrun fcmnet deploy_resume_node _robot:=I _team_key_file:=KEY`.
       Example: roslaunch fcmnet deploy.launch sim:=true rviz:=true -->
  <arg name="robots" default="5" doc="team size n, 2..16 (the weights' team size)"/>
  <!-- The shipped team of each size (as in team.launch; the gtest
       ShippedModels.TheLaunchFilesKnowEveryShippedTeamSize keeps the list equal to models/). -->
  <arg name="shipped_sizes" value="5 2 3 8"/>
  <arg name="weights" default="$(eval (find('fcmnet') + ('/models/fcmnet_fixed.safetensors' if int(robots) == 5 else '/models/fcmnet_n' + str(robots) + '_noexpert.safetensors')) if str(robots) in str(shipped_sizes).split() else '')" doc="weight file (default: the shipped team of this size, n = 5: models/fcmnet_fixed.safetensors, others models/fcmnet_n&lt;N&gt;_noexpert.safetensors; none shipped: give one)"/>
  <arg name="goals" default="" doc="YAML file of goal sets in arena units (e.g. config/deploy_goals.yaml); sim: base_sim's sets (empty: random from seed); sim:=false: the relay's initial set (its first)"/>
  <arg name="sim" default="true" doc="true: base_sim_node + robots on simulated time; false: only the robots"/>
  <arg name="rviz" default="false" doc="start rviz with rviz/deploy.rviz"/>
  <arg name="rviz_config" default="$(find fcmnet)/rviz/deploy.rviz" doc="rviz configuration (deploy.rviz has goal tools for 5 robots; docs/ros_api.md#rviz for other sizes)"/>
  <arg name="relay" default="true" doc="goal_relay_node: per-robot goal tools (robot_i/goal_tool) and robot -> goal markers"/>
  <arg name="seed" default="0" doc="sim: seed of the random goal sets and the noise; robots: step-key seed"/>
  <arg name="episodes" default="0" doc="sim: goal sets to run (0: forever)"/>
  <arg name="max_steps" default="1024" doc="sim: a set not solved in this many periods is a failure"/>
  <arg name="success_radius" default="0.1" doc="sim: success radius [arena units]"/>
  <arg name="tau_s" default="0.05" doc="sim: the bases' velocity lag time constant [s]"/>
  <arg name="velocity_noise" default="0.0" doc="sim: relative velocity noise (0.05: 5 %)"/>
  <arg name="latency_s" default="0.0" doc="sim: command latency [s] (whole periods)"/>
  <arg name="yaw_rad" default="0.0" doc="sim: every base's yaw at the start of a set"/>
  <arg name="goal_rate_hz" default="1.0" doc="sim and relay: re-publish the goal set this often [Hz] (0: once)"/>
  <arg name="freeze_robot" default="-1" doc="sim, fault injection: this robot's odom and tf stop ..."/>
  <arg name="freeze_at_s" default="0.0" doc="... at this simulated time [s]"/>
  <arg name="lockstep" default="true" doc="sim: advance a period only when every robot's command is in"/>
  <arg name="lockstep_timeout_s" default="1.0" doc="sim: wait at most this long for the robots' commands [s]"/>
  <arg name="use_sim_time" default="$(arg sim)" doc="the robots' clock: /clock from the sim"/>
  <arg name="pose_source" default="odom" doc="odom (nav_msgs/Odometry on robot_i/odom) | tf (world_frame -> robot_i/base_link)"/>
  <arg name="world_frame" default="world"/>
  <arg name="scale_m" default="1.0" doc="metres per arena unit"/>
  <arg name="origin_x_m" default="0.0" doc="the arena's origin in the world frame [m]"/>
  <arg name="origin_y_m" default="0.0"/>
  <arg name="origin_yaw_rad" default="0.0"/>
  <arg name="rate_hz" default="10.0" doc="control rate [Hz] (10: one arena step of 0.1 s per period)"/>
  <arg name="max_speed_mps" default="2.0" doc="command speed limit [m/s]"/>
  <arg name="stale_s" default="0.5" doc="zero Twist when the own pose is older than this [s]"/>
  <arg name="goal_stale_s" default="0.0" doc="zero Twist when a goal was not re-received within this [s] (0: never)"/>
  <arg name="max_missed_steps" default="3" doc="zero Twist after this many degraded steps in a row"/>
  <arg name="message_deadline_s" default="0.02" doc="policy: deadline per chain position [s]"/>
  <arg name="drop_robot" default="-1" doc="fault injection: this robot drops all its outgoing messages"/>
  <arg name="drive" default="holonomic" doc="holonomic (linear.x, linear.y) | diff (differential drive steered by a look-ahead point)"/>
  <arg name="lookahead_m" default="0.2" doc="drive:=diff: the look-ahead point's distance ahead of the base [m]"/>

  <arg name="team_key_file" default="" doc="the team key file, the same file on every robot's machine (docs/security.md); empty: $ROS_HOME/fcmnet_team.key, made (0600) when missing"/>
  <arg name="require_auth" default="true" doc="false: unauthenticated robots (a warning at start-up)"/>
  <arg name="key_file" value="$(eval team_key_file if team_key_file != '' else ((optenv('ROS_HOME', env('HOME') + '/.ros') + '/fcmnet_team.key') if require_auth else ''))"/>
  <arg name="make_key" value="$(eval team_key_file == '' and require_auth)"/>
  <arg name="goal_auth" default="false" doc="the robots take goals only as whole sets tagged with the team key (goal_set), which the relay issues: ~goals or its tool goals; needs require_auth (docs/security.md)"/>
  <arg name="goal_max_ahead_s" default="10.0" doc="a goal stamped further ahead of now than this is dropped [s]"/>

  <param name="/use_sim_time" value="$(arg use_sim_time)"/>

  <node if="$(arg sim)" pkg="fcmnet" type="base_sim_node" name="base_sim" output="screen" required="true">
    <param name="robots" value="$(arg robots)"/>
    <param name="goals" value="$(arg goals)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="episodes" value="$(arg episodes)"/>
    <param name="max_steps" value="$(arg max_steps)"/>
    <param name="success_radius" value="$(arg success_radius)"/>
    <param name="tau_s" value="$(arg tau_s)"/>
    <param name="velocity_noise" value="$(arg velocity_noise)"/>
    <param name="latency_s" value="$(arg latency_s)"/>
    <param name="yaw_rad" value="$(arg yaw_rad)"/>
    <param name="goal_rate_hz" value="$(arg goal_rate_hz)"/>
    <param name="freeze_robot" value="$(arg freeze_robot)"/>
    <param name="freeze_at_s" value="$(arg freeze_at_s)"/>
    <param name="lockstep" value="$(arg lockstep)"/>
    <param name="lockstep_timeout_s" value="$(arg lockstep_timeout_s)"/>
    <param name="publish_clock" value="$(arg use_sim_time)"/>
    <param name="world_frame" value="$(arg world_frame)"/>
    <param name="scale_m" value="$(arg scale_m)"/>
    <param name="origin_x_m" value="$(arg origin_x_m)"/>
    <param name="origin_y_m" value="$(arg origin_y_m)"/>
    <param name="origin_yaw_rad" value="$(arg origin_yaw_rad)"/>
    <param name="rate_hz" value="$(arg rate_hz)"/>
  </node>

  <node if="$(arg relay)" pkg="fcmnet" type="goal_relay_node" name="goal_relay" output="screen">
    <param name="robots" value="$(arg robots)"/>
    <param if="$(eval not sim or goal_auth)" name="goals" value="$(arg goals)"/>
    <param if="$(arg goal_auth)" name="team_key_file" value="$(arg key_file)"/>
    <param if="$(arg goal_auth)" name="make_team_key" value="$(arg make_key)"/>
    <param name="success_radius" value="$(arg success_radius)"/>
    <param name="goal_rate_hz" value="$(arg goal_rate_hz)"/>
    <param name="world_frame" value="$(arg world_frame)"/>
    <param name="scale_m" value="$(arg scale_m)"/>
    <param name="origin_x_m" value="$(arg origin_x_m)"/>
    <param name="origin_y_m" value="$(arg origin_y_m)"/>
    <param name="origin_yaw_rad" value="$(arg origin_yaw_rad)"/>
    <param name="rate_hz" value="$(arg rate_hz)"/>
  </node>

  <include file="$(find fcmnet)/launch/deploy_robots.launch">
    <arg name="i" value="0"/>
    <arg name="robots" value="$(arg robots)"/>
    <arg name="weights" value="$(arg weights)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="message_deadline_s" value="$(arg message_deadline_s)"/>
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
    <arg name="team_key_file" value="$(arg key_file)"/>
    <arg name="make_team_key" value="$(arg make_key)"/>
    <arg name="require_auth" value="$(arg require_auth)"/>
    <arg name="goal_auth" value="$(arg goal_auth)"/>
    <arg name="goal_max_ahead_s" value="$(arg goal_max_ahead_s)"/>
  </include>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(arg rviz_config)"/>
</launch>
