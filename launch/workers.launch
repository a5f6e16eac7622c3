<launch>
  <!-- rollout_worker nodes for trainer_node in aggregate mode (train.launch workers:=W, or on
       another machine of the same ROS master: see the README, "Rollout workers on other machines").
       Worker i is the node /worker_i; it includes itself for i + 1 until first + workers - 1
       (roslaunch has no loops). Two nodes of one name make ROS 1 shut the older one down: give
       every machine its own range with `first`.
       Example: roslaunch fcmnet workers.launch workers:=2 envs_per_worker:=4 first:=2 -->
  <arg name="workers" default="2" doc="how many workers this launch starts"/>
  <arg name="envs_per_worker" default="4" doc="arenas per worker (must divide the trainer's ppo.num_arenas)"/>
  <arg name="threads" default="1" doc="threads per worker for the batched forwards"/>
  <arg name="first" default="0" doc="index of the first worker (node /worker_FIRST)"/>
  <arg name="abandon_stale" default="true" doc="drop the chunk in progress when newer weights arrive"/>
  <arg name="pause_while_learning" default="true" doc="wait while a lag-0 trainer learns from the worker's version"/>
  <arg name="respawn" default="true" doc="restart a worker that dies (it rejoins as a new session)"/>
  <arg name="launch_prefix" default="" doc="e.g. 'nice -n 10'"/>
  <arg name="training_key_file" default="" doc="authenticated training: the trainer's key file (the same file on every machine); empty: unauthenticated"/>
  <arg name="i" default="$(arg first)"/>

  <node if="$(eval workers > 0)" pkg="fcmnet" type="rollout_worker_node" name="worker_$(arg i)"
        output="screen" respawn="$(arg respawn)" respawn_delay="1" launch-prefix="$(arg launch_prefix)">
    <param name="envs" value="$(arg envs_per_worker)"/>
    <param name="threads" value="$(arg threads)"/>
    <param name="abandon_stale" value="$(arg abandon_stale)"/>
    <param name="pause_while_learning" value="$(arg pause_while_learning)"/>
    <param if="$(eval training_key_file != '')" name="training_key_file"
           value="$(arg training_key_file)"/>
  </node>

  <include if="$(eval i + 1 &lt; first + workers)" file="$(find fcmnet)/launch/workers.launch">
    <arg name="workers" value="$(arg workers)"/>
    <arg name="envs_per_worker" value="$(arg envs_per_worker)"/>
    <arg name="threads" value="$(arg threads)"/>
    <arg name="first" value="$(arg first)"/>
    <arg name="abandon_stale" value="$(arg abandon_stale)"/>
    <arg name="pause_while_learning" value="$(arg pause_while_learning)"/>
    <arg name="respawn" value="$(arg respawn)"/>
    <arg name="launch_prefix" value="$(arg launch_prefix)"/>
    <arg name="training_key_file" value="$(arg training_key_file)"/>
    <arg name="i" value="$(eval i + 1)"/>
  </include>
</launch>
