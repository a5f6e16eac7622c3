<launch>
  <!-- MAPPO training over ROS (trainer_node, embedded mode: vectorized arenas in its own process,
       the same results as `fcmnet train` for the same config). It publishes versioned weights on
       the latched topic fcmnet/weights and its progress on fcmnet/trainer_status.
       Example: roslaunch fcmnet train.launch run_dir:=runs/ros1 set:="run.total_steps=2e6"
       With team:=true a simulated team of policy nodes follows the weights as they are trained
       (robots must equal the config's model.num_agents). -->
  <arg name="config" default="$(find fcmnet)/config/pathfinding.yaml" doc="training options (YAML); empty with resume: the run's own"/>
  <arg name="run_dir" doc="run directory: options, metrics.csv, checkpoints/, weights.safetensors"/>
  <arg name="resume" default="false" doc="continue the run in run_dir from its newest checkpoint"/>
  <arg name="set" default="" doc="overrides, whitespace-separated section.key=value items"/>
  <arg name="exit_when_done" default="true" doc="end the launch when run.total_steps is reached"/>
  <arg name="team" default="false" doc="also run world + policy nodes following fcmnet/weights"/>
  <arg name="robots" default="5" doc="team: team size (= model.num_agents)"/>
  <arg name="message_deadline_s" default="0.02" doc="team: deadline per chain position [s]"/>

  <node pkg="fcmnet" type="trainer_node" name="trainer" output="screen" required="true">
    <param name="config" value="$(arg config)"/>
    <param name="run_dir" value="$(arg run_dir)"/>
    <param name="resume" value="$(arg resume)"/>
    <param name="set" value="$(arg set)"/>
    <param name="exit_when_done" value="$(arg exit_when_done)"/>
  </node>

  <include if="$(arg team)" file="$(find fcmnet)/launch/team.launch">
    <arg name="robots" value="$(arg robots)"/>
    <arg name="controller" value="policy"/>
    <arg name="weights_topic" value="true"/>
    <arg name="message_deadline_s" value="$(arg message_deadline_s)"/>
    <arg name="required" value="false"/>
  </include>
</launch>
