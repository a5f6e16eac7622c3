<launch>
  <!-- A simulated team: world_node (the Bullet arena, or a SMAC map with task:=smac) plus one
       controller node per robot, each in its namespace robot_<i>.
       Examples: roslaunch fcmnet team.launch robots:=5 rviz:=true
                 roslaunch fcmnet team.launch task:=smac map:=3m rviz:=true -->
  <arg name="task" default="pathfinding" doc="pathfinding (the arena) | smac (a SMAC map: docs/smac.md; controller policy only)"/>
  <arg name="map" default="3m" doc="task smac: the map (config/smac/maps/&lt;map&gt;.json): 2m_vs_1z, 3m, 2c_vs_64zg, 3s_vs_3z, 3s_vs_4z, 10m_vs_11m, 5m_vs_6m"/>
  <arg name="smac_data_dir" default="$(find fcmnet)/config/smac" doc="task smac: units.json and maps/"/>
  <!-- SMAC: the agents are the number the map's name starts with (3m: 3, 10m_vs_11m: 10). -->
  <arg name="robots" default="$(eval (int(map[:2]) if map[:2].isdigit() else int(map[:1])) if task == 'smac' else 5)" doc="team size n, 2..16 (task smac: the map's agent count)"/>
  <arg name="seed" default="0" doc="arena seed"/>
  <arg name="rviz" default="false" doc="start rviz with rviz/team.rviz"/>
  <arg name="controller" default="policy" doc="policy: FCMNet policy nodes; oracle: scripted robots that know their own goal"/>
  <arg name="weights" default="" doc="policy: weight file (safetensors); task smac: a SMAC run's weights for the map; without weights, init_seed and weights_topic the map's shipped team (3m: models/smac_3m_fcmnet.safetensors), else untrained weights from init_seed 1; path-finding: empty, with no init_seed and no weights_topic: the shipped team of this size (n = 5: models/fcmnet_fixed.safetensors; others: models/fcmnet_n&lt;N&gt;_noexpert.safetensors, where shipped)"/>
  <arg name="init_seed" default="-1" doc="policy without weights: fresh weights from this seed (testing)"/>
  <arg name="variant" default="fcmnet" doc="policy with init_seed: fcmnet | nocomm (an error beside weights)"/>
  <arg name="bits" default="0" doc="policy with init_seed: 0 or 20 (binarized messages; an error beside weights)"/>
  <arg name="weights_topic" default="" doc="policy: follow this fcmnet/Weights topic (true: fcmnet/weights, the trainer's); without weights and init_seed the robots wait for it"/>
  <arg name="weights_public_key" default="" doc="policy with weights_topic: the trainer's weights public key file (fcmnet signkey; docs/security.md): unsigned or badly signed weights are dropped; empty: not checked, with a warning"/>
  <arg name="order" default="" doc="policy: fixed | random (empty: as in the weights)"/>
  <arg name="loss" default="-1" doc="policy: message loss probability (negative: as in the weights)"/>
  <arg name="binarizer" default="" doc="policy, binarized models: sign | stochastic (empty: as in the weights)"/>
  <arg name="message_deadline_s" default="0.02" doc="policy: deadline per chain position [s]"/>
  <arg name="greedy" default="true" doc="policy: argmax actions (false: sample)"/>
  <arg name="drop_robot" default="-1" doc="policy: this robot drops all its outgoing messages (fault injection)"/>
  <arg name="max_steps" default="1024" doc="episode time limit [steps]"/>
  <arg name="preset" default="reference" doc="reference | bullet_contacts"/>
  <arg name="episodes" default="0" doc="world stops (and the launch ends) after this many episodes; 0 = forever"/>
  <arg name="deadline_s" default="1.0" doc="how long the world waits for a step's actions [s]"/>
  <arg name="rate_hz" default="0" doc="0: lockstep; else a fixed control rate [Hz]"/>
  <arg name="max_rate_hz" default="0" doc="lockstep: at most this many steps per second, wall clock (0: no cap) [Hz]"/>
  <arg name="world_frame" default="world"/>
  <arg name="walls" default="false" doc="bullet_contacts only: static walls around the arena"/>
  <arg name="wait_for_robots_s" default="10.0" doc="at start, wait this long for the robots to connect [s]"/>
  <arg name="required" default="true" doc="end the whole launch when the world node exits"/>
  <arg name="skip" default="-1" doc="leave robot i's controller out (a robot that never answers)"/>
  <arg name="team_key_file" default="" doc="the team key file, the same file on every machine (mode 0600, fcmnet keygen --out FILE; docs/security.md); empty: $ROS_HOME/fcmnet_team.key, made (0600) when missing: a key for a team on this machine"/>
  <arg name="require_auth" default="true" doc="false: an unauthenticated team (every node warns at start-up): no key unless team_key_file is given, and then untagged messages are accepted too"/>
  <arg name="services" default="false" doc="the world offers ~pause and ~reset (std_srvs: any node can call them; docs/security.md)"/>
  <!-- The key's path (never the key: the parameter server is readable by every node). -->
  <arg name="key_file" value="$(eval team_key_file if team_key_file != '' else ((optenv('ROS_HOME', env('HOME') + '/.ros') + '/fcmnet_team.key') if require_auth else ''))"/>
  <arg name="make_key" value="$(eval team_key_file == '' and require_auth)"/>
  <arg name="single_process" default="false" doc="policy: the world and all robots in one process (team_node): in-process hops, no TCPROS between them; no per-robot respawn"/>

  <!-- The shipped trained teams are the default policy: n = 5 is models/fcmnet_fixed.safetensors,
       every other size in shipped_sizes models/fcmnet_n<N>_noexpert.safetensors (the gtest
       ShippedModels.TheLaunchFilesKnowEveryShippedTeamSize keeps the list equal to models/).
       Other team sizes need weights (or init_seed / weights_topic), or controller:=oracle. -->
  <arg name="shipped_sizes" value="5 2 3 8"/>
  <arg name="shipped_weights" value="$(eval (find('fcmnet') + ('/models/fcmnet_fixed.safetensors' if int(robots) == 5 else '/models/fcmnet_n' + str(robots) + '_noexpert.safetensors')) if str(robots) in str(shipped_sizes).split() else '')"/>
  <!-- SMAC: the shipped team of a map is models/smac_<map>_fcmnet.safetensors (docs/smac.md);
       a map without one gets untrained weights from init_seed 1. -->
  <arg name="shipped_smac_maps" value="3m"/>
  <arg name="shipped_smac_weights" value="$(eval find('fcmnet') + '/models/smac_' + map + '_fcmnet.safetensors' if map in str(shipped_smac_maps).split() else '')"/>
  <arg name="no_weights" value="$(eval controller == 'policy' and weights == '' and int(init_seed) &lt; 0 and weights_topic == '')"/>
  <arg name="default_weights" value="$(eval (shipped_weights if task != 'smac' else shipped_smac_weights) if no_weights else weights)"/>
  <arg name="default_init_seed" value="$(eval 1 if (no_weights and task == 'smac' and shipped_smac_weights == '') else init_seed)"/>

  <param name="/use_sim_time" value="true"/>

  <arg name="world_type" value="$(eval 'team_node' if (single_process and controller == 'policy') else 'world_node')"/>
  <node pkg="fcmnet" type="$(arg world_type)" name="world" output="screen" required="$(arg required)">
    <rosparam command="load" file="$(find fcmnet)/config/world.yaml"/>
    <param if="$(eval task == 'smac')" name="task" value="smac"/>
    <param if="$(eval task == 'smac')" name="map" value="$(arg map)"/>
    <param if="$(eval task == 'smac')" name="smac_data_dir" value="$(arg smac_data_dir)"/>
    <param name="robots" value="$(arg robots)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="max_steps" value="$(arg max_steps)"/>
    <param name="preset" value="$(arg preset)"/>
    <param name="max_episodes" value="$(arg episodes)"/>
    <param name="deadline_s" value="$(arg deadline_s)"/>
    <param name="rate_hz" value="$(arg rate_hz)"/>
    <param name="max_rate_hz" value="$(arg max_rate_hz)"/>
    <param name="world_frame" value="$(arg world_frame)"/>
    <param name="walls" value="$(arg walls)"/>
    <param name="wait_for_robots_s" value="$(arg wait_for_robots_s)"/>
    <param name="enable_services" value="$(arg services)"/>
    <param if="$(eval key_file != '')" name="team_key_file" value="$(arg key_file)"/>
    <param name="make_team_key" value="$(arg make_key)"/>
    <param name="require_auth" value="$(arg require_auth)"/>
  </node>

  <include file="$(find fcmnet)/launch/robots.launch">
    <arg name="i" value="0"/>
    <arg name="robots" value="$(arg robots)"/>
    <arg name="controller" value="$(arg controller)"/>
    <arg name="preset" value="$(arg preset)"/>
    <arg name="skip" value="$(arg skip)"/>
    <arg name="weights" value="$(arg default_weights)"/>
    <arg name="init_seed" value="$(arg default_init_seed)"/>
    <arg name="task" value="$(arg task)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="smac_data_dir" value="$(arg smac_data_dir)"/>
    <arg name="weights_topic" value="$(arg weights_topic)"/>
    <arg name="weights_public_key" value="$(arg weights_public_key)"/>
    <arg name="variant" value="$(arg variant)"/>
    <arg name="bits" value="$(arg bits)"/>
    <arg name="order" value="$(arg order)"/>
    <arg name="loss" value="$(arg loss)"/>
    <arg name="binarizer" value="$(arg binarizer)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="message_deadline_s" value="$(arg message_deadline_s)"/>
    <arg name="greedy" value="$(arg greedy)"/>
    <arg name="drop_robot" value="$(arg drop_robot)"/>
    <arg name="single_process" value="$(eval single_process and controller == 'policy')"/>
    <arg name="team_key_file" value="$(arg key_file)"/>
    <arg name="make_team_key" value="$(arg make_key)"/>
    <arg name="require_auth" value="$(arg require_auth)"/>
  </include>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find fcmnet)/rviz/team.rviz"/>
</launch>
