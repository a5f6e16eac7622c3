// docs/ros_api.md against the nodes' parameter tables (ParamTable, fcmnet/bridge/params.h: what
// the nodes read, with their defaults, ranges and choices): every table row is documented in its
// node's section with the table's type, default, range and choices (a row shared by several
// parameters: their names), and every parameter the page documents is in a table. So the page
// and the nodes cannot drift.
#include <gtest/gtest-spi.h>
#include <gtest/gtest.h>

#include <algorithm>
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

/// The parameter rows (`| `~name` | ...` in a table headed `| Parameter |`) of the section
/// `## <node>` of docs/ros_api.md.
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
  bool parameters = false;  // in a table whose first column is "Parameter" (not "Topic")
  while (std::getline(in, line)) {
    if (line.empty() || line[0] != '|') {  // not a table line: the table ended
      parameters = false;
      continue;
    }
    if (line.rfind("| Parameter |", 0) == 0) parameters = true;
    if (!parameters || line.rfind("| `~", 0) != 0) continue;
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

/// A number as the page writes it: 1e-3, 0.1, 2^31, 2^31 - 1, pi, -pi.
bool docNumber(std::string s, double* out) {
  s = trim(s);
  static const std::regex pow_re("^2\\^([0-9]+)( *- *1)?$");
  std::smatch m;
  if (std::regex_match(s, m, pow_re)) {
    *out = std::ldexp(1.0, std::atoi(m[1].str().c_str())) - (m[2].matched ? 1 : 0);
    return true;
  }
  if (s == "pi" || s == "-pi") {
    *out = s[0] == '-' ? -M_PI : M_PI;
    return true;
  }
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end == s.c_str() || *end != '\0') return false;
  *out = v;
  return true;
}

/// A cell as plain text: without backticks, `""` as the empty string, and without a remark in
/// parentheses after the value ("inline (`team` in `team_node`)" -> "inline").
std::string plain(std::string cell) {
  cell.erase(std::remove(cell.begin(), cell.end(), '`'), cell.end());
  if (const auto p = cell.find(" ("); p != std::string::npos && cell.back() == ')')
    cell = cell.substr(0, p);
  cell = trim(cell);
  if (cell == "\"\"" || cell == "[]") cell.clear();
  return cell;
}

/// The Type column's word for a row of type `type`.
std::string docType(const std::string& type) {
  if (type == "topic") return "bool or string";
  if (type == "list") return "list of strings, or one string";
  return type;
}

/// The words of an Allowed cell that is a plain list of choices (`a`, `b` or "", a, b); false
/// when it is not one.
bool docWords(const std::string& cell, std::vector<std::string>* out) {
  out->clear();
  std::istringstream in(cell);
  static const std::regex word("^[a-z_]*$");
  for (std::string item; std::getline(in, item, ',');) {
    item = plain(item);
    if (!std::regex_match(item, word)) return false;
    out->push_back(item);
  }
  return !out->empty();
}

/// A node's section of the page and the tables of the options it reads its parameters into.
struct Section {
  std::string node;
  std::vector<ParamSpec> specs;
};

std::vector<ParamSpec> concat(std::vector<ParamSpec> a, const std::vector<ParamSpec>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

/// Every section with parameter rows. team_node's robots and replay_bag_node take policy_node's
/// parameters, team_node's own are world_node's: their sections say so and have no rows.
std::vector<Section> sections() {
  using namespace fcmnet::bridge;
  return {
      {"world_node", WorldNodeOptions::paramTable().specs()},
      {"oracle_robot_node", OracleRobotOptions::paramTable().specs()},
      {"policy_node", PolicyNodeOptions::paramTable().specs()},
      {"deploy_node",
       concat(DeployAdapterOptions::paramTable().specs(), PolicyNodeOptions::paramTable().specs())},
      {"base_sim_node", BaseSimOptions::paramTable().specs()},
      {"goal_relay_node", GoalRelayNodeOptions::paramTable().specs()},
      {"trainer_node", TrainerNodeOptions::paramTable().specs()},
      {"rollout_worker", RolloutWorkerOptions::paramTable().specs()},
  };
}

/// Compares the table rows `specs` with their rows in the node's section: each is documented,
/// and a row of its own on the page gives its type, default, range and choices as the table
/// does. Returns how many values were compared.
int compare(const std::string& node, const std::vector<ParamSpec>& specs) {
  const std::vector<DocRow> rows = docRows(node);
  int compared = 0;
  for (const ParamSpec& s : specs) {
    const DocRow* row = nullptr;
    for (const DocRow& r : rows)
      for (const std::string& n : r.names)
        if (n == s.name) row = &r;
    if (!row) {
      ADD_FAILURE() << node << ": ~" << s.name << " is in the table (" << s.member
                    << ") but not documented in docs/ros_api.md; its row:\n"
                    << fcmnet::bridge::markdownRow(s);
      continue;
    }
    if (row->names.size() != 1) continue;  // a shared row: names only
    if (row->cells.size() < 4) {
      ADD_FAILURE() << node << ": ~" << s.name << "'s row has no type, default or range";
      continue;
    }
    const std::string type = row->cells[1], def = row->cells[2], range = row->cells[3];
    const std::string what = node + ": ~" + s.name + " (" + s.member + ")";
    EXPECT_EQ(type, docType(s.type)) << what;
    ++compared;
    // The default.
    if (s.required) {
      EXPECT_EQ(def, "required") << what << " is required";
    } else if (s.type == "int" || s.type == "double") {
      double dv = 0;
      EXPECT_TRUE(docNumber(plain(def), &dv)) << what << ": default '" << def << "'";
      EXPECT_DOUBLE_EQ(dv, std::strtod(s.def.c_str(), nullptr))
          << what << " defaults to " << s.def << ", the page says " << def;
    } else {
      EXPECT_EQ(plain(def), s.def)
          << what << " defaults to '" << s.def << "', the page says " << def;
    }
    ++compared;
    // The range: [a, b], [a, b) or a..b at the start of the cell. Not a range of its own: a
    // required index (0..robots-1) or a range with an exception ("0 (off) or [0.1, 3600]").
    if (s.has_range && !s.required && range.find(" or ") == std::string::npos) {
      static const std::regex br("^[\\[(]([^,\\]]+),([^\\])]+)[\\])]"),
          dots("^([0-9.e-]+)\\.\\.([0-9.e-]+)$");
      std::smatch m;
      double lo = 0, hi = 0;
      if ((std::regex_search(range, m, br) || std::regex_match(range, m, dots)) &&
          docNumber(m[1].str(), &lo) && docNumber(m[2].str(), &hi)) {
        EXPECT_DOUBLE_EQ(lo, s.min) << what << " range " << range;
        // An integer range open at the top, [a, b), ends at b - 1.
        const bool open_int = s.type == "int" && range[0] == '[' &&
                              range.find(')') != std::string::npos &&
                              range.find(')') < range.find(']');
        EXPECT_DOUBLE_EQ(open_int ? hi - 1 : hi, s.max) << what << " range " << range;
        ++compared;
      } else {
        ADD_FAILURE() << what << ": the page gives no range, '" << range << "'; the table's: ["
                      << s.min << ", " << s.max << "]";
      }
    }
    // The choices, in the table's order.
    if (!s.allowed.empty()) {
      std::vector<std::string> words;
      EXPECT_TRUE(docWords(range, &words))
          << what << ": the page lists no choices, '" << range << "'";
      EXPECT_EQ(words, s.allowed) << what << ": choices '" << range << "'";
      ++compared;
    }
  }
  return compared;
}

/// Every parameter the node's section documents is in one of its tables.
void expectDocumentedRowsInTables(const std::string& node, const std::vector<ParamSpec>& specs) {
  for (const DocRow& r : docRows(node))
    for (const std::string& n : r.names) {
      bool found = false;
      for (const ParamSpec& s : specs) found = found || s.name == n;
      EXPECT_TRUE(found) << node << ": docs/ros_api.md documents ~" << n
                         << ", which no table of the node has";
    }
}

}  // namespace

TEST(RosApiDoc, EveryTableRowIsDocumentedWithItsTypeDefaultAndRange) {
  int compared = 0;
  for (const Section& s : sections()) compared += compare(s.node, s.specs);
  std::printf("docs/ros_api.md: %d types, defaults, ranges and choices compared with the tables\n",
              compared);
  EXPECT_GT(compared, 300);
}

TEST(RosApiDoc, EveryDocumentedParameterIsInATable) {
  for (const Section& s : sections()) expectDocumentedRowsInTables(s.node, s.specs);
}

// The comparison can fail: a parameter the page lacks, a type, default, range or choices the page
// misstates, a documented parameter no table has.
TEST(RosApiDoc, TheComparisonCatchesDrift) {
  const auto spec = [](std::string name, std::string type, std::string def, double min,
                       double max) {
    ParamSpec s;
    s.name = std::move(name);
    s.type = std::move(type);
    s.def = std::move(def);
    s.has_range = s.type != "bool" && s.type != "string";
    s.min = min;
    s.max = max;
    return s;
  };
  ParamSpec wrong_choices = spec("preset", "string", "reference", 0, 0);
  wrong_choices.has_range = false;
  wrong_choices.allowed = {"reference", "mujoco"};
  ParamSpec wrong_type = spec("walls", "int", "0", 0, 1);
  for (const ParamSpec& s :
       {spec("no_such_parameter", "int", "1", 0, 10), spec("deadline_s", "double", "2", 1e-4, 60),
        spec("success_radius_m", "double", "0.1", 0.0, 10), wrong_choices, wrong_type}) {
    ::testing::TestPartResultArray failures;
    {
      ::testing::ScopedFakeTestPartResultReporter reporter(
          ::testing::ScopedFakeTestPartResultReporter::INTERCEPT_ONLY_CURRENT_THREAD, &failures);
      compare("world_node", {s});
    }
    EXPECT_GE(failures.size(), 1) << s.name;
  }
  // A table without ~deadline_s: the page's row for it is in no table.
  std::vector<ParamSpec> without = fcmnet::bridge::WorldNodeOptions::paramTable().specs();
  without.erase(std::remove_if(without.begin(), without.end(),
                               [](const ParamSpec& s) { return s.name == "deadline_s"; }),
                without.end());
  ::testing::TestPartResultArray failures;
  {
    ::testing::ScopedFakeTestPartResultReporter reporter(
        ::testing::ScopedFakeTestPartResultReporter::INTERCEPT_ONLY_CURRENT_THREAD, &failures);
    expectDocumentedRowsInTables("world_node", without);
  }
  EXPECT_EQ(failures.size(), 1);
}
