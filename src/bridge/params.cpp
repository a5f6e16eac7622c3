#include "fcmnet/bridge/params.h"

#include <ros/node_handle.h>

#include <cmath>
#include <sstream>
#include <stdexcept>

namespace fcmnet::bridge {

ParamReader::ParamReader(const ros::NodeHandle& private_nh) : ns_(private_nh.getNamespace()) {
  XmlRpc::XmlRpcValue v;
  if (private_nh.getParam(ns_, v) && v.getType() == XmlRpc::XmlRpcValue::TypeStruct) params_ = v;
}

ParamReader::ParamReader(XmlRpc::XmlRpcValue params, std::string ns)
    : params_(std::move(params)), ns_(std::move(ns)) {}

bool ParamReader::has(const std::string& name) const {
  return params_.getType() == XmlRpc::XmlRpcValue::TypeStruct && params_.hasMember(name);
}

std::string ParamReader::valueText(const std::string& name) const {
  XmlRpc::XmlRpcValue v = params_;  // operator[] is non-const
  XmlRpc::XmlRpcValue& x = v[name];
  switch (x.getType()) {
    case XmlRpc::XmlRpcValue::TypeString:
      return "'" + static_cast<std::string>(x) + "'";
    case XmlRpc::XmlRpcValue::TypeInt:
      return std::to_string(static_cast<int>(x));
    case XmlRpc::XmlRpcValue::TypeDouble: {
      std::ostringstream os;
      os << static_cast<double>(x);
      return os.str();
    }
    case XmlRpc::XmlRpcValue::TypeBoolean:
      return static_cast<bool>(x) ? "true" : "false";
    default:
      return x.toXml();
  }
}

void ParamReader::fail(const std::string& name, const std::string& value,
                       const std::string& allowed) const {
  std::string ns = ns_;
  if (!ns.empty() && ns.back() != '/') ns += '/';
  throw std::invalid_argument("parameter " + ns + name + " = " + value + " is invalid: " + allowed);
}

namespace {
ParamSpec makeSpec(const std::string& name, const std::string& type, std::string def,
                   bool has_range = false, double min = 0, double max = 0,
                   std::vector<std::string> allowed = {}) {
  ParamSpec s;
  s.name = name;
  s.type = type;
  s.def = std::move(def);
  s.has_range = has_range;
  s.min = min;
  s.max = max;
  s.allowed = std::move(allowed);
  return s;
}

std::string rangeText(const ParamSpec& s) {
  const auto num = [&](double v) {
    if (s.type == "int" && v == 2147483647.0) return std::string("2^31 - 1");
    std::ostringstream os;
    os << v;
    return os.str();
  };
  return "[" + num(s.min) + ", " + num(s.max) + "]";
}
}  // namespace

std::string markdownRow(const ParamSpec& s) {
  std::string type = s.type;
  if (type == "topic") type = "bool or string";
  if (type == "list") type = "list of strings, or one string";
  std::string def = s.required ? "required" : s.def;
  if (!s.required && (s.type == "string" || s.type == "topic" || s.type == "list")) {
    if (def.empty())
      def = s.type == "list" ? "[]" : "\"\"";
    else
      def = "`" + def + "`";
  }
  std::string allowed;
  if (s.has_range) allowed = rangeText(s);
  for (const std::string& a : s.allowed)
    allowed += (allowed.empty() ? "" : ", ") + (a.empty() ? std::string("\"\"") : a);
  return "| `~" + s.name + "` | " + type + " | " + def + " | " + allowed + " | " + s.doc + " |";
}

void ParamReader::record(ParamSpec spec) {
  for (const ParamSpec& s : specs_)
    if (s.name == spec.name) return;  // asked again (e.g. a cross-check): the first ask counts
  specs_.push_back(std::move(spec));
}

int64_t ParamReader::integer(const std::string& name, int64_t def, int64_t min, int64_t max) {
  used_.insert(name);
  record(makeSpec(name, "int", std::to_string(def), true, double(min), double(max)));
  if (!has(name)) return def;
  XmlRpc::XmlRpcValue& x = params_[name];
  if (x.getType() != XmlRpc::XmlRpcValue::TypeInt)
    fail(name, valueText(name), "expected an integer");
  const int64_t v = static_cast<int>(x);
  if (v < min || v > max)
    fail(name, valueText(name),
         "allowed range [" + std::to_string(min) + ", " + std::to_string(max) + "]");
  return v;
}

double ParamReader::real(const std::string& name, double def, double min, double max) {
  used_.insert(name);
  {
    std::ostringstream d;
    d << def;
    record(makeSpec(name, "double", d.str(), true, min, max));
  }
  if (!has(name)) return def;
  XmlRpc::XmlRpcValue& x = params_[name];
  double v = 0;
  if (x.getType() == XmlRpc::XmlRpcValue::TypeDouble)
    v = static_cast<double>(x);
  else if (x.getType() == XmlRpc::XmlRpcValue::TypeInt)
    v = static_cast<int>(x);
  else
    fail(name, valueText(name), "expected a number");
  if (!std::isfinite(v) || v < min || v > max) {
    std::ostringstream os;
    os << "allowed range [" << min << ", " << max << "]";
    fail(name, valueText(name), os.str());
  }
  return v;
}

bool ParamReader::boolean(const std::string& name, bool def) {
  used_.insert(name);
  record(makeSpec(name, "bool", def ? "true" : "false"));
  if (!has(name)) return def;
  XmlRpc::XmlRpcValue& x = params_[name];
  if (x.getType() != XmlRpc::XmlRpcValue::TypeBoolean)
    fail(name, valueText(name), "expected true or false");
  return static_cast<bool>(x);
}

std::string ParamReader::str(const std::string& name, const std::string& def,
                             const std::vector<std::string>& allowed) {
  used_.insert(name);
  record(makeSpec(name, "string", def, false, 0, 0, allowed));
  std::string v = def;
  if (has(name)) {
    XmlRpc::XmlRpcValue& x = params_[name];
    if (x.getType() != XmlRpc::XmlRpcValue::TypeString)
      fail(name, valueText(name), "expected a string");
    v = static_cast<std::string>(x);
  }
  if (allowed.empty()) return v;
  for (const auto& a : allowed)
    if (a == v) return v;
  std::string list;
  for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
  fail(name, "'" + v + "'", "allowed values: " + list);
}

std::vector<std::string> ParamReader::strList(const std::string& name,
                                              const std::vector<std::string>& def) {
  used_.insert(name);
  record(makeSpec(name, "list", ""));
  if (!has(name)) return def;
  XmlRpc::XmlRpcValue& x = params_[name];
  std::vector<std::string> out;
  if (x.getType() == XmlRpc::XmlRpcValue::TypeString) {
    std::istringstream is(static_cast<std::string>(x));
    for (std::string item; is >> item;) out.push_back(item);
    return out;
  }
  if (x.getType() != XmlRpc::XmlRpcValue::TypeArray)
    fail(name, valueText(name), "expected a list of strings or a string");
  for (int k = 0; k < x.size(); ++k) {
    if (x[k].getType() != XmlRpc::XmlRpcValue::TypeString)
      fail(name, valueText(name),
           "expected a list of strings (item " + std::to_string(k) + " is not a string)");
    out.push_back(static_cast<std::string>(x[k]));
  }
  return out;
}

std::string ParamReader::topicOrFlag(const std::string& name, const std::string& on_value,
                                     const std::string& def) {
  used_.insert(name);
  record(makeSpec(name, "topic", def));
  if (!has(name)) return def;
  XmlRpc::XmlRpcValue& x = params_[name];
  if (x.getType() == XmlRpc::XmlRpcValue::TypeBoolean) return static_cast<bool>(x) ? on_value : "";
  if (x.getType() == XmlRpc::XmlRpcValue::TypeString) return static_cast<std::string>(x);
  fail(name, valueText(name), "expected true, false or a topic name");
}

std::string ParamReader::requiredStr(const std::string& name) {
  if (!has(name)) {
    used_.insert(name);
    fail(name, "(not set)", "this parameter is required");
  }
  std::string v = str(name, "");
  for (ParamSpec& s : specs_)
    if (s.name == name) s.required = true;
  return v;
}

void ParamReader::finish() const {
  if (params_.getType() != XmlRpc::XmlRpcValue::TypeStruct) return;
  std::string unknown;
  XmlRpc::XmlRpcValue v = params_;
  for (auto it = v.begin(); it != v.end(); ++it)
    if (!used_.count(it->first)) unknown += (unknown.empty() ? "" : ", ") + it->first;
  if (!unknown.empty()) {
    std::string known;
    for (const auto& k : used_) known += (known.empty() ? "" : ", ") + k;
    throw std::invalid_argument("unknown parameter(s) under " + ns_ + ": " + unknown +
                                " (known: " + known + ")");
  }
}

}  // namespace fcmnet::bridge
