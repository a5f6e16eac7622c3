<?xml version="1.0"?>
<package format="3">
  <name>fcmnet</name>
  <version>0.1.0</version>
  <description>
    FCMNet (Full Communication Memory Net, Wang and Sartoretti, AAMAS 2022) for ROS 1: a team of
    robots whose communication layer is a set of LSTM channels running through the robots, trained
    with MAPPO on hidden-goal path-finding in a Bullet arena.
  </description>
  <maintainer email="fcmnet@example.org">fcmnet developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <build_depend>eigen</build_depend>
  <build_depend>nlohmann-json-dev</build_depend>
  <build_depend>yaml-cpp</build_depend>
  <build_depend>libsodium-dev</build_depend>
  <exec_depend>libsodium-dev</exec_depend>

  <depend>roscpp</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>geometry_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <depend>tf2</depend>
  <depend>tf2_ros</depend>
  <depend>tf2_msgs</depend>
  <depend>bullet</depend>

  <exec_depend>message_runtime</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>rosout</exec_depend>
  <depend>rosbag</depend>
  <exec_depend>rviz</exec_depend>
  <exec_depend>gnuplot</exec_depend>

  <test_depend>gtest</test_depend>
  <test_depend>rostest</test_depend>
  <test_depend>topic_tools</test_depend>
  <test_depend>benchmark</test_depend>
</package>
