# rostests: each *.test launch file starts its own master (on a free port), the nodes under test and a
# gtest node with bounded waits. Built by the `tests` target, run by ctest.
find_package(rostest REQUIRED)

add_rostest_gtest(test_team_node team_oracle.test test_team_node.cpp)
target_compile_options(test_team_node PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(test_team_node fcmnet_bridge ${catkin_LIBRARIES})
add_rostest(team_silent_robot.test DEPENDENCIES test_team_node)
add_rostest(team_contacts.test DEPENDENCIES test_team_node)
