# rostests: each *.test launch file starts its own master (on a free port), the nodes under test and a
# gtest node with bounded waits. Built by the `tests` target, run by ctest.
find_package(rostest REQUIRED)

add_rostest_gtest(test_team_node team_oracle.test test_team_node.cpp)
target_compile_options(test_team_node PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_team_node fcmnet_bridge ${catkin_LIBRARIES})
add_rostest(team_silent_robot.test DEPENDENCIES test_team_node)
add_rostest(team_contacts.test DEPENDENCIES test_team_node)

# Policy team: distributed == centralized, loss, malformed/spoofed messages, a robot that dies.
add_rostest_gtest(test_policy_team policy_n5_fixed.test test_policy_team.cpp
                  test_policy_team_recovery.cpp)
target_compile_options(test_policy_team PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_policy_team fcmnet_bridge ${catkin_LIBRARIES})
foreach(t policy_n2_fixed policy_n2_random policy_n3_fixed policy_n3_random policy_n5_random
          policy_drop_robot policy_loss_injected policy_binarized policy_binarized_stochastic
          policy_kill_robot policy_n3_shipped
          policy_single_n5_fixed policy_single_n3_random policy_single_drop_robot
          policy_single_n8_shipped)
  add_rostest(${t}.test DEPENDENCIES test_policy_team)
endforeach()
# An authenticated team (docs/security.md), with a test key made here: 32 random characters (a
# test key, not a strong one), mode 0600 as the nodes require. The other rostests run
# unauthenticated (no team_key_file).
set(FCMNET_TEST_TEAM_KEY ${CMAKE_BINARY_DIR}/test_team.key)
if(NOT EXISTS ${FCMNET_TEST_TEAM_KEY})
  string(RANDOM LENGTH 32 test_key)
  file(WRITE ${FCMNET_TEST_TEAM_KEY} "${test_key}")
endif()
execute_process(COMMAND chmod 600 ${FCMNET_TEST_TEAM_KEY})
add_rostest(policy_n3_auth.test ARGS team_key_file:=${FCMNET_TEST_TEAM_KEY}
            DEPENDENCIES test_policy_team)
# A restarted world followed by the running robots under auth (docs/security.md, "Runs").
add_executable(test_run_identity EXCLUDE_FROM_ALL test_run_identity.cpp)
target_compile_options(test_run_identity PRIVATE ${FCMNET_WARNINGS})
target_include_directories(test_run_identity PRIVATE ${GTEST_INCLUDE_DIRS})
target_link_libraries(test_run_identity ${GTEST_LIBRARIES} fcmnet_bridge ${catkin_LIBRARIES})
add_dependencies(tests test_run_identity)
add_rostest(run_identity.test ARGS team_key_file:=${FCMNET_TEST_TEAM_KEY}
            DEPENDENCIES test_run_identity)

# team_node's lazy tags: a message is tagged exactly when roscpp serializes it (own_messages.h).
add_rostest_gtest(test_own_messages own_messages.test test_own_messages.cpp)
target_compile_options(test_own_messages PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_own_messages fcmnet_bridge ${catkin_LIBRARIES})

# The lock that keeps roscpp from linking a subscription twice when one thread advertises its
# topic while another subscribes to it (topic_setup.h; team_node's robots start side by side).
add_rostest_gtest(test_topic_setup topic_setup.test test_topic_setup.cpp)
target_compile_options(test_topic_setup PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_topic_setup fcmnet_bridge ${catkin_LIBRARIES})

# trainer_node (embedded) and policy nodes following its weights topic, the weights signed with a
# test key pair that `fcmnet signkey` makes here (docs/security.md, "Signed weights").
set(FCMNET_TEST_WEIGHTS_KEY ${CMAKE_BINARY_DIR}/test_weights)
add_custom_command(
  OUTPUT ${FCMNET_TEST_WEIGHTS_KEY}.secret ${FCMNET_TEST_WEIGHTS_KEY}.pub
  COMMAND ${CMAKE_COMMAND} -E rm -f ${FCMNET_TEST_WEIGHTS_KEY}.secret ${FCMNET_TEST_WEIGHTS_KEY}.pub
  COMMAND fcmnet signkey --secret ${FCMNET_TEST_WEIGHTS_KEY}.secret
          --public ${FCMNET_TEST_WEIGHTS_KEY}.pub
  DEPENDS fcmnet)
add_custom_target(fcmnet_test_weights_key
                  DEPENDS ${FCMNET_TEST_WEIGHTS_KEY}.secret ${FCMNET_TEST_WEIGHTS_KEY}.pub)
# (add_rostest_gtest passes no launch arguments: its steps, with ARGS.)
include_directories(${GTEST_INCLUDE_DIRS})
add_executable(test_trainer_node EXCLUDE_FROM_ALL test_trainer_node.cpp)
target_compile_options(test_trainer_node PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_trainer_node ${GTEST_LIBRARIES} fcmnet_bridge ${catkin_LIBRARIES})
add_dependencies(test_trainer_node fcmnet_test_weights_key)
add_dependencies(tests test_trainer_node)
add_rostest(trainer_team.test ARGS weights_key:=${FCMNET_TEST_WEIGHTS_KEY}
            DEPENDENCIES test_trainer_node)

# trainer_node in aggregate mode with rollout workers (one killed and respawned mid-run).
add_rostest_gtest(test_trainer_workers trainer_workers.test test_trainer_workers.cpp)
target_compile_options(test_trainer_workers PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_trainer_workers fcmnet_bridge ${catkin_LIBRARIES})
add_rostest(trainer_local_worker.test DEPENDENCIES test_trainer_workers)
# SMAC over ROS: lockstep aggregate training on 3m gives an in-process Trainer's weights.
add_rostest_gtest(test_trainer_smac trainer_smac.test test_trainer_smac.cpp)
target_compile_options(test_trainer_smac PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_trainer_smac fcmnet_bridge ${catkin_LIBRARIES})

# Authenticated training under a forger (docs/security.md, "Authenticated training"): two
# lockstep aggregate runs, one attacked, give the same weights; the training key is the test team
# key made above.
add_executable(test_trainer_forged EXCLUDE_FROM_ALL test_trainer_forged.cpp)
target_compile_options(test_trainer_forged PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_trainer_forged ${GTEST_LIBRARIES} fcmnet_bridge ${catkin_LIBRARIES})
add_dependencies(tests test_trainer_forged)
add_rostest(trainer_forged.test ARGS training_key:=${FCMNET_TEST_TEAM_KEY}
            DEPENDENCIES test_trainer_forged)

# The two aggregate-mode tests each run a trainer flat out and rollout workers at a lower
# priority: on 2 cores, run side by side, one starved the other's worker past its 60 s bound
# (seen once in a CI run). ctest runs them one after the other.
set_tests_properties(
  _ctest_fcmnet_rostest_test_ros_trainer_workers.test
  _ctest_fcmnet_rostest_test_ros_trainer_local_worker.test
  _ctest_fcmnet_rostest_test_ros_trainer_smac.test
  PROPERTIES RESOURCE_LOCK fcmnet_aggregate_trainer)

# Deploy mode: deploy_node per robot on base_sim_node's simulated bases (simulated time).
add_rostest_gtest(test_deploy deploy_solve.test test_deploy.cpp test_deploy_safety.cpp
                  test_deploy_goals.cpp)
target_compile_options(test_deploy PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_deploy fcmnet_bridge ${catkin_LIBRARIES})
add_rostest(deploy_noise_latency.test DEPENDENCIES test_deploy)
add_rostest(deploy_safety.test DEPENDENCIES test_deploy)
add_rostest(deploy_tf_goals.test DEPENDENCIES test_deploy)
add_rostest(deploy_deadline.test DEPENDENCIES test_deploy)
add_rostest(deploy_wall_clock.test DEPENDENCIES test_deploy)
add_rostest(deploy_goal_stale.test DEPENDENCIES test_deploy)
add_rostest(deploy_relay.test DEPENDENCIES test_deploy)
add_rostest(deploy_diff_drive.test DEPENDENCIES test_deploy)
# Deploy mode's tagged goals (docs/security.md, "Deploy mode: stop and goals").
add_rostest_gtest(test_deploy_security deploy_goal_auth.test test_deploy_security.cpp)
target_compile_options(test_deploy_security PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_deploy_security fcmnet_bridge ${catkin_LIBRARIES})

# The attack suite (test/attack/README.md): a 5-robot team.launch team, clean and under each attack
# (spoofed channel messages, injected actions, an action flood, replays, a far-future observation,
# an 80 MB action, a replay of another run), with the key; the same team in one team_node; and
# without the key, where every attack the key defends must harm the team. Named without
# "_rostest_" so that scripts/test never reruns a failing attack suite as FLAKY (a suite that
# passes on its second try has found something).
add_test(NAME fcmnet_attack_suite
         COMMAND ${CMAKE_BINARY_DIR}/catkin_generated/env_cached.sh /usr/bin/python3
                 ${PROJECT_SOURCE_DIR}/test/attack/run_attacks)
# The same team in one team_node process (the robots' gates, the lazy tags of own_messages.h).
# Each run is a loaded 2-core machine's worth of flood: one after the other.
add_test(NAME fcmnet_attack_suite_single_process
         COMMAND ${CMAKE_BINARY_DIR}/catkin_generated/env_cached.sh /usr/bin/python3
                 ${PROJECT_SOURCE_DIR}/test/attack/run_attacks --single-process
                 --modes spoof,inject,flood,replay,oversize)
# require_auth:=false: the suite proves it can fail (episodes capped at 100 steps).
add_test(NAME fcmnet_attack_suite_no_auth
         COMMAND ${CMAKE_BINARY_DIR}/catkin_generated/env_cached.sh /usr/bin/python3
                 ${PROJECT_SOURCE_DIR}/test/attack/run_attacks --no-auth --max-steps 100
                 --modes spoof,inject,farfuture,crossrun)
# Deploy mode (test/attack/README.md): a deploy.launch team's goals and stop under forged goal
# sets, goals and stop lifts, with the team key (every attack refused and counted) and without
# it (every attack must succeed).
add_test(NAME fcmnet_attack_suite_deploy
         COMMAND ${CMAKE_BINARY_DIR}/catkin_generated/env_cached.sh /usr/bin/python3
                 ${PROJECT_SOURCE_DIR}/test/attack/run_deploy_attacks)
add_test(NAME fcmnet_attack_suite_deploy_no_auth
         COMMAND ${CMAKE_BINARY_DIR}/catkin_generated/env_cached.sh /usr/bin/python3
                 ${PROJECT_SOURCE_DIR}/test/attack/run_deploy_attacks --no-auth)
# Training (test/attack/README.md): trainer_node (aggregate) and a seeded worker, clean and under
# forged chunks and statuses; with a training key the weights equal the clean run's and every
# forgery is counted, without one the forged chunks must change the weights.
add_test(NAME fcmnet_attack_suite_training
         COMMAND ${CMAKE_BINARY_DIR}/catkin_generated/env_cached.sh /usr/bin/python3
                 ${PROJECT_SOURCE_DIR}/test/attack/run_training_attacks)
add_test(NAME fcmnet_attack_suite_training_no_auth
         COMMAND ${CMAKE_BINARY_DIR}/catkin_generated/env_cached.sh /usr/bin/python3
                 ${PROJECT_SOURCE_DIR}/test/attack/run_training_attacks --no-auth)
set_tests_properties(fcmnet_attack_suite fcmnet_attack_suite_single_process
                     fcmnet_attack_suite_no_auth fcmnet_attack_suite_deploy
                     fcmnet_attack_suite_deploy_no_auth
                     PROPERTIES TIMEOUT 500 RESOURCE_LOCK fcmnet_attack_suite)
set_tests_properties(fcmnet_attack_suite_training fcmnet_attack_suite_training_no_auth
                     PROPERTIES TIMEOUT 200 RESOURCE_LOCK fcmnet_attack_suite)

# SMAC on ROS (~task smac): a 3m team's actions are the in-process model's greedy actions.
add_rostest_gtest(test_smac_team smac_team.test test_smac_team.cpp)
target_compile_options(test_smac_team PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_smac_team fcmnet_bridge ${catkin_LIBRARIES})
add_rostest(smac_team_single.test DEPENDENCIES test_smac_team)
