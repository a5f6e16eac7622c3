#pragma once
// Shared by the unit tests: temporary paths and directories of this test process alone. ctest
// runs test binaries side by side (test_model_weights beside its _noavx512 twin, the trainer's
// tests beside each other), and a shared name let one remove the other's files, so every name
// holds the process id.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

namespace fcmnet::test {

/// <gtest's TempDir>/fcmnet_<pid>_<name>: a path of this process alone (nothing is made there;
/// the name comes last, so a file keeps its extension).
inline std::string tempPath(const std::string& name) {
  return (std::filesystem::path(::testing::TempDir()) /
          ("fcmnet_" + std::to_string(::getpid()) + "_" + name))
      .string();
}

/// tempPath(name) with whatever an earlier run left there removed: the test, or the code under
/// test, makes it.
inline std::string freshTempPath(const std::string& name) {
  const std::string p = tempPath(name);
  std::filesystem::remove_all(p);
  return p;
}

/// tempPath(name) as a new, empty directory.
inline std::string makeTempDir(const std::string& name) {
  const std::string d = freshTempPath(name);
  std::filesystem::create_directories(d);
  return d;
}

}  // namespace fcmnet::test
