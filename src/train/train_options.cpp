#include "fcmnet/train/train_options.h"

#include "fcmnet/core/batch_runner.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <initializer_list>
#include <map>
#include <sstream>
#include <string_view>
#include <type_traits>
#include <utility>

#include "fcmnet/core/io.h"
#include "option_table.h"

namespace fcmnet::train {

using namespace option_table;  // NOLINT: the table's types and helpers

namespace {

size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (size_t j = 1; j <= b.size(); ++j)
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] != b[j - 1])});
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

const Field& findField(const std::string& key, const std::string& where) {
  for (const auto& f : fields())
    if (f.key == key) return f;
  std::string best;
  size_t best_d = 4;  // suggest only close matches
  for (const auto& f : fields()) {
    const size_t d = editDistance(key, f.key);
    if (d < best_d) best_d = d, best = f.key;
  }
  std::string msg = where + ": unknown key '" + key + "'";
  if (!best.empty()) msg += " (did you mean '" + best + "'?)";
  throw ConfigError(msg);
}

bool parseInt(const std::string& s, int64_t* out) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(s.c_str(), &end, 10);
  if (*end == '\0' && errno == 0) {
    *out = v;
    return true;
  }
  // An exactly integral real such as 1e8.
  errno = 0;
  const double d = std::strtod(s.c_str(), &end);
  if (*end != '\0' || errno != 0 || !std::isfinite(d) || d != std::floor(d) ||
      std::fabs(d) > 9.0e15)
    return false;
  *out = static_cast<int64_t>(d);
  return true;
}

bool parseReal(const std::string& s, double* out) {
  if (s.empty()) return false;
  errno = 0;
  char* end = nullptr;
  const double d = std::strtod(s.c_str(), &end);
  if (*end != '\0' || errno == ERANGE || !std::isfinite(d)) return false;
  *out = d;
  return true;
}

void setField(TrainOptions& o, const Field& f, const std::string& value, const std::string& where) {
  const std::string head = where + ": " + f.key + " = '" + value + "'";
  void* p = f.ref(o);
  switch (f.kind) {
    case Kind::kInt: {
      int64_t v = 0;
      if (!parseInt(value, &v)) throw ConfigError(head + ": expected an integer");
      if (double(v) < f.min || double(v) > f.max)
        throw ConfigError(head + ": out of range, allowed " + formatRange(f));
      if (f.is64)
        *static_cast<int64_t*>(p) = v;
      else
        *static_cast<int*>(p) = static_cast<int>(v);
      break;
    }
    case Kind::kReal: {
      double v = 0;
      if (!parseReal(value, &v)) throw ConfigError(head + ": expected a finite real number");
      const bool low = f.min_open ? !(v > f.min) : !(v >= f.min);
      if (low || v > f.max) throw ConfigError(head + ": out of range, allowed " + formatRange(f));
      *static_cast<double*>(p) = v;
      break;
    }
    case Kind::kBool: {
      bool v;
      if (value == "true")
        v = true;
      else if (value == "false")
        v = false;
      else
        throw ConfigError(head + ": expected a boolean (true or false)");
      *static_cast<bool*>(p) = v;
      break;
    }
    case Kind::kChoice: {
      if (std::find(f.choices.begin(), f.choices.end(), value) == f.choices.end()) {
        std::string list;
        for (const auto& c : f.choices) list += (list.empty() ? "" : " | ") + c;
        throw ConfigError(head + ": expected one of " + list);
      }
      *static_cast<std::string*>(p) = value;
      break;
    }
    case Kind::kEnum: {
      if (!f.set_enum(o, value)) {
        std::string list;
        for (const auto& c : f.choices) list += (list.empty() ? "" : " | ") + c;
        throw ConfigError(head + ": expected one of " + list);
      }
      break;
    }
    case Kind::kString: {
      for (const char ch : value)
        if (static_cast<unsigned char>(ch) < 0x20)
          throw ConfigError(head + ": control characters are not allowed");
      *static_cast<std::string*>(p) = value;
      break;
    }
  }
}

std::string getField(const TrainOptions& o, const Field& f) {
  void* p = f.ref(const_cast<TrainOptions&>(o));
  switch (f.kind) {
    case Kind::kInt:
      return f.is64 ? std::to_string(*static_cast<int64_t*>(p))
                    : std::to_string(*static_cast<int*>(p));
    case Kind::kReal:
      return formatReal(*static_cast<double*>(p));
    case Kind::kBool:
      return *static_cast<bool*>(p) ? "true" : "false";
    case Kind::kEnum:
      return f.get_enum(o);
    case Kind::kChoice:
    case Kind::kString:
      return *static_cast<std::string*>(p);
  }
  return "";
}

/// "line N" of a parsed node (yaml-cpp counts from 0), or "?" when the node has no position.
std::string lineOf(const YAML::Node& n) {
  const YAML::Mark m = n.Mark();
  return m.line >= 0 ? "line " + std::to_string(m.line + 1) : std::string("?");
}

/// A key written at the top level, without a section (`task`).
bool isTopLevelKey(const std::string& key) {
  for (const auto& f : fields())
    if (f.key == key && f.key.find('.') == std::string::npos) return true;
  return false;
}

void applyYaml(TrainOptions& o, const YAML::Node& root, const std::string& source) {
  // Text without a single key (an empty file, comments only) is refused: a run would otherwise
  // start from the built-in defaults while its user believes it runs the file. No file at all is
  // loadTrainOptions("").
  if (!root || root.IsNull())
    throw ConfigError(
        source +
        ": holds no options (empty, or comments only); give at least one section "
        "(model, arena, ppo, curriculum, run, smac), or no options file for the defaults");
  if (!root.IsMap()) throw ConfigError(source + ": top level must be a map of sections");
  // yaml-cpp keeps every entry of a map whose key repeats (the last would win): each repeated
  // section or key is an error naming both places.
  std::map<std::string, std::string> sections_seen;
  for (const auto& sec : root) {
    const std::string sname = sec.first.as<std::string>();
    const YAML::Node& body = sec.second;
    if (const auto seen = sections_seen.find(sname); seen != sections_seen.end())
      throw ConfigError(source + ": section '" + sname + "' is given twice (" + lineOf(sec.first) +
                        ", first at " + seen->second + "): merge them into one");
    sections_seen[sname] = lineOf(sec.first);
    if (sname.find('.') == std::string::npos && isTopLevelKey(sname)) {  // `task: smac`
      if (!body.IsScalar())
        throw ConfigError(source + ": " + sname + ": expected a scalar value (" +
                          lineOf(sec.first) + ")");
      setField(o, findField(sname, source), body.Scalar(), source);
      continue;
    }
    bool known = false;
    for (const auto& f : fields())
      if (f.key.compare(0, sname.size() + 1, sname + ".") == 0) known = true;
    if (!known) {
      // Maybe a key written at the top level without its section.
      std::string hint;
      for (const auto& f : fields())
        if (f.key.substr(f.key.find('.') + 1) == sname) hint = " (did you mean '" + f.key + "'?)";
      throw ConfigError(
          source + ": unknown section '" + sname +
          "' (top-level keys: task; sections: model, arena, ppo, curriculum, run, smac)" + hint);
    }
    if (body.IsNull()) continue;
    if (!body.IsMap()) throw ConfigError(source + ": section '" + sname + "' must be a map");
    std::map<std::string, std::string> keys_seen;
    for (const auto& kv : body) {
      const std::string key = sname + "." + kv.first.as<std::string>();
      const Field& f = findField(key, source);
      if (const auto seen = keys_seen.find(key); seen != keys_seen.end())
        throw ConfigError(source + ": " + key + " is given twice (" + lineOf(kv.first) +
                          ", first at " + seen->second + "): keep one");
      keys_seen[key] = lineOf(kv.first);
      if (f.kind == Kind::kString && kv.second.IsNull()) {
        setField(o, f, "", source);  // `key:` with nothing after it: the empty string
        continue;
      }
      if (!kv.second.IsScalar())
        throw ConfigError(source + ": " + key + ": expected a scalar value, not a " +
                          (kv.second.IsMap()        ? "map"
                           : kv.second.IsSequence() ? "list"
                                                    : "null"));
      setField(o, f, kv.second.Scalar(), source);
    }
  }
}

}  // namespace

std::string toString(TrainOrder o) {
  switch (o) {
    case TrainOrder::kSame:
      return "same";
    case TrainOrder::kRandom:
      return "random";
  }
  throw std::invalid_argument("not a TrainOrder value: " + std::to_string(static_cast<int>(o)));
}

std::string toString(Teacher t) {
  switch (t) {
    case Teacher::kOracle:
      return "oracle";
    case Teacher::kLearned:
      return "learned";
    case Teacher::kNone:
      return "none";
  }
  throw std::invalid_argument("not a Teacher value: " + std::to_string(static_cast<int>(t)));
}

std::string toString(CriticVariant v) {
  switch (v) {
    case CriticVariant::kSame:
      return "same";
    case CriticVariant::kNocomm:
      return "nocomm";
  }
  throw std::invalid_argument("not a CriticVariant value: " + std::to_string(static_cast<int>(v)));
}

namespace {
template <typename E>
E parseEnum(std::string_view field, const std::string& s, std::initializer_list<E> values) {
  std::string allowed;
  for (const E e : values) {
    if (toString(e) == s) return e;
    allowed += (allowed.empty() ? "" : "|") + toString(e);
  }
  throw std::invalid_argument(std::string(field) + " = '" + s + "': must be one of " + allowed);
}
}  // namespace

TrainOrder parseTrainOrder(std::string_view field, const std::string& s) {
  return parseEnum(field, s, {TrainOrder::kSame, TrainOrder::kRandom});
}

Teacher parseTeacher(std::string_view field, const std::string& s) {
  return parseEnum(field, s, {Teacher::kOracle, Teacher::kLearned, Teacher::kNone});
}

CriticVariant parseCriticVariant(std::string_view field, const std::string& s) {
  return parseEnum(field, s, {CriticVariant::kSame, CriticVariant::kNocomm});
}

std::string toString(TaskKind t) {
  switch (t) {
    case TaskKind::kPathfinding:
      return "pathfinding";
    case TaskKind::kSmac:
      return "smac";
  }
  throw std::invalid_argument("not a TaskKind value: " + std::to_string(static_cast<int>(t)));
}

TaskKind parseTaskKind(std::string_view field, const std::string& s) {
  return parseEnum(field, s, {TaskKind::kPathfinding, TaskKind::kSmac});
}

void applyOverride(TrainOptions& opts, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ConfigError("override '" + assignment + "': expected section.key=value");
  const std::string key = assignment.substr(0, eq);
  const std::string where = "override '" + assignment + "'";
  setField(opts, findField(key, where), assignment.substr(eq + 1), where);
}

void validate(const TrainOptions& o) {
  // Ranges (also checked on load; repeated here for options built in code).
  TrainOptions copy = o;
  for (const auto& f : fields()) setField(copy, f, getField(o, f), "options");
  const int64_t batch = int64_t(o.ppo.num_arenas) * o.ppo.rollout_steps;
  if (o.ppo.minibatches > batch)
    throw ConfigError("ppo.minibatches = " + std::to_string(o.ppo.minibatches) +
                      ": more minibatches than team steps per update (num_arenas * "
                      "rollout_steps = " +
                      std::to_string(batch) + ")");
  if (o.curriculum.enabled && o.curriculum.start_radius_m < o.arena.success_radius_m)
    throw ConfigError(
        "curriculum.start_radius_m = " + formatReal(o.curriculum.start_radius_m) +
        ": must be >= arena.success_radius_m = " + formatReal(o.arena.success_radius_m));
  if (o.model.bits > 0 && o.model.variant != Variant::kFcmnet)
    throw ConfigError("model.bits = " + std::to_string(o.model.bits) +
                      ": binarized messages need model.variant = fcmnet, not " +
                      toString(o.model.variant));
  if (o.model.binarizer != Binarizer::kSign && o.model.bits == 0)
    throw ConfigError("model.binarizer = " + toString(o.model.binarizer) +
                      ": needs binarized messages (model.bits > 0); real-valued models take sign");
  if (o.ppo.bit_dropout_keep > 0 && o.ppo.bit_dropout_keep >= o.model.bits)
    throw ConfigError(
        "ppo.bit_dropout_keep = " + std::to_string(o.ppo.bit_dropout_keep) +
        ": needs binarized messages with more bits (model.bits = " + std::to_string(o.model.bits) +
        "); allowed: 0 (off) or 1.." + std::to_string(o.model.bits - 1));
  if (o.ppo.bit_noise_coef > 0 && o.model.bits == 0)
    throw ConfigError("ppo.bit_noise_coef = " + formatReal(o.ppo.bit_noise_coef) +
                      ": needs binarized messages (model.bits > 0); allowed for real-valued "
                      "messages: 0 (off)");
  if (o.ppo.teacher == Teacher::kLearned && o.ppo.teacher_weights.empty())
    throw ConfigError(
        "ppo.teacher = learned: needs ppo.teacher_weights, the weight file of a "
        "privileged actor (model.actor_input = state)");
  if (o.ppo.teacher != Teacher::kLearned && !o.ppo.teacher_weights.empty())
    throw ConfigError(
        "ppo.teacher_weights = '" + o.ppo.teacher_weights +
        "': only read with ppo.teacher = learned (ppo.teacher = " + toString(o.ppo.teacher) + ")");
  if (o.ppo.teacher == Teacher::kNone && o.ppo.teacher_coef > 0)
    throw ConfigError("ppo.teacher_coef = " + formatReal(o.ppo.teacher_coef) +
                      ": ppo.teacher = none gives no labels to imitate; allowed: 0");
  if (o.model.actor_input == ActorInput::kState && o.ppo.goal_aux_coef > 0)
    throw ConfigError("ppo.goal_aux_coef = " + formatReal(o.ppo.goal_aux_coef) +
                      ": a privileged actor (model.actor_input = " + toString(o.model.actor_input) +
                      ") reads its goal; "
                      "allowed: 0");
  if (o.model.order == MessageOrder::kRandom && o.model.variant != Variant::kFcmnet)
    throw ConfigError("model.order = random: needs model.variant = fcmnet, not " +
                      toString(o.model.variant));
  if (o.task == TaskKind::kSmac) {
    const std::string& m = o.smac.map;
    const bool word = !m.empty() && std::all_of(m.begin(), m.end(), [](char ch) {
      return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_';
    });
    if (!word)
      throw ConfigError("smac.map = '" + m +
                        "': expected a map name (letters, digits, _), e.g. 3m or 3s_vs_3z");
    if (o.smac.data_dir.empty())
      throw ConfigError("smac.data_dir = '': expected the folder of units.json and maps/");
    if (o.ppo.teacher != Teacher::kNone)
      throw ConfigError("ppo.teacher = " + toString(o.ppo.teacher) +
                        ": task smac has no scripted or learned teacher; allowed: none");
    if (o.model.actor_input != ActorInput::kObservation)
      throw ConfigError("model.actor_input = " + toString(o.model.actor_input) +
                        ": task smac: allowed: observation");
    if (o.curriculum.enabled)
      throw ConfigError(
          "curriculum.enabled = true: task smac has no success radius; allowed: "
          "false");
  }
  if (o.model.train_order == TrainOrder::kRandom && o.model.variant != Variant::kFcmnet)
    throw ConfigError("model.train_order = random: needs model.variant = fcmnet, not " +
                      toString(o.model.variant));
}

TrainOptions parseTrainOptions(const std::string& yaml_text, const std::string& source,
                               const std::vector<std::string>& overrides) {
  TrainOptions o;
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(source + ": not valid YAML: " + e.what());
  }
  applyYaml(o, root, source);
  for (const auto& a : overrides) applyOverride(o, a);
  validate(o);
  return o;
}

TrainOptions loadTrainOptions(const std::string& yaml_path,
                              const std::vector<std::string>& overrides) {
  if (yaml_path.empty()) {  // no file: the built-in defaults
    TrainOptions o;
    for (const auto& a : overrides) applyOverride(o, a);
    validate(o);
    return o;
  }
  std::string text;
  try {
    text = readFile(yaml_path, size_t(1) << 24);
  } catch (const std::exception& e) {
    throw ConfigError(e.what());
  }
  return parseTrainOptions(text, yaml_path, overrides);
}

std::string toYaml(const TrainOptions& opts) {
  std::ostringstream os;
  os << "# fcmnet training options (section.key; see include/fcmnet/train/train_options.h)\n";
  std::string section;
  for (const auto& f : fields()) {
    if (f.key.find('.') == std::string::npos) {  // a top-level key (task)
      std::string line = f.key + ": " + getField(opts, f);
      if (line.size() < 40) line += std::string(40 - line.size(), ' ');
      os << line << "  # " << f.doc << "\n";
      continue;
    }
    const std::string sec = f.key.substr(0, f.key.find('.'));
    if (sec != section) {
      os << sec << ":\n";
      section = sec;
    }
    std::string value = getField(opts, f);
    if (f.kind == Kind::kString) {
      std::string q = "\"";
      for (const char ch : value)
        q += (ch == '"' || ch == '\\') ? std::string("\\") + ch : std::string(1, ch);
      value = q + "\"";
    }
    std::string line = "  " + f.key.substr(sec.size() + 1) + ": " + value;
    if (line.size() < 40) line += std::string(40 - line.size(), ' ');
    os << line << "  # " << f.doc << "\n";
  }
  return os.str();
}

std::vector<std::string> trainOptionKeys() {
  std::vector<std::string> keys;
  for (const auto& f : fields()) keys.push_back(f.key);
  return keys;
}

std::string toString(Schedule s) {
  switch (s) {
    case Schedule::kConstant:
      return "constant";
    case Schedule::kLinear:
      return "linear";
  }
  throw std::invalid_argument("not a Schedule value: " + std::to_string(static_cast<int>(s)));
}

Schedule parseSchedule(std::string_view field, const std::string& s) {
  return parseEnum(field, s, {Schedule::kConstant, Schedule::kLinear});
}

}  // namespace fcmnet::train
