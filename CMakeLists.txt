cmake_minimum_required(VERSION 3.16)
project(fcmnet CXX)

# ---------------------------------------------------------------------------------------------------
# Build settings
# ---------------------------------------------------------------------------------------------------
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
option(FCMNET_NATIVE "Compile with -march=native (Eigen falls back to SSE2 without it: 3.3x slower)" ON)
if(FCMNET_NATIVE)
  add_compile_options(-march=native)
endif()
# The model's kernels have an AVX-512 path and an AVX2 + FMA path (src/model/lstm_kernels.h). OFF: -mno-avx512f after -march=native, the AVX2 path on an AVX-512 machine
# (for measuring it; the tests build both paths anyway, see FCMNET_NOAVX512_TESTS below).
option(FCMNET_AVX512 "Use AVX-512 where -march=native has it (OFF: the AVX2 + FMA path)" ON)
include(CheckCXXCompilerFlag)
check_cxx_compiler_flag(-mno-avx512f FCMNET_HAVE_MNO_AVX512F)
if(NOT FCMNET_AVX512 AND FCMNET_HAVE_MNO_AVX512F)
  add_compile_options(-mno-avx512f)
endif()
# Our own code: warnings are errors. Third-party headers are included as SYSTEM below.
set(FCMNET_WARNINGS -Wall -Wextra -Werror)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # GCC 12 reports false "may be used uninitialized" inside its own AVX-512 intrinsics when Eigen's
  # kernels are inlined into our code (avx512fintrin.h, `__Y`); it is not about our code.
  list(APPEND FCMNET_WARNINGS -Wno-maybe-uninitialized)
endif()
# The targets that include src/model/lstm_kernels.h (the model's library, its tests, bench_model):
# GCC 12's false positives inside Eigen's inlined AVX-512 intrinsics (see that header).
set(FCMNET_KERNEL_WARNINGS)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set(FCMNET_KERNEL_WARNINGS -Wno-array-bounds -Wno-stringop-overflow)
endif()

# ---------------------------------------------------------------------------------------------------
# Dependencies
# ---------------------------------------------------------------------------------------------------
set(FCMNET_CATKIN_DEPS
  roscpp std_msgs std_srvs geometry_msgs nav_msgs visualization_msgs diagnostic_msgs rosgraph_msgs
  tf2 tf2_ros tf2_msgs rosbag message_runtime)
find_package(catkin REQUIRED COMPONENTS
  roscpp std_msgs std_srvs geometry_msgs nav_msgs visualization_msgs diagnostic_msgs rosgraph_msgs
  tf2 tf2_ros tf2_msgs rosbag message_generation)
find_package(Eigen3 REQUIRED)
find_package(Bullet REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(Threads REQUIRED)
find_package(benchmark QUIET)
# libsodium: the team key's message authentication (crypto_auth, HMAC-SHA512-256; core/team_auth.h).
find_package(PkgConfig REQUIRED)
pkg_check_modules(SODIUM REQUIRED IMPORTED_TARGET libsodium)

file(GLOB FCMNET_MSG_FILES RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}/msg CONFIGURE_DEPENDS msg/*.msg)
file(GLOB FCMNET_SRV_FILES RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}/srv CONFIGURE_DEPENDS srv/*.srv)
if(FCMNET_MSG_FILES)
  add_message_files(FILES ${FCMNET_MSG_FILES})
endif()
if(FCMNET_SRV_FILES)
  add_service_files(FILES ${FCMNET_SRV_FILES})
endif()
if(FCMNET_MSG_FILES OR FCMNET_SRV_FILES)
  generate_messages(DEPENDENCIES std_msgs geometry_msgs)
endif()

catkin_package(
  INCLUDE_DIRS include
  LIBRARIES fcmnet_core fcmnet_bridge
  CATKIN_DEPENDS ${FCMNET_CATKIN_DEPS}
  DEPENDS EIGEN3 BULLET)

# ---------------------------------------------------------------------------------------------------
# fcmnet_core: ROS-free, the INTERFACE target that links the five libraries below. Each library is
# built from the sources of one folder, so that each can be built and tested on its own. A name X
# below is include/fcmnet/core/X.h with src/<folder>/X.cpp; X.h a header alone; src/X.h a private
# header of the folder.
#   fcmnet_model    src/model     the model: parameters, io (CRC, atomic writes), init, model_config,
#                                 network (network.h with network_layout.cpp: spec, layout,
#                                 workspace; network_forward.cpp; network_backward.cpp),
#                                 src/network_index.h (its arrays' flat indices),
#                                 src/lstm_kernels.h (the layers' kernels, over kernel_base.h,
#                                 gemm_kernels.h, gemm_tn_kernels.h, lstm_row_kernels.h), random.h,
#                                 step_key (the order, chains and loss a step draws, the step
#                                 window), batch_runner, parallel_for.h, worker_pool,
#                                 src/cpu_relax.h (the batched runs' threads), weights_file,
#                                 actor_model, policy.h, robot_step (per-robot inference, the team
#                                 forward), spin_pair (the team forward's helper thread),
#                                 wire_message (a channel message's payload and its one check)
#   fcmnet_auth     src/auth      libsodium (linked here alone): team_auth (the team key, message
#                                 tags, ReplayGuard), weights_signing (signed weight files); links
#                                 fcmnet_model
#   fcmnet_protocol src/protocol  chain_protocol (the robots' chain protocol), published_registry.h
#                                 (a process's own messages); links fcmnet_auth
#   fcmnet_sim      src/sim       include/fcmnet/sim: the Bullet arena, vectorized arenas, oracle
#   fcmnet_train    src/train     include/fcmnet/train: rollouts, GAE, PPO, Adam, evaluation,
#                                 checkpoints; links fcmnet_model and fcmnet_sim
# team_auth.h tags the protocol's ChainMessage (chain_protocol.h: a struct, nothing to link).
# scripts/check_core_ros_free keeps all of them (and src/tools) free of ROS headers.
# ---------------------------------------------------------------------------------------------------
function(fcmnet_core_part name dir)
  file(GLOB_RECURSE srcs CONFIGURE_DEPENDS ${dir}/*.cpp)
  if(srcs)
    add_library(${name} STATIC ${srcs})
    target_compile_options(${name} PRIVATE ${FCMNET_WARNINGS})
    set(vis PUBLIC)
  else()
    add_library(${name} INTERFACE)
    set(vis INTERFACE)
  endif()
  target_include_directories(${name} ${vis} ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_include_directories(${name} SYSTEM ${vis} ${EIGEN3_INCLUDE_DIRS} ${BULLET_INCLUDE_DIRS})
  target_link_libraries(${name} ${vis} nlohmann_json::nlohmann_json Threads::Threads ${ARGN})
endfunction()
fcmnet_core_part(fcmnet_model src/model)
target_compile_options(fcmnet_model PRIVATE ${FCMNET_KERNEL_WARNINGS})
# The model's sources without AVX-512 (the AVX2 + FMA kernels where -march=native has them), for
# the model's tests of that path (test_model_*_noavx512 below); built by the `tests` target only.
set(FCMNET_NOAVX512_TESTS OFF)
if(CATKIN_ENABLE_TESTING AND FCMNET_AVX512 AND FCMNET_HAVE_MNO_AVX512F)
  set(FCMNET_NOAVX512_TESTS ON)
  file(GLOB_RECURSE FCMNET_MODEL_SRC CONFIGURE_DEPENDS src/model/*.cpp)
  add_library(fcmnet_model_noavx512 STATIC EXCLUDE_FROM_ALL ${FCMNET_MODEL_SRC})
  target_compile_options(fcmnet_model_noavx512 PRIVATE ${FCMNET_WARNINGS} ${FCMNET_KERNEL_WARNINGS})
  target_compile_options(fcmnet_model_noavx512 PUBLIC -mno-avx512f)
  target_include_directories(fcmnet_model_noavx512 PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_include_directories(fcmnet_model_noavx512 SYSTEM PUBLIC ${EIGEN3_INCLUDE_DIRS})
  target_link_libraries(fcmnet_model_noavx512 PUBLIC nlohmann_json::nlohmann_json Threads::Threads)
endif()
fcmnet_core_part(fcmnet_auth src/auth fcmnet_model PkgConfig::SODIUM)
fcmnet_core_part(fcmnet_protocol src/protocol fcmnet_auth fcmnet_model)
fcmnet_core_part(fcmnet_sim src/sim fcmnet_model ${BULLET_LIBRARIES})
fcmnet_core_part(fcmnet_train src/train fcmnet_model fcmnet_sim yaml-cpp)
add_library(fcmnet_core INTERFACE)
target_link_libraries(fcmnet_core INTERFACE fcmnet_train fcmnet_protocol fcmnet_auth fcmnet_model
                      fcmnet_sim)
include(cmake/smac.cmake)

# The `fcmnet` command-line tool (no ROS master needed). Each subcommand lives in its own
# src/tools/cmd_*.cpp and registers itself (src/tools/command.h).
file(GLOB FCMNET_TOOL_SRC CONFIGURE_DEPENDS src/tools/*.cpp)
add_executable(fcmnet ${FCMNET_TOOL_SRC})
target_compile_options(fcmnet PRIVATE ${FCMNET_WARNINGS})
target_link_libraries(fcmnet PRIVATE fcmnet_core)
set_target_properties(fcmnet PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CATKIN_DEVEL_PREFIX}/${CATKIN_GLOBAL_BIN_DESTINATION})

# ---------------------------------------------------------------------------------------------------
# fcmnet_bridge: the ROS side (conversions, node classes); node <name>_node's main() is
# src/nodes/<name>_node_main.cpp (no basename shared with src/bridge/<name>_node.cpp).
# ---------------------------------------------------------------------------------------------------
file(GLOB_RECURSE FCMNET_BRIDGE_SRC CONFIGURE_DEPENDS src/bridge/*.cpp)
if(FCMNET_BRIDGE_SRC)
  add_library(fcmnet_bridge STATIC ${FCMNET_BRIDGE_SRC})
  target_compile_options(fcmnet_bridge PRIVATE ${FCMNET_WARNINGS})
  set(vis PUBLIC)
else()
  add_library(fcmnet_bridge INTERFACE)
  set(vis INTERFACE)
endif()
target_include_directories(fcmnet_bridge ${vis} include ${CATKIN_DEVEL_PREFIX}/${CATKIN_GLOBAL_INCLUDE_DESTINATION})
target_include_directories(fcmnet_bridge SYSTEM ${vis} ${catkin_INCLUDE_DIRS})
target_link_libraries(fcmnet_bridge ${vis} fcmnet_core ${catkin_LIBRARIES})
if(FCMNET_MSG_FILES OR FCMNET_SRV_FILES)
  add_dependencies(fcmnet_bridge ${PROJECT_NAME}_generate_messages_cpp)
endif()

file(GLOB FCMNET_NODE_SRC CONFIGURE_DEPENDS src/nodes/*_node_main.cpp)
foreach(src ${FCMNET_NODE_SRC})
  get_filename_component(node ${src} NAME_WE)
  string(REGEX REPLACE "_main$" "" node ${node})
  add_executable(${node} ${src})
  target_compile_options(${node} PRIVATE ${FCMNET_WARNINGS})
  target_link_libraries(${node} PRIVATE fcmnet_bridge)
endforeach()

# ---------------------------------------------------------------------------------------------------
# Tests. test/unit/test_<library>_*.cpp: gtest without a master, linking only the library it tests
# (model, auth, protocol, sim, train, bridge; tools: the `fcmnet` tool as a subprocess). test/ros/:
# rostests (see test/ros/CMakeLists.txt). Test executables are built by the `tests` target. The
# model's tests of its kernels (a test_model_*.cpp that includes lstm_kernels.h) also run on the
# AVX2 kernels as test_model_*_noavx512 (see fcmnet_model_noavx512) when the build has AVX-512 on.
# ---------------------------------------------------------------------------------------------------
if(CATKIN_ENABLE_TESTING)
  file(GLOB FCMNET_UNIT_TESTS CONFIGURE_DEPENDS test/unit/test_*.cpp)
  foreach(src ${FCMNET_UNIT_TESTS})
    get_filename_component(t ${src} NAME_WE)
    catkin_add_gtest(${t} ${src} WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
    target_compile_options(${t} PRIVATE ${FCMNET_WARNINGS})
    target_include_directories(${t} PRIVATE test/unit)
    # A test file may define its own main(); otherwise gtest_main's is linked in.
    if(TARGET gtest_main)
      target_link_libraries(${t} gtest_main)
    elseif(GTEST_MAIN_LIBRARIES)
      target_link_libraries(${t} ${GTEST_MAIN_LIBRARIES})
    endif()
    if(t MATCHES "^test_model_")
      target_link_libraries(${t} fcmnet_model)
      target_compile_options(${t} PRIVATE ${FCMNET_KERNEL_WARNINGS})
      target_include_directories(${t} PRIVATE src/model)  # lstm_kernels.h
      file(READ ${src} test_text)
      if(FCMNET_NOAVX512_TESTS AND test_text MATCHES "#include \"lstm_kernels.h\"")
        # The same test on the AVX2 path: test and library compiled with -mno-avx512f (the
        # library's PUBLIC option), so every inline kernel of the program is the AVX2 one.
        catkin_add_gtest(${t}_noavx512 ${src} WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
        target_compile_options(${t}_noavx512 PRIVATE ${FCMNET_WARNINGS} ${FCMNET_KERNEL_WARNINGS})
        target_include_directories(${t}_noavx512 PRIVATE test/unit src/model)
        if(TARGET gtest_main)
          target_link_libraries(${t}_noavx512 gtest_main)
        elseif(GTEST_MAIN_LIBRARIES)
          target_link_libraries(${t}_noavx512 ${GTEST_MAIN_LIBRARIES})
        endif()
        target_link_libraries(${t}_noavx512 fcmnet_model_noavx512)
        target_compile_definitions(${t}_noavx512 PRIVATE FCMNET_EXPECT_NO_AVX512=1)
      endif()
    elseif(t MATCHES "^test_auth_")
      target_link_libraries(${t} fcmnet_auth)
    elseif(t MATCHES "^test_protocol_")
      target_link_libraries(${t} fcmnet_protocol)
    elseif(t MATCHES "^test_sim_")
      target_link_libraries(${t} fcmnet_sim)
    elseif(t MATCHES "^test_bridge_")
      target_link_libraries(${t} fcmnet_bridge)
    elseif(t MATCHES "^test_tools_")
      # Runs the `fcmnet` command-line tool as a subprocess.
      target_link_libraries(${t} fcmnet_core)
      add_dependencies(${t} fcmnet)
      target_compile_definitions(${t} PRIVATE FCMNET_TOOL="$<TARGET_FILE:fcmnet>")
    else()
      target_link_libraries(${t} fcmnet_core)
    endif()
  endforeach()
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/test/ros/CMakeLists.txt)
    add_subdirectory(test/ros)
  endif()
endif()

# ---------------------------------------------------------------------------------------------------
# Benchmarks (not built by default: `cmake --build build --target benchmarks`).
#   bench/bench_<name>.cpp -> bench_<name>; linked with Google Benchmark when the file includes it.
# ---------------------------------------------------------------------------------------------------
add_custom_target(benchmarks)
file(GLOB FCMNET_BENCH_SRC CONFIGURE_DEPENDS bench/bench_*.cpp)
foreach(src ${FCMNET_BENCH_SRC})
  get_filename_component(b ${src} NAME_WE)
  add_executable(${b} EXCLUDE_FROM_ALL ${src})
  target_compile_options(${b} PRIVATE ${FCMNET_WARNINGS})
  target_link_libraries(${b} PRIVATE fcmnet_core)
  if(b STREQUAL "bench_model")  # times the model's kernels themselves
    target_compile_options(${b} PRIVATE ${FCMNET_KERNEL_WARNINGS})
    target_include_directories(${b} PRIVATE src/model)
  endif()
  file(READ ${src} bench_text)
  if(bench_text MATCHES "benchmark/benchmark.h")
    target_link_libraries(${b} PRIVATE benchmark::benchmark)
  endif()
  add_dependencies(benchmarks ${b})
endforeach()
# ROS benchmarks: bench/ros_<name>.cpp -> ros_<name>, linked with fcmnet_bridge (roscpp, messages);
# used by bench/bench_ros_latency.
file(GLOB FCMNET_ROS_BENCH_SRC CONFIGURE_DEPENDS bench/ros_*.cpp)
foreach(src ${FCMNET_ROS_BENCH_SRC})
  get_filename_component(b ${src} NAME_WE)
  add_executable(${b} EXCLUDE_FROM_ALL ${src})
  target_compile_options(${b} PRIVATE ${FCMNET_WARNINGS})
  target_link_libraries(${b} PRIVATE fcmnet_bridge)
  add_dependencies(benchmarks ${b})
endforeach()

# ---------------------------------------------------------------------------------------------------
# Install
# ---------------------------------------------------------------------------------------------------
install(DIRECTORY include/fcmnet/ DESTINATION ${CATKIN_GLOBAL_INCLUDE_DESTINATION}/fcmnet)
install(DIRECTORY launch config rviz models DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
install(TARGETS fcmnet DESTINATION ${CATKIN_GLOBAL_BIN_DESTINATION})
