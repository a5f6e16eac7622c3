<launch>
  <!-- Starts robot i's controller in namespace robot_<i>, then includes itself for i + 1 until
       i = robots - 1 (roslaunch has no loops). Used by team.launch. -->
  <arg name="i"/>
  <arg name="robots"/>
  <arg name="controller" default="oracle"/>
  <arg name="preset" default="reference"/>
  <arg name="skip" default="-1" doc="index of a robot to leave out (tests: a robot that never answers)"/>

  <group ns="robot_$(arg i)" if="$(eval i != skip)">
    <node if="$(eval controller == 'oracle')" pkg="fcmnet" type="oracle_robot_node" name="oracle"
          respawn="true" respawn_delay="1">
      <param name="index" value="$(arg i)"/>
      <param name="robots" value="$(arg robots)"/>
      <param name="preset" value="$(arg preset)"/>
    </node>
  </group>

  <include if="$(eval i + 1 &lt; robots)" file="$(find fcmnet)/launch/robots.launch">
    <arg name="i" value="$(eval i + 1)"/>
    <arg name="robots" value="$(arg robots)"/>
    <arg name="controller" value="$(arg controller)"/>
    <arg name="preset" value="$(arg preset)"/>
    <arg name="skip" value="$(arg skip)"/>
  </include>
</launch>
