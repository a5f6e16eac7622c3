#include "fcmnet/bridge/settings_pin.h"

#include <ros/ros.h>

#include <cstdlib>
#include <fstream>
#include <iterator>
#include <stdexcept>

namespace fcmnet::bridge {

namespace {
constexpr const char* kDirEnv = "FCMNET_SETTINGS_DIR";
constexpr const char* kAcceptEnv = "FCMNET_ACCEPT_SETTINGS_CHANGE";

/// The value of `__log:=` among this process's arguments ("" without one).
std::string logArgument() {
  std::ifstream in("/proc/self/cmdline", std::ios::binary);
  const std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string key = "__log:=";
  std::string found;
  size_t at = 0;
  while (at < all.size()) {
    const size_t end = all.find('\0', at);
    const std::string arg = all.substr(at, end == std::string::npos ? std::string::npos : end - at);
    if (arg.compare(0, key.size(), key) == 0) found = arg.substr(key.size());
    if (end == std::string::npos) break;
    at = end + 1;
  }
  return found;
}

bool acceptChanges() {
  const char* v = std::getenv(kAcceptEnv);
  return v && std::string(v) == "1";
}
}  // namespace

std::string settingsRecordDir() {
  if (const char* d = std::getenv(kDirEnv); d && *d) return d;
  const std::string log = logArgument();
  const size_t slash = log.find_last_of('/');
  if (log.empty() || slash == std::string::npos || slash == 0) return "";
  return log.substr(0, slash);
}

void pinSecuritySettings(const std::string& who, const std::string& node_name,
                         const std::string& ns, const std::vector<PinnedSetting>& settings) {
  const std::string dir = settingsRecordDir();
  if (dir.empty()) {
    ROS_WARN(
        "%s: security settings not pinned: no roslaunch run (__log:=) and no %s; a restart "
        "would read them from the parameter server again (docs/security.md)",
        who.c_str(), kDirEnv);
    return;
  }
  // team_node's robots are one node: their namespaces tell them apart.
  const bool ns_in_name = node_name.compare(0, ns.size(), ns) == 0;
  const std::string name = ns_in_name ? node_name : node_name + "-" + ns;
  const std::string path = dir + "/" + settingsRecordName(name, ".fcmnet_settings.json");
  PinOutcome out;
  try {
    out = pinSettings(path, who, settings, acceptChanges(),
                      std::string(kAcceptEnv) + "=1 in its environment");
  } catch (const SettingsPinError& e) {
    throw std::invalid_argument(e.what());
  }
  for (const SettingChange& c : out.changes)
    ROS_WARN(
        "%s: security setting ~%s changed from '%s' to '%s' since the first start (%s)",
        who.c_str(), c.name.c_str(), c.recorded.c_str(), c.now.c_str(),
        (c.stronger ? std::string("stronger: taken") : "accepted by " + std::string(kAcceptEnv))
            .c_str());
  if (out.first) ROS_INFO("%s: security settings recorded in %s", who.c_str(), path.c_str());
}

std::vector<PinnedSetting> policySecuritySettings(const PolicyNodeOptions& o) {
  return {
      {"require_auth", o.require_auth ? "true" : "false", SettingStrength::kTrueIsStronger},
      {"team_key_file", o.team_key_file, SettingStrength::kSetIsStronger},
      {"make_team_key", o.make_team_key ? "true" : "false", SettingStrength::kFalseIsStronger},
      {"weights_topic", o.weights_topic, SettingStrength::kUnsetIsStronger},
      {"weights_public_key", o.weights_public_key, SettingStrength::kSetIsStronger},
  };
}

void pinPolicySettings(const std::string& ns, const PolicyNodeOptions& o) {
  pinSecuritySettings("policy " + std::to_string(o.index), ros::this_node::getName(), ns,
                      policySecuritySettings(o));
}

}  // namespace fcmnet::bridge
