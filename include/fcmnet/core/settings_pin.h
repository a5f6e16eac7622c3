#pragma once
/// @file settings_pin.h
/// Security settings that fail closed across a restart (docs/security.md, "Settings that fail
/// closed"), ROS-free. A node's security settings come from the parameter server, which any node
/// may write; a node restarted by roslaunch (respawn) reads them again. So a node records the
/// settings it first started with in a local file, and on every later start within the same run
/// compares: a value that is weaker (or merely different) than the recorded one is refused, with
/// an error naming the setting, the recorded and the new value, unless the operator's local
/// override says so (then the record takes the new value). A stronger value is taken and recorded.
///
/// The record file is JSON, written to a temporary file and renamed into place (mode 0600); a
/// record that cannot be read, is not a regular file or does not parse is an error too (fail
/// closed), never a fresh start.

#include <stdexcept>
#include <string>
#include <vector>

namespace fcmnet {

/// Which value of a setting is the stronger one.
enum class SettingStrength {
  kTrueIsStronger,   ///< "true" / "false" (require_auth, goal_auth)
  kFalseIsStronger,  ///< "true" / "false" (make_team_key)
  kSetIsStronger,    ///< "" is weaker than any value; two different values are a change
                     ///< (team_key_file, weights_public_key)
  kUnsetIsStronger,  ///< any value is weaker than ""; two different values are a change
                     ///< (weights_topic: following a topic at all is the exposure)
};

struct PinnedSetting {
  std::string name;   ///< the parameter, e.g. "require_auth"
  std::string value;  ///< as text ("true", a path, "")
  SettingStrength strength = SettingStrength::kSetIsStronger;
};

struct SettingChange {
  std::string name, recorded, now;
  bool weaker = false;  ///< false: stronger (taken) or sideways (refused as weaker)
  bool stronger = false;
};

/// The differences of `now` against `recorded` (settings by name; a name only in `now` is not a
/// change: it is recorded as it is).
std::vector<SettingChange> compareSettings(const std::vector<PinnedSetting>& recorded,
                                           const std::vector<PinnedSetting>& now);

/// A refused change: what() names every refused setting with both values and the override.
class SettingsPinError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct PinOutcome {
  bool first = false;                  ///< no record yet: this start made it
  std::vector<SettingChange> changes;  ///< taken: stronger ones, or any with the override
};

/// Compares `now` with the record in `path` (made, with its folder, when missing) and updates it.
/// `who` names the node in messages; `override_hint` says how to accept a change (the override's
/// name). @throw SettingsPinError when a setting is weaker or changed sideways and
/// !accept_changes, or the record cannot be read or written.
PinOutcome pinSettings(const std::string& path, const std::string& who,
                       const std::vector<PinnedSetting>& now, bool accept_changes,
                       const std::string& override_hint);

/// A file name for node `node_name` ("/robot_2/policy" -> "robot_2-policy", as roslaunch names
/// its log files) with `suffix` appended; characters other than [A-Za-z0-9_.-] become '-'.
std::string settingsRecordName(const std::string& node_name, const std::string& suffix);

}  // namespace fcmnet
