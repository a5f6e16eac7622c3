<launch>
  <!-- MAPPO training over ROS (trainer_node, embedded mode: vectorized arenas in its own process,
       the same results as `fcmnet train` for the same config). It publishes versioned weights on
       the latched topic fcmnet/weights and its progress on fcmnet/trainer_status.
       Example: roslaunch fcmnet train.launch run_dir:=runs/ros1 set:="run.total_steps=2e6"
       With team:=true a simulated team of policy nodes follows the weights as they are trained
       (robots must equal the config's model.num_agents).
       With workers:=W (W > 0) the trainer runs in aggregate mode: W rollout_worker nodes of
       envs_per_worker arenas each collect the experience (launch/workers.launch; more workers can
       join from other machines), e.g.
       roslaunch fcmnet train.launch run_dir:=$PWD/runs/w2 workers:=2 envs_per_worker:=8 -->
  <arg name="config" default="$(find fcmnet)/config/pathfinding.yaml" doc="training options (YAML); empty with resume: the run's own"/>
  <arg name="run_dir" doc="run directory: options, metrics.csv, checkpoints/, weights.safetensors"/>
  <arg name="resume" default="false" doc="continue the run in run_dir from its newest checkpoint"/>
  <arg name="set" default="" doc="overrides, whitespace-separated section.key=value items"/>
  <arg name="exit_when_done" default="true" doc="end the launch when run.total_steps is reached"/>
  <arg name="team" default="false" doc="also run world + policy nodes following fcmnet/weights"/>
  <arg name="robots" default="5" doc="team: team size (= model.num_agents)"/>
  <arg name="message_deadline_s" default="0.02" doc="team: deadline per chain position [s]"/>
  <arg name="workers" default="0" doc="rollout workers on this machine; > 0: aggregate mode"/>
  <arg name="envs_per_worker" default="4" doc="workers: arenas each (divides ppo.num_arenas)"/>
  <arg name="worker_threads" default="1" doc="workers: threads each"/>
  <arg name="mode" default="$(eval 'aggregate' if workers > 0 else 'embedded')"
       doc="embedded | aggregate (aggregate with workers:=0: only workers from elsewhere)"/>
  <arg name="max_policy_lag" default="0" doc="aggregate: oldest usable chunk version = current - this"/>
  <arg name="local_envs" default="0" doc="aggregate: the trainer also collects with this many arenas itself"/>
  <arg name="local_wait_s" default="1.0" doc="aggregate with local_envs: wait this long for workers before collecting more of an update itself"/>
  <arg name="weights_secret_key_file" default="" doc="sign the published weights with this secret key file (fcmnet signkey; docs/security.md); empty: unsigned, with a warning"/>
  <arg name="weights_public_key" default="" doc="team: the robots check the weights' signature with this public key file (the secret key's pair)"/>
  <arg name="training_key_file" default="" doc="authenticated training: the trainer and the workers tag and check chunks, statuses and weights with this key file (fcmnet keygen, mode 0600; docs/security.md); empty: unauthenticated"/>
  <arg name="status_period_s" default="5.0" doc="republish fcmnet/trainer_status when none went out for this long (0: off) [s]"/>

  <node pkg="fcmnet" type="trainer_node" name="trainer" output="screen" required="true">
    <param name="config" value="$(arg config)"/>
    <param name="run_dir" value="$(arg run_dir)"/>
    <param name="resume" value="$(arg resume)"/>
    <param name="set" value="$(arg set)"/>
    <param name="exit_when_done" value="$(arg exit_when_done)"/>
    <param name="mode" value="$(arg mode)"/>
    <!-- aggregate mode's own parameters: set only there (an embedded trainer refuses them) -->
    <param if="$(eval mode == 'aggregate')" name="max_policy_lag" value="$(arg max_policy_lag)"/>
    <param if="$(eval mode == 'aggregate')" name="local_envs" value="$(arg local_envs)"/>
    <param if="$(eval mode == 'aggregate')" name="local_wait_s" value="$(arg local_wait_s)"/>
    <param name="status_period_s" value="$(arg status_period_s)"/>
    <param if="$(eval weights_secret_key_file != '')" name="weights_secret_key_file"
           value="$(arg weights_secret_key_file)"/>
    <param if="$(eval training_key_file != '')" name="training_key_file"
           value="$(arg training_key_file)"/>
  </node>

  <include if="$(eval workers > 0)" file="$(find fcmnet)/launch/workers.launch">
    <arg name="workers" value="$(arg workers)"/>
    <arg name="envs_per_worker" value="$(arg envs_per_worker)"/>
    <arg name="threads" value="$(arg worker_threads)"/>
    <arg name="training_key_file" value="$(arg training_key_file)"/>
  </include>

  <include if="$(arg team)" file="$(find fcmnet)/launch/team.launch">
    <arg name="robots" value="$(arg robots)"/>
    <arg name="controller" value="policy"/>
    <arg name="weights_topic" value="true"/>
    <arg name="weights_public_key" value="$(arg weights_public_key)"/>
    <arg name="message_deadline_s" value="$(arg message_deadline_s)"/>
    <arg name="required" value="false"/>
  </include>
</launch>
