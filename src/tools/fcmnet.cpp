// The `fcmnet` command-line tool: dispatches to the subcommands registered in src/tools/cmd_*.cpp.
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <limits>

#include "command.h"

namespace fcmnet::tools {

namespace {
std::map<std::string, Command>& registry() {
  static std::map<std::string, Command> r;
  return r;
}
}  // namespace

bool registerCommand(const Command& cmd) {
  registry()[cmd.name] = cmd;
  return true;
}
const std::map<std::string, Command>& commands() {
  return registry();
}

Args::Args(int argc, char** argv, const std::set<std::string>& flags) : flags_(flags) {
  for (int i = 0; i < argc; ++i) {
    std::string a = argv[i];
    if (a.rfind("--", 0) == 0 && a.size() > 2) {
      std::string name = a.substr(2);
      const auto eq = name.find('=');
      if (eq != std::string::npos) {
        opts_.emplace(name.substr(0, eq), name.substr(eq + 1));
      } else if (flags_.count(name)) {
        opts_.emplace(name, "true");
      } else if (i + 1 < argc) {
        opts_.emplace(name, argv[++i]);
      } else {
        throw UsageError("option --" + name + " needs a value");
      }
    } else {
      positional_.push_back(a);
    }
  }
}

bool Args::has(const std::string& name) const {
  return opts_.count(name) > 0;
}

bool Args::flag(const std::string& name) {
  used_.insert(name);
  auto it = opts_.find(name);
  if (it == opts_.end()) return false;
  if (it->second == "true" || it->second == "1") return true;
  if (it->second == "false" || it->second == "0") return false;
  throw UsageError("--" + name + "=" + it->second + ": expected true or false");
}

std::string Args::str(const std::string& name, const std::string& def) {
  used_.insert(name);
  auto it = opts_.find(name);
  return it == opts_.end() ? def : it->second;
}

std::string Args::requiredStr(const std::string& name) {
  used_.insert(name);
  auto it = opts_.find(name);
  if (it == opts_.end()) throw UsageError("missing required option --" + name);
  return it->second;
}

int64_t Args::integer(const std::string& name, int64_t def, int64_t min, int64_t max) {
  used_.insert(name);
  auto it = opts_.find(name);
  if (it == opts_.end()) return def;
  const std::string& s = it->second;
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (s.empty() || *end != '\0' || errno == ERANGE)
    throw UsageError("--" + name + "=" + s + ": expected an integer");
  if (v < min || v > max)
    throw UsageError("--" + name + "=" + s + ": must be in [" + std::to_string(min) + ", " +
                     std::to_string(max) + "]");
  return v;
}

double Args::real(const std::string& name, double def, double min, double max) {
  used_.insert(name);
  auto it = opts_.find(name);
  if (it == opts_.end()) return def;
  const std::string& s = it->second;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || *end != '\0' || !std::isfinite(v))
    throw UsageError("--" + name + "=" + s + ": expected a finite number");
  if (v < min || v > max)
    throw UsageError("--" + name + "=" + s + ": must be in [" + std::to_string(min) + ", " +
                     std::to_string(max) + "]");
  return v;
}

std::vector<std::string> Args::all(const std::string& name) {
  used_.insert(name);
  std::vector<std::string> out;
  auto range = opts_.equal_range(name);
  for (auto it = range.first; it != range.second; ++it) out.push_back(it->second);
  return out;
}

std::string Args::choice(const std::string& name, const std::string& def,
                         const std::vector<std::string>& allowed) {
  const std::string v = str(name, def);
  for (const auto& a : allowed)
    if (a == v) return v;
  std::string list;
  for (const auto& a : allowed) list += (list.empty() ? "" : "|") + a;
  throw UsageError("--" + name + "=" + v + ": must be one of " + list);
}

void Args::finish() const {
  for (const auto& kv : opts_)
    if (!used_.count(kv.first)) throw UsageError("unknown option --" + kv.first);
}

}  // namespace fcmnet::tools

namespace {
void printHelp(std::ostream& os) {
  os << "usage: fcmnet <command> [options]\n\ncommands:\n";
  for (const auto& [name, cmd] : fcmnet::tools::commands())
    os << "  " << name << std::string(name.size() < 10 ? 10 - name.size() : 1, ' ') << cmd.summary
       << "\n";
  os << "\n`fcmnet <command> --help` describes a command's options.\n";
}
}  // namespace

int main(int argc, char** argv) {
  using namespace fcmnet::tools;
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h") {
    printHelp(argc < 2 ? std::cerr : std::cout);
    return argc < 2 ? 2 : 0;
  }
  const auto it = commands().find(argv[1]);
  if (it == commands().end()) {
    std::cerr << "fcmnet: unknown command '" << argv[1] << "'\n";
    printHelp(std::cerr);
    return 2;
  }
  const Command& cmd = it->second;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << "usage: fcmnet " << cmd.name << " " << cmd.usage << "\n";
      return 0;
    }
  }
  try {
    Args args(argc - 2, argv + 2, cmd.flags);
    return cmd.run(args);
  } catch (const UsageError& e) {
    std::cerr << "fcmnet " << cmd.name << ": " << e.what() << "\nusage: fcmnet " << cmd.name << " "
              << cmd.usage << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "fcmnet " << cmd.name << ": error: " << e.what() << "\n";
    return 1;
  }
}
