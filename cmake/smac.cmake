# ---------------------------------------------------------------------------------------------------
# fcmnet_smac: the StarCraft-style micromanagement engine (docs/smac.md), namespace fcmnet::smac.
# ROS-free and standalone: src/smac/*.cpp, headers in include/fcmnet/smac, nlohmann-json and
# Eigen's headers only. Included by CMakeLists.txt after the core libraries are defined.
#   tests:     test/unit/test_smac_*.cpp -> test_smac_* (gtest, built by the `tests` target)
#   benchmark: bench/bench_smac.cpp -> bench_smac (built by the `benchmarks` target)
# ---------------------------------------------------------------------------------------------------
file(GLOB FCMNET_SMAC_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/smac/*.cpp)
add_library(fcmnet_smac STATIC ${FCMNET_SMAC_SRC})
target_compile_options(fcmnet_smac PRIVATE ${FCMNET_WARNINGS})
target_include_directories(fcmnet_smac PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(fcmnet_smac SYSTEM PUBLIC ${EIGEN3_INCLUDE_DIRS})
target_link_libraries(fcmnet_smac PUBLIC nlohmann_json::nlohmann_json)
# Part of the ROS-free umbrella: what links fcmnet_core (the CLI, the benchmarks, the unit tests of
# CMakeLists.txt's glob without a library prefix of their own) gets the engine too.
target_link_libraries(fcmnet_core INTERFACE fcmnet_smac)
# The trainer's SMAC task (src/train/smac_task.cpp, train/task.h) steps the engine.
target_link_libraries(fcmnet_train PUBLIC fcmnet_smac)

# The tests and the benchmark. CMakeLists.txt's globs (test/unit/test_*.cpp, bench/bench_*.cpp)
# already make targets of these files and link them with fcmnet_core, which carries fcmnet_smac
# (above); defining them here as well would define each target twice. So at the end of the
# directory (when those globs have run) this registers whichever of them the globs did not, the
# same way they do, and links every one with fcmnet_smac directly.
function(fcmnet_smac_targets)
  if(CATKIN_ENABLE_TESTING)
    file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test/unit/test_smac_*.cpp)
    foreach(src ${tests})
      get_filename_component(t ${src} NAME_WE)
      if(NOT TARGET ${t})
        catkin_add_gtest(${t} ${src} WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
        target_compile_options(${t} PRIVATE ${FCMNET_WARNINGS})
        target_include_directories(${t} PRIVATE test/unit)
        if(TARGET gtest_main)
          target_link_libraries(${t} gtest_main)
        elseif(GTEST_MAIN_LIBRARIES)
          target_link_libraries(${t} ${GTEST_MAIN_LIBRARIES})
        endif()
      endif()
      if(TARGET ${t})  # catkin_add_gtest makes none without gtest
        target_link_libraries(${t} fcmnet_smac)
      endif()
    endforeach()
  endif()
  set(src ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_smac.cpp)
  if(EXISTS ${src})
    if(NOT TARGET bench_smac)
      add_executable(bench_smac EXCLUDE_FROM_ALL ${src})
      target_compile_options(bench_smac PRIVATE ${FCMNET_WARNINGS})
      add_dependencies(benchmarks bench_smac)
    endif()
    target_link_libraries(bench_smac PRIVATE fcmnet_smac)
  endif()
endfunction()
if(CMAKE_VERSION VERSION_LESS 3.19)
  message(STATUS "fcmnet_smac: CMake < 3.19 has no cmake_language(DEFER); the smac tests and "
                 "benchmark rely on CMakeLists.txt's globs (and fcmnet_core's link to fcmnet_smac)")
else()
  cmake_language(DEFER CALL fcmnet_smac_targets)
endif()
