<launch>
  <!-- The training graph of run_training_attacks (test/attack/README.md): trainer_node in aggregate
       mode and one rollout worker (4 arenas = one chunk per update, ~seed fixed, lag 0: lockstep,
       so two runs of it publish the same weights), as the rostest trainer_forged sets one up; 64
       epochs (trainer_tiny.yaml: 4) so that an update lasts longer than the attacker's round.
       training_key: the training key file ("": no key, nothing tagged or checked). -->
  <arg name="training_key" default=""/>
  <arg name="config"/>
  <arg name="run_dir"/>
  <arg name="total_steps" default="2560"/>
  <node pkg="fcmnet" type="trainer_node" name="trainer" output="screen" launch-prefix="nice -n 5"
        required="true">
    <param name="config" value="$(arg config)"/>
    <param name="run_dir" value="$(arg run_dir)"/>
    <param name="mode" value="aggregate"/>
    <param name="training_key_file" value="$(arg training_key)"/>
    <!-- large: every forged chunk must reach the callback (its counters), also on a busy box -->
    <param name="experience_queue_size" value="2000"/>
    <param name="status_period_s" value="1"/>
    <rosparam param="set" subst_value="true">["model.hidden=16", "model.actor_embed=32",
      "model.critic_embed=32", "run.total_steps=$(arg total_steps)", "run.eval_episodes=0",
      "run.checkpoint_every_updates=100", "ppo.epochs=64"]</rosparam>
    <!-- its worker and the attacker (which records every version's weights) -->
    <param name="wait_for_subscribers" value="2"/>
  </node>
  <node pkg="fcmnet" type="rollout_worker_node" name="worker" output="screen"
        launch-prefix="nice -n 10">
    <param name="envs" value="4"/>
    <param name="seed" value="5"/>
    <param name="worker_id" value="/worker"/>
    <param name="training_key_file" value="$(arg training_key)"/>
  </node>
</launch>
