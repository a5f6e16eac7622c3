// docs/ros_api.md against the code: every private parameter a node reads (ParamReader::specs, the
// node's own options table, read from its fromParams) is documented in that node's section, and
// where the page gives a plain default or a plain range, it is the code's. So defaults and ranges
// cannot drift between the page and the nodes.
#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <functional>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "fcmnet/bridge/base_sim.h"
#include "fcmnet/bridge/deploy_adapter.h"
#include "fcmnet/bridge/goal_relay.h"
#include "fcmnet/bridge/oracle_robot.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/bridge/rollout_worker.h"
#include "fcmnet/bridge/trainer_node.h"
#include "fcmnet/bridge/world_node.h"
#include "fcmnet/core/io.h"

using fcmnet::bridge::ParamReader;
using fcmnet::bridge::ParamSpec;

namespace {

/// One documented parameter row: its cells (name, type, default, range, ...).
struct DocRow {
  std::vector<std::string> names;
  std::vector<std::string> cells;
};

std::string trim(std::string s) {
  const auto a = s.find_first_not_of(" \t");
  const auto b = s.find_last_not_of(" \t");
  return a == std::string::npos ? "" : s.substr(a, b - a + 1);
}

/// The parameter rows (`| `~name` | ...`) of the section `## <node>` of docs/ros_api.md.
std::vector<DocRow> docRows(const std::string& node) {
  const std::string text = fcmnet::readFile("docs/ros_api.md");
  const auto start = text.find("\n## " + node + "\n");
  EXPECT_NE(start, std::string::npos) << "docs/ros_api.md has no section '## " << node << "'";
  if (start == std::string::npos) return {};
  const auto end = text.find("\n## ", start + 1);
  std::istringstream in(
      text.substr(start, end == std::string::npos ? std::string::npos : end - start));
  std::vector<DocRow> rows;
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("| `~", 0) != 0) continue;
    DocRow r;
    std::string cell;
    std::istringstream cs(line.substr(1));
    while (std::getline(cs, cell, '|')) r.cells.push_back(trim(cell));
    static const std::regex name_re("`~([a-z_0-9]+)`");
    for (std::sregex_iterator it(r.cells[0].begin(), r.cells[0].end(), name_re), e; it != e; ++it)
      r.names.push_back((*it)[1]);
    rows.push_back(r);
  }
  return rows;
}

/// A number as the page writes it: 1e-3, 0.1, 2^31, 2^31 - 1.
bool docNumber(std::string s, double* out) {
  s = trim(s);
  static const std::regex pow_re("^2\\^([0-9]+)( *- *1)?$");
  std::smatch m;
  if (std::regex_match(s, m, pow_re)) {
    *out = std::ldexp(1.0, std::atoi(m[1].str().c_str())) - (m[2].matched ? 1 : 0);
    return true;
  }
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end == s.c_str() || *end != '\0') return false;
  *out = v;
  return true;
}

/// The specs of a node's options read from `params`.
std::vector<ParamSpec> specsOf(const std::function<void(ParamReader&)>& from_params,
                               XmlRpc::XmlRpcValue params) {
  ParamReader p(params, "/node");
  from_params(p);
  return p.specs();
}

/// Compares a node's specs with its documented rows; returns how many values were compared.
int compare(const std::string& node, const std::vector<ParamSpec>& specs) {
  const std::vector<DocRow> rows = docRows(node);
  int compared = 0;
  for (const ParamSpec& s : specs) {
    const DocRow* row = nullptr;
    for (const DocRow& r : rows)
      for (const std::string& n : r.names)
        if (n == s.name) row = &r;
    if (!row) {
      ADD_FAILURE() << node << ": ~" << s.name << " is read by the code but not documented in "
                    << "docs/ros_api.md";
      continue;
    }
    if (row->names.size() != 1 || row->cells.size() < 4) continue;  // a shared row: names only
    const std::string def = row->cells[2], range = row->cells[3];
    // The default, where the page gives a plain one.
    double dv = 0;
    if (s.type == "int" || s.type == "double") {
      if (docNumber(def, &dv)) {
        EXPECT_DOUBLE_EQ(dv, std::strtod(s.def.c_str(), nullptr))
            << node << ": ~" << s.name << " defaults to " << s.def << ", the page says " << def;
        ++compared;
      }
    } else if (s.type == "bool") {
      if (def == "true" || def == "false") {
        EXPECT_EQ(def, s.def) << node << ": ~" << s.name;
        ++compared;
      }
    } else if (s.type == "string" && !s.required) {
      std::string d = def;
      if (d == "\"\"") d = "";
      if (d.size() >= 2 && d.front() == '`' && d.back() == '`') d = d.substr(1, d.size() - 2);
      if (d.find(' ') == std::string::npos && d.find('`') == std::string::npos) {
        EXPECT_EQ(d, s.def) << node << ": ~" << s.name << " defaults to '" << s.def
                            << "', the page says " << def;
        ++compared;
      }
    }
    // The range, where the page gives a plain [a, b], [a, b) or a..b.
    if (s.has_range && range.find(" or ") == std::string::npos) {
      static const std::regex br("^[\\[(]([^,\\]]+),([^\\])]+)[\\])]"),
          dots("^([0-9.e-]+)\\.\\.([0-9.e-]+)$");
      std::smatch m;
      double lo = 0, hi = 0;
      if ((std::regex_search(range, m, br) || std::regex_match(range, m, dots)) &&
          docNumber(m[1].str(), &lo) && docNumber(m[2].str(), &hi)) {
        EXPECT_DOUBLE_EQ(lo, s.min) << node << ": ~" << s.name << " range " << range;
        // An integer range open at the top, [a, b), ends at b - 1.
        const bool open_int = s.type == "int" && range[0] == '[' &&
                              range.find(')') != std::string::npos &&
                              range.find(')') < range.find(']');
        EXPECT_DOUBLE_EQ(open_int ? hi - 1 : hi, s.max)
            << node << ": ~" << s.name << " range " << range;
        ++compared;
      }
    }
  }
  return compared;
}

XmlRpc::XmlRpcValue params(const std::map<std::string, XmlRpc::XmlRpcValue>& kv) {
  XmlRpc::XmlRpcValue v;
  v["_"] = 0;  // make it a struct
  v.clear();
  XmlRpc::XmlRpcValue s;
  for (const auto& [k, x] : kv) s[k] = x;
  return s;
}

}  // namespace

TEST(RosApiDoc, EveryNodeParameterIsDocumentedWithItsDefaultAndRange) {
  int compared = 0;
  compared += compare(
      "world_node", specsOf([](ParamReader& p) { fcmnet::bridge::WorldNodeOptions::fromParams(p); },
                            params({{"robots", 5}})));
  compared +=
      compare("oracle_robot_node",
              specsOf([](ParamReader& p) { fcmnet::bridge::OracleRobotOptions::fromParams(p); },
                      params({{"index", 0}})));
  compared +=
      compare("policy_node",
              specsOf([](ParamReader& p) { fcmnet::bridge::PolicyNodeOptions::fromParams(p); },
                      params({{"index", 0}, {"init_seed", 1}})));
  compared +=
      compare("deploy_node",
              specsOf([](ParamReader& p) { fcmnet::bridge::DeployNodeOptions::fromParams(p); },
                      params({{"index", 0}, {"init_seed", 1}})));
  compared += compare(
      "base_sim_node",
      specsOf([](ParamReader& p) { fcmnet::bridge::BaseSimOptions::fromParams(p); }, params({})));
  compared +=
      compare("goal_relay_node",
              specsOf([](ParamReader& p) { fcmnet::bridge::GoalRelayNodeOptions::fromParams(p); },
                      params({})));
  compared +=
      compare("trainer_node",
              specsOf([](ParamReader& p) { fcmnet::bridge::TrainerNodeOptions::fromParams(p); },
                      params({{"run_dir", std::string("/tmp/fcmnet_doc_test")},
                              {"config", std::string("config/pathfinding.yaml")}})));
  compared +=
      compare("rollout_worker",
              specsOf([](ParamReader& p) { fcmnet::bridge::RolloutWorkerOptions::fromParams(p); },
                      params({})));
  std::printf("docs/ros_api.md: %d defaults and ranges compared with the code\n", compared);
  EXPECT_GT(compared, 60);
}

// The comparison can fail: a parameter the page lacks, a default or a range the page misstates.
TEST(RosApiDoc, TheComparisonCatchesDrift) {
  ParamSpec undocumented{"no_such_parameter", "int", "1", true, 0, 10, {}, false};
  ParamSpec wrong_default{"deadline_s", "double", "2", true, 1e-4, 60, {}, false};
  ParamSpec wrong_range{"success_radius_m", "double", "0.1", true, 0.0, 10, {}, false};
  for (const ParamSpec& s : {undocumented, wrong_default, wrong_range}) {
    ::testing::TestPartResultArray failures;
    {
      ::testing::ScopedFakeTestPartResultReporter reporter(
          ::testing::ScopedFakeTestPartResultReporter::INTERCEPT_ONLY_CURRENT_THREAD, &failures);
      compare("world_node", {s});
    }
    EXPECT_GE(failures.size(), 1) << s.name;
  }
}
