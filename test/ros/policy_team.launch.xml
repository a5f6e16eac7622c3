<launch>
  <!-- Shared by the policy_*.test files: a team of policy nodes with freshly initialised weights
       (or the weights file `weights`) under world_node, and the test node that replays every step
       centrally. -->
  <arg name="robots"/>
  <arg name="order" default="fixed"/>
  <arg name="loss" default="-1"/>
  <arg name="bits" default="0"/>
  <arg name="binarizer" default=""/>
  <arg name="variant" default="fcmnet"/>
  <arg name="drop_robot" default="-1"/>
  <arg name="expect_lost" default="none"/>
  <arg name="inject_bad" default="false"/>
  <arg name="kill_robot" default="-1"/>
  <arg name="deadline_s" default="1.0"/>
  <!-- Generous per-hop deadline: ctest runs two rostests at once on two cores, and a test that
       expects no lost message must not fail because the machine was busy. -->
  <arg name="message_deadline_s" default="0.2"/>
  <!-- The test node replays every step centrally (and may record a bag): a lockstep team steps
       1-10 thousand times a second, faster than it can follow on a loaded machine, and messages
       dropped on their way to it cost it whole episodes. The cap leaves the deadlines as they are;
       the n = 2 tests run uncapped (0), as fast as lockstep goes. -->
  <arg name="max_rate_hz" default="400"/>
  <arg name="min_steps" default="150"/>
  <arg name="logit_rel_tol" default="1.0e-5" doc="largest relative logit difference from the centralized model (float rounding)"/>
  <arg name="test_name"/>
  <arg name="weights" default="" doc="a weights file for the team (a shipped team); empty: init_seed 11"/>
  <arg name="init_seed" value="$(eval 11 if weights == '' else -1)"/>
  <arg name="record_bag" default=""/>
  <arg name="single_process" default="false" doc="the team in one team_node process"/>
  <arg name="team_key_file" default="" doc="the team key file; empty: team.launch's default key"/>
  <include file="$(find fcmnet)/launch/team.launch">
    <arg name="robots" value="$(arg robots)"/>
    <arg name="controller" value="policy"/>
    <arg name="init_seed" value="$(arg init_seed)"/>
    <arg name="weights" value="$(arg weights)"/>
    <arg name="variant" value="$(arg variant)"/>
    <arg name="bits" value="$(arg bits)"/>
    <arg name="binarizer" value="$(arg binarizer)"/>
    <arg name="order" value="$(arg order)"/>
    <arg name="loss" value="$(arg loss)"/>
    <arg name="seed" value="5"/>
    <arg name="drop_robot" value="$(arg drop_robot)"/>
    <arg name="deadline_s" value="$(arg deadline_s)"/>
    <arg name="max_rate_hz" value="$(arg max_rate_hz)"/>
    <arg name="message_deadline_s" value="$(arg message_deadline_s)"/>
    <arg name="max_steps" value="120"/>
    <arg name="required" value="false"/>
    <arg name="single_process" value="$(arg single_process)"/>
    <arg name="team_key_file" value="$(arg team_key_file)"/>
    <arg name="services" value="true"/>
  </include>
  <test test-name="$(arg test_name)" pkg="fcmnet" type="test_policy_team" time-limit="150">
    <param name="robots" value="$(arg robots)"/>
    <param name="init_seed" value="$(arg init_seed)"/>
    <param name="weights" value="$(arg weights)"/>
    <param name="variant" value="$(arg variant)"/>
    <param name="bits" value="$(arg bits)"/>
    <param name="binarizer" value="$(arg binarizer)"/>
    <param name="order" value="$(arg order)"/>
    <param name="loss_prob" value="$(arg loss)"/>
    <param name="seed" value="5"/>
    <param name="min_steps" value="$(arg min_steps)"/>
    <param name="logit_rel_tol" value="$(arg logit_rel_tol)"/>
    <param name="expect_lost" value="$(arg expect_lost)"/>
    <param name="drop_robot" value="$(arg drop_robot)"/>
    <param name="inject_bad" value="$(arg inject_bad)"/>
    <param name="kill_robot" value="$(arg kill_robot)"/>
    <param name="timeout_s" value="60"/>
    <param name="max_rate_hz" value="$(arg max_rate_hz)"/>
    <param name="record_bag" value="$(arg record_bag)"/>
    <param name="team_key_file" value="$(arg team_key_file)"/>
  </test>
</launch>
