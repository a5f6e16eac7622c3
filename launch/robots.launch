<launch>
  <!-- Starts robot i's controller in namespace robot_<i>, then includes itself for i + 1 until
       i = robots - 1 (roslaunch has no loops). Used by team.launch. -->
  <arg name="i"/>
  <arg name="robots"/>
  <arg name="controller" default="oracle"/>
  <arg name="preset" default="reference"/>
  <arg name="skip" default="-1" doc="index of a robot to leave out (tests: a robot that never answers)"/>
  <arg name="weights" default=""/>
  <arg name="task" default="pathfinding" doc="pathfinding | smac (the world's task; the oracle refuses smac)"/>
  <arg name="map" default="3m" doc="policy, task smac: the map"/>
  <arg name="smac_data_dir" default="" doc="policy, task smac: units.json and maps/"/>
  <arg name="init_seed" default="-1"/>
  <arg name="weights_topic" default=""/>
  <arg name="weights_public_key" default="" doc="policy: check the signature of weights from weights_topic with this public key file (docs/security.md); empty: unchecked, with a warning"/>
  <arg name="variant" default="fcmnet"/>
  <arg name="bits" default="0"/>
  <arg name="order" default=""/>
  <arg name="loss" default="-1"/>
  <arg name="binarizer" default=""/>
  <arg name="seed" default="0"/>
  <arg name="message_deadline_s" default="0.02"/>
  <arg name="greedy" default="true"/>
  <arg name="drop_robot" default="-1" doc="this robot drops all its outgoing messages"/>
  <arg name="single_process" default="false" doc="policy: only the parameters; team_node runs the robots"/>
  <arg name="team_key_file" default="" doc="the team key file (docs/security.md); empty: unauthenticated"/>
  <arg name="make_team_key" default="false" doc="make the key file when it is missing (team.launch's default key)"/>
  <arg name="require_auth" default="$(eval team_key_file != '')" doc="false: untagged messages are accepted too"/>

  <group ns="robot_$(arg i)" if="$(eval i != skip)">
    <node if="$(eval controller == 'oracle')" pkg="fcmnet" type="oracle_robot_node" name="oracle"
          respawn="true" respawn_delay="1">
      <param name="index" value="$(arg i)"/>
      <param name="robots" value="$(arg robots)"/>
      <param name="preset" value="$(arg preset)"/>
      <!-- the oracle refuses task smac by name (it plans path-finding only) -->
      <param name="task" value="$(arg task)"/>
      <param if="$(eval team_key_file != '')" name="team_key_file" value="$(arg team_key_file)"/>
      <param name="make_team_key" value="$(arg make_team_key)"/>
      <param name="require_auth" value="$(arg require_auth)"/>
    </node>
    <!-- The policy's parameters are set in its namespace, where policy_node reads them as ~ and
         team_node (single_process) reads them for robot i. -->
    <group if="$(eval controller == 'policy')" ns="policy">
      <param name="index" value="$(arg i)"/>
      <param name="robots" value="$(arg robots)"/>
      <param if="$(eval task == 'smac')" name="task" value="smac"/>
      <param if="$(eval task == 'smac')" name="map" value="$(arg map)"/>
      <param if="$(eval task == 'smac')" name="smac_data_dir" value="$(arg smac_data_dir)"/>
      <param name="weights" value="$(arg weights)"/>
      <!-- init_seed, variant and bits describe fresh weights: set only when used (or changed from
           their defaults), since the node refuses them beside a weight file. -->
      <param if="$(eval int(init_seed) &gt;= 0)" name="init_seed" value="$(arg init_seed)"/>
      <param name="weights_topic" value="$(arg weights_topic)"/>
      <param if="$(eval weights_public_key != '')" name="weights_public_key"
             value="$(arg weights_public_key)"/>
      <param if="$(eval int(init_seed) &gt;= 0 or variant != 'fcmnet')" name="variant"
             value="$(arg variant)"/>
      <param if="$(eval int(init_seed) &gt;= 0 or int(bits) != 0)" name="bits" value="$(arg bits)"/>
      <param name="order" value="$(arg order)"/>
      <param name="loss_prob" value="$(arg loss)"/>
      <param name="binarizer" value="$(arg binarizer)"/>
      <param name="seed" value="$(arg seed)"/>
      <param name="message_deadline_s" value="$(arg message_deadline_s)"/>
      <param name="greedy" value="$(arg greedy)"/>
      <param name="drop_outgoing_prob" value="$(eval 1.0 if i == drop_robot else 0.0)"/>
      <!-- The key file's path only: the key itself never goes on the parameter server. -->
      <param if="$(eval team_key_file != '')" name="team_key_file" value="$(arg team_key_file)"/>
      <param name="make_team_key" value="$(arg make_team_key)"/>
      <param name="require_auth" value="$(arg require_auth)"/>
    </group>
    <node if="$(eval controller == 'policy' and not single_process)" pkg="fcmnet" type="policy_node"
          name="policy" respawn="true" respawn_delay="1"/>
  </group>

  <include if="$(eval i + 1 &lt; robots)" file="$(find fcmnet)/launch/robots.launch">
    <arg name="i" value="$(eval i + 1)"/>
    <arg name="robots" value="$(arg robots)"/>
    <arg name="controller" value="$(arg controller)"/>
    <arg name="preset" value="$(arg preset)"/>
    <arg name="skip" value="$(arg skip)"/>
    <arg name="weights" value="$(arg weights)"/>
    <arg name="task" value="$(arg task)"/>
    <arg name="map" value="$(arg map)"/>
    <arg name="smac_data_dir" value="$(arg smac_data_dir)"/>
    <arg name="init_seed" value="$(arg init_seed)"/>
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
    <arg name="single_process" value="$(arg single_process)"/>
    <arg name="team_key_file" value="$(arg team_key_file)"/>
    <arg name="make_team_key" value="$(arg make_team_key)"/>
    <arg name="require_auth" value="$(arg require_auth)"/>
  </include>
</launch>
