#pragma once
/// @file command.h
/// The `fcmnet` tool's subcommands and their argument parser. Each subcommand lives in its own
/// src/tools/cmd_<name>.cpp and registers itself with FCMNET_COMMAND; src/tools/fcmnet.cpp
/// dispatches. Bad input -> UsageError naming the option and the value -> exit status 2.

#include <cstdint>
#include <map>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace fcmnet::tools {

/// Thrown for bad command-line input; the message names the option, the value and what is allowed.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// `--name value`, `--name=value` and `--flag` options plus positional arguments.
/// Every option a command reads is marked as used; `finish()` rejects the rest as unknown.
class Args {
 public:
  Args(int argc, char** argv, const std::set<std::string>& flags = {});

  bool has(const std::string& name) const;
  /// A boolean flag (declared in the constructor's `flags`).
  bool flag(const std::string& name);
  std::string str(const std::string& name, const std::string& def);
  std::string requiredStr(const std::string& name);
  int64_t integer(const std::string& name, int64_t def, int64_t min, int64_t max);
  double real(const std::string& name, double def, double min, double max);
  /// All values of a repeated option (e.g. `--set a=1 --set b=2`).
  std::vector<std::string> all(const std::string& name);
  /// One of `allowed`.
  std::string choice(const std::string& name, const std::string& def,
                     const std::vector<std::string>& allowed);
  const std::vector<std::string>& positional() const { return positional_; }
  /// Throws UsageError for any option that no accessor asked for.
  void finish() const;

 private:
  std::multimap<std::string, std::string> opts_;
  std::set<std::string> used_;
  std::set<std::string> flags_;
  std::vector<std::string> positional_;
};

struct Command {
  std::string name;
  std::string summary;
  std::string usage;
  int (*run)(Args& args);
  std::set<std::string> flags;
};

/// Registers a command; returns true (for static initialisation).
bool registerCommand(const Command& cmd);
const std::map<std::string, Command>& commands();

}  // namespace fcmnet::tools

#define FCMNET_CONCAT_INNER(a, b) a##b
#define FCMNET_CONCAT(a, b) FCMNET_CONCAT_INNER(a, b)
/// FCMNET_COMMAND({"name", "one-line summary", "usage text", &runFn, {"flag1", "flag2"}});
#define FCMNET_COMMAND(...)                                                                \
  static const bool FCMNET_CONCAT(fcmnet_command_registered_, __LINE__) [[maybe_unused]] = \
      ::fcmnet::tools::registerCommand(::fcmnet::tools::Command __VA_ARGS__)
