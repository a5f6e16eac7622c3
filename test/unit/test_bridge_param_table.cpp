// The nodes' parameter tables (ParamTable, fcmnet/bridge/params.h), row by row, for every node:
// a read without parameters gives the options struct's defaults (the one place they are
// written), every default is allowed by its own row, every row fills its own member, a value
// outside a numeric row's range is refused naming the parameter, the value and the range, a word
// outside a choice is refused naming the words allowed, a required row is required, and an
// unknown parameter is refused. Also the words of the nodes' enums (~callbacks, ~pose_source,
// ~drive, ~mode). No master needed.
#include <gtest/gtest.h>

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "enum_test_util.h"
#include "fcmnet/bridge/base_sim.h"
#include "fcmnet/bridge/deploy_adapter.h"
#include "fcmnet/bridge/goal_relay.h"
#include "fcmnet/bridge/message_auth.h"
#include "fcmnet/bridge/oracle_robot.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/bridge/rollout_worker.h"
#include "fcmnet/bridge/trainer_node.h"
#include "fcmnet/bridge/world_node.h"

using fcmnet::bridge::ParamReader;
using fcmnet::bridge::ParamSpec;
using fcmnet::bridge::ParamTable;

namespace {

using Values = std::map<std::string, XmlRpc::XmlRpcValue>;

/// One node's options: its namespace in the messages, its table, how it reads its parameters
/// (rules and finish() included), and the parameters that reading needs beyond the defaults.
template <class O>
struct Node {
  std::string name;
  std::string ns;
  const ParamTable<O>* table = nullptr;
  O (*from_params)(ParamReader&) = nullptr;
  Values given;
  bool finishes = true;  ///< from_params refuses unknown parameters
};

template <class O>
Node<O> node(std::string name, std::string ns, Values given = {}, bool finishes = true) {
  Node<O> n;
  n.name = std::move(name);
  n.ns = std::move(ns);
  n.table = &O::paramTable();
  n.from_params = &O::fromParams;
  n.given = std::move(given);
  n.finishes = finishes;
  return n;
}

/// Calls f(node) for every options struct a node reads its parameters into.
template <class F>
void forEachNode(F f) {
  using namespace fcmnet::bridge;
  f(node<WorldNodeOptions>("world_node", "/world"));
  f(node<OracleRobotOptions>("oracle_robot_node", "/robot_0/oracle", {{"index", 0}}));
  f(node<PolicyNodeOptions>("policy_node", "/robot_0/policy", {{"index", 0}, {"init_seed", 1}}));
  f(node<DeployAdapterOptions>("deploy_node (adapter)", "/robot_0/deploy", {}, false));
  f(node<BaseSimOptions>("base_sim_node", "/base_sim"));
  f(node<GoalRelayNodeOptions>("goal_relay_node", "/goal_relay"));
  f(node<TrainerNodeOptions>("trainer_node", "/trainer",
                             {{"run_dir", std::string("/tmp/fcmnet_param_table")},
                              {"config", std::string("config/pathfinding.yaml")}}));
  f(node<RolloutWorkerOptions>("rollout_worker", "/worker_0"));
  f(node<TeamAuthOptions>("team key parameters", "/world", {}, false));
}

XmlRpc::XmlRpcValue params(const Values& kv) {
  XmlRpc::XmlRpcValue v;
  v.begin();  // a struct, even when empty
  for (const auto& [k, x] : kv) v[k] = x;
  return v;
}

template <class O>
std::string errorOf(const Node<O>& n, const Values& kv) {
  try {
    ParamReader p(params(kv), n.ns);
    n.from_params(p);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

/// The table alone (no rules across parameters): `kv`, and what the node is given for its
/// required rows, read into default options.
template <class O>
O tableRead(const Node<O>& n, Values kv) {
  for (const auto& r : n.table->rows())
    if (r.spec.required && !kv.count(r.spec.name)) kv[r.spec.name] = n.given.at(r.spec.name);
  ParamReader p(params(kv), n.ns);
  O o;
  n.table->read(p, o);
  return o;
}

std::string realText(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

std::string rangeText(const ParamSpec& s) {
  if (s.type == "int")
    return "allowed range [" + std::to_string(int64_t(s.min)) + ", " +
           std::to_string(int64_t(s.max)) + "]";
  std::ostringstream os;
  os << "allowed range [" << s.min << ", " << s.max << "]";
  return os.str();
}

/// A default written as a rule ("true with ~team_key_file, else false") rather than a value.
bool derivedDefault(const ParamSpec& s) {
  return s.type == "bool" && s.def != "true" && s.def != "false";
}

bool contains(const std::string& s, const std::string& what) {
  return s.find(what) != std::string::npos;
}

/// A value of row `s`'s type other than its default, within its range or choices, and how the
/// row's member then reads (ParamTable::Row::value).
std::pair<XmlRpc::XmlRpcValue, std::string> otherValue(const ParamSpec& s) {
  if (s.type == "int") {
    const int v = int(s.def == std::to_string(int64_t(s.max)) ? s.min : s.max);
    return {XmlRpc::XmlRpcValue(v), std::to_string(v)};
  }
  if (s.type == "double") {
    const double v = realText(s.max) == s.def ? s.min : s.max;
    return {XmlRpc::XmlRpcValue(v), realText(v)};
  }
  if (s.type == "bool")
    return {XmlRpc::XmlRpcValue(s.def != "true"), s.def != "true" ? "true" : "false"};
  if (!s.allowed.empty()) {
    for (const std::string& w : s.allowed)
      if (w != s.def) return {XmlRpc::XmlRpcValue(w), w};
  }
  if (s.type == "list") return {XmlRpc::XmlRpcValue(std::string("a.b=1 c.d=2")), "a.b=1 c.d=2"};
  return {XmlRpc::XmlRpcValue(std::string("some/" + s.name)), "some/" + s.name};
}

}  // namespace

// With only what a node cannot do without (a robot's index, a trainer's run directory), every
// member a row fills reads as the options struct's initialiser wrote it, and the table documents
// that default (ParamSpec::def).
TEST(ParamTable, DefaultReadGivesTheStructsDefaults) {
  int rows = 0;
  forEachNode([&](const auto& n) {
    const auto o = [&] {
      ParamReader p(params(n.given), n.ns);
      return n.from_params(p);
    }();
    const auto& defaults = n.table->defaults();
    for (const auto& r : n.table->rows()) {
      if (r.spec.required || n.given.count(r.spec.name)) continue;
      EXPECT_EQ(r.value(o), r.value(defaults))
          << n.name << ": ~" << r.spec.name << " (" << r.spec.member << ") read without a value";
      if (!derivedDefault(r.spec)) {
        EXPECT_EQ(r.spec.def, r.value(defaults))
            << n.name << ": ~" << r.spec.name << " documents another default than " << r.spec.member
            << "'s";
      }
      ++rows;
    }
  });
  EXPECT_GT(rows, 100);
}

// A default the row would refuse if it were given: every default lies in its range, or is one of
// its choices.
TEST(ParamTable, EveryDefaultIsAllowedByItsRow) {
  forEachNode([&](const auto& n) {
    for (const auto& r : n.table->rows()) {
      const ParamSpec& s = r.spec;
      if (s.required) continue;
      if (s.has_range) {
        const double d = std::strtod(s.def.c_str(), nullptr);
        EXPECT_TRUE(d >= s.min && d <= s.max) << n.name << ": ~" << s.name << " defaults to "
                                              << s.def << ", outside its " << rangeText(s);
      }
      if (!s.allowed.empty()) {
        EXPECT_NE(std::find(s.allowed.begin(), s.allowed.end(), s.def), s.allowed.end())
            << n.name << ": ~" << s.name << " defaults to '" << s.def << "', not a choice";
      }
      EXPECT_FALSE(s.doc.empty()) << n.name << ": ~" << s.name << " has no doc";
      EXPECT_FALSE(s.member.empty()) << n.name << ": ~" << s.name << " names no member";
    }
  });
}

// Each row reads a value into its own member and leaves every other member at its default (a
// row pointing at another row's member, or at none, fails here).
TEST(ParamTable, EveryRowFillsItsOwnMember) {
  int rows = 0;
  forEachNode([&](const auto& n) {
    const auto& defaults = n.table->defaults();
    for (const auto& r : n.table->rows()) {
      const auto [value, text] = otherValue(r.spec);
      ASSERT_NE(text, r.spec.def) << n.name << ": ~" << r.spec.name;
      const auto o = tableRead(n, {{r.spec.name, value}});
      EXPECT_EQ(r.value(o), text) << n.name << ": ~" << r.spec.name << " -> " << r.spec.member;
      for (const auto& other : n.table->rows()) {
        if (&other == &r || other.spec.required || derivedDefault(other.spec)) continue;
        EXPECT_EQ(other.value(o), other.value(defaults))
            << n.name << ": setting ~" << r.spec.name << " changed " << other.spec.member;
      }
      ++rows;
    }
  });
  EXPECT_GT(rows, 100);
}

// The same through the node's whole reading (its rules and what it derives from the rows): a
// value the rules let through reaches the options the node runs with (a member the reading
// overwrites after the table, or a row filling a member the node derives, fails here).
TEST(ParamTable, EveryRowReachesTheNodesOptions) {
  int reached = 0, refused_by_rules = 0;
  forEachNode([&](const auto& n) {
    for (const auto& r : n.table->rows()) {
      if (n.given.count(r.spec.name)) continue;
      const auto [value, text] = otherValue(r.spec);
      Values kv = n.given;
      kv[r.spec.name] = value;
      try {
        ParamReader p(params(kv), n.ns);
        EXPECT_EQ(r.value(n.from_params(p)), text)
            << n.name << ": ~" << r.spec.name << " -> " << r.spec.member;
        ++reached;
      } catch (const std::invalid_argument& e) {
        // A rule across parameters (or a key file that is not there) refuses this value alone;
        // it names the parameter it refuses.
        EXPECT_TRUE(contains(e.what(), r.spec.name)) << n.name << ": " << e.what();
        ++refused_by_rules;
      }
    }
  });
  std::printf("%d rows reached the options, %d values refused by a rule alone\n", reached,
              refused_by_rules);
  EXPECT_GT(reached, 90);
}

// Just outside either end of a numeric row's range (where an XML-RPC integer can say it), the
// node refuses the value, naming the parameter with its namespace, the value and the range.
TEST(ParamTable, OutOfRangeIsRefusedNamingParameterValueAndRange) {
  int refused = 0;
  forEachNode([&](const auto& n) {
    for (const auto& r : n.table->rows()) {
      const ParamSpec& s = r.spec;
      if (!s.has_range) continue;
      std::vector<std::pair<XmlRpc::XmlRpcValue, std::string>> bad;
      if (s.type == "int") {
        if (s.min - 1 >= double(INT32_MIN))
          bad.emplace_back(XmlRpc::XmlRpcValue(int(s.min - 1)), std::to_string(int(s.min - 1)));
        if (s.max + 1 <= double(INT32_MAX))
          bad.emplace_back(XmlRpc::XmlRpcValue(int(s.max + 1)), std::to_string(int(s.max + 1)));
      } else {
        const double below = s.min - 0.5 * std::max(1.0, std::fabs(s.min));
        const double above = s.max + 0.5 * std::max(1.0, std::fabs(s.max));
        bad.emplace_back(XmlRpc::XmlRpcValue(below), realText(below));
        bad.emplace_back(XmlRpc::XmlRpcValue(above), realText(above));
      }
      for (const auto& [value, text] : bad) {
        Values kv = n.given;
        kv[s.name] = value;
        const std::string e = errorOf(n, kv);
        EXPECT_TRUE(contains(
            e, "parameter " + n.ns + "/" + s.name + " = " + text + " is invalid: " + rangeText(s)))
            << n.name << ": ~" << s.name << " = " << text << ": " << e;
        ++refused;
      }
    }
  });
  EXPECT_GT(refused, 120);
}

// A word that is not one of a choice's is refused, naming the words allowed; each allowed word
// reads as itself (through the member's enum, where it is one).
TEST(ParamTable, UnknownChoiceIsRefusedNamingTheWordsAllowed) {
  int choices = 0;
  forEachNode([&](const auto& n) {
    for (const auto& r : n.table->rows()) {
      const ParamSpec& s = r.spec;
      if (s.allowed.empty()) continue;
      std::string words;
      for (const std::string& w : s.allowed) words += (words.empty() ? "" : ", ") + w;
      Values kv = n.given;
      kv[s.name] = std::string("no_such_word");
      const std::string e = errorOf(n, kv);
      EXPECT_TRUE(contains(e, "parameter " + n.ns + "/" + s.name +
                                  " = 'no_such_word' is invalid: allowed values: " + words))
          << n.name << ": ~" << s.name << ": " << e;
      for (const std::string& w : s.allowed)
        EXPECT_EQ(r.value(tableRead(n, {{s.name, w}})), w) << n.name << ": ~" << s.name;
      ++choices;
    }
  });
  EXPECT_GE(choices, 9);
}

// A required row missing is refused by name; any parameter no row has is refused, listing the
// rows' names.
TEST(ParamTable, RequiredAndUnknownParameters) {
  forEachNode([&](const auto& n) {
    for (const auto& r : n.table->rows()) {
      if (!r.spec.required) continue;
      Values kv = n.given;
      kv.erase(r.spec.name);
      EXPECT_TRUE(contains(errorOf(n, kv), "parameter " + n.ns + "/" + r.spec.name +
                                               " = (not set) is invalid: this parameter is "
                                               "required"))
          << n.name << ": " << errorOf(n, kv);
    }
    if (!n.finishes) return;
    Values kv = n.given;
    kv["no_such_parameter"] = 1;
    const std::string e = errorOf(n, kv);
    const std::string head = "unknown parameter(s) under " + n.ns + ": no_such_parameter (known: ";
    ASSERT_TRUE(contains(e, head)) << n.name << ": " << e;
    // The known ones are the table's rows, all of them.
    std::set<std::string> known, rows;
    std::istringstream list(e.substr(e.find(head) + head.size()));
    for (std::string name; std::getline(list, name, ',');) {
      name.erase(0, name.find_first_not_of(' '));
      if (!name.empty() && name.back() == ')') name.pop_back();
      known.insert(name);
    }
    for (const auto& r : n.table->rows()) rows.insert(r.spec.name);
    EXPECT_EQ(known, rows) << n.name << ": " << e;
  });
}

// The nodes' choices held as enums spell the words the parameters take, and read them back.
TEST(ParamTable, NodeEnumWords) {
  using fcmnet::test::expectEnumWords;
  using namespace fcmnet::bridge;
  expectEnumWords("~callbacks", parseCallbackMode,
                  {{CallbackMode::kInline, "inline"},
                   {CallbackMode::kSpinner, "spinner"},
                   {CallbackMode::kTeam, "team"}},
                  "inline|spinner|team");
  expectEnumWords("~pose_source", parsePoseSource,
                  {{PoseSource::kOdom, "odom"}, {PoseSource::kTf, "tf"}}, "odom|tf");
  expectEnumWords("~drive", parseDrive, {{Drive::kHolonomic, "holonomic"}, {Drive::kDiff, "diff"}},
                  "holonomic|diff");
  expectEnumWords("~mode", parseTrainerMode,
                  {{TrainerMode::kEmbedded, "embedded"}, {TrainerMode::kAggregate, "aggregate"}},
                  "embedded|aggregate");
}

// team_node and replay_bag_node read the policy's table; team_node's robots default to the team
// queue by setting ~callbacks to "team" (the enum's word).
TEST(ParamTable, CallbacksReadAsTheirEnum) {
  using fcmnet::bridge::CallbackMode;
  using fcmnet::bridge::PolicyNodeOptions;
  for (const auto& [word, mode] :
       std::vector<std::pair<std::string, CallbackMode>>{{"inline", CallbackMode::kInline},
                                                         {"spinner", CallbackMode::kSpinner},
                                                         {"team", CallbackMode::kTeam}}) {
    ParamReader p(params({{"index", 1}, {"init_seed", 2}, {"callbacks", word}}), "/robot_1/policy");
    EXPECT_EQ(PolicyNodeOptions::fromParams(p).callbacks, mode) << word;
  }
}
