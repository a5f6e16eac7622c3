#pragma once
// The fixture of the `fcmnet` command-line tests (test_tools_cli*.cpp): runs the tool as a
// subprocess in a temporary directory of its own, with its exit status, stdout and stderr.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "fcmnet/core/io.h"
#include "test_util.h"

namespace fcmnet {

struct Result {
  int status = -1;
  std::string out, err;
};

class ToolsCli : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = test::makeTempDir("tools_cli"); }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  /// Runs `fcmnet ARGS` (stdin from `input`, when given).
  Result run(const std::string& args, const std::string& input = "") {
    std::string cmd =
        std::string(FCMNET_TOOL) + " " + args + " >" + dir_ + "/out 2>" + dir_ + "/err";
    if (!input.empty()) {
      writeFileAtomic(dir_ + "/in", input);
      cmd += " <" + dir_ + "/in";
    } else {
      cmd += " </dev/null";
    }
    Result r;
    const int s = std::system(cmd.c_str());
    r.status = WIFEXITED(s) ? WEXITSTATUS(s) : -1;
    r.out = readFile(dir_ + "/out");
    r.err = readFile(dir_ + "/err");
    return r;
  }
  std::string path(const std::string& name) const { return dir_ + "/" + name; }

  std::string dir_;
};

}  // namespace fcmnet
