#pragma once
/// @file params.h
/// Start-up parameter reading for the nodes: every private (`~`) parameter is read once, checked
/// against its allowed range, and any parameter the node does not know is an error (a typo).
/// Errors are std::invalid_argument with the parameter's name, the value and what is allowed; the
/// node's main() turns them into ROS_FATAL and a non-zero exit.

#include <xmlrpcpp/XmlRpcValue.h>

#include <cstdint>
#include <set>
#include <string>
#include <vector>

namespace ros {
class NodeHandle;
}

namespace fcmnet::bridge {

/// What a node asked for one parameter: the reader's record of the node's options table (the
/// reference page docs/ros_api.md is tested against it, so defaults and ranges cannot drift).
struct ParamSpec {
  std::string name;
  std::string type;  ///< int | double | bool | string | list | topic
  std::string def;   ///< the default as text ("" for strings and required values)
  bool has_range = false;
  double min = 0, max = 0;           ///< int / double
  std::vector<std::string> allowed;  ///< string choices (empty: any)
  bool required = false;
};

class ParamReader {
 public:
  /// Reads all parameters under the private handle's namespace.
  explicit ParamReader(const ros::NodeHandle& private_nh);
  /// From an XML-RPC struct (what the parameter server returns for a namespace); `ns` is used in
  /// error messages only. For tests and for nodes that get parameters elsewhere.
  ParamReader(XmlRpc::XmlRpcValue params, std::string ns);

  int64_t integer(const std::string& name, int64_t def, int64_t min, int64_t max);
  double real(const std::string& name, double def, double min, double max);
  bool boolean(const std::string& name, bool def);
  /// `allowed` empty: any string.
  std::string str(const std::string& name, const std::string& def,
                  const std::vector<std::string>& allowed = {});
  /// A list of strings, or one string holding whitespace-separated items (convenient from a
  /// roslaunch argument); missing: `def`.
  std::vector<std::string> strList(const std::string& name,
                                   const std::vector<std::string>& def = {});
  /// A topic that can also be switched on or off: false -> "", true -> `on_value`, a string ->
  /// itself (empty = off); missing: "".
  std::string topicOrFlag(const std::string& name, const std::string& on_value);
  /// A value the user must choose: missing is an error.
  std::string requiredStr(const std::string& name);
  bool has(const std::string& name) const;

  /// Throws if a parameter was set that no accessor asked for.
  void finish() const;
  /// Every parameter asked for so far, in the order first asked, with its default and range.
  const std::vector<ParamSpec>& specs() const { return specs_; }

  /// Throws std::invalid_argument naming the parameter (with its namespace), the value and what is
  /// allowed; for the checks across parameters that a node makes after reading them.
  [[noreturn]] void fail(const std::string& name, const std::string& value,
                         const std::string& allowed) const;

 private:
  std::string valueText(const std::string& name) const;
  XmlRpc::XmlRpcValue params_;
  std::string ns_;
  std::set<std::string> used_;
  std::vector<ParamSpec> specs_;
  void record(ParamSpec spec);
};

}  // namespace fcmnet::bridge
