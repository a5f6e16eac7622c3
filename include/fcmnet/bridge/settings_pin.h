#pragma once
/// @file settings_pin.h
/// The ROS side of fcmnet/core/settings_pin.h (docs/security.md, "Settings that fail closed"):
/// where a node's record of its security settings lives and how the operator overrides it.
///
/// The record is scoped to the run: roslaunch starts (and respawns) every node with `__log:=
/// $ROS_HOME/log/<run_id>/<node>.log` on its command line, which nothing on the ROS graph can
/// change; the record is `<that folder>/<node>.fcmnet_settings.json`. So a respawned node finds
/// the record of its first start, and a new roslaunch run (a new master) starts afresh.
/// FCMNET_SETTINGS_DIR in the node's environment names another folder (for a node restarted by
/// something other than roslaunch). A node with neither (started by hand) pins nothing and says so.
/// FCMNET_ACCEPT_SETTINGS_CHANGE=1 in the node's environment accepts a changed setting (logged,
/// and recorded).

#include <string>
#include <vector>

#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/core/settings_pin.h"

namespace fcmnet::bridge {

/// The folder of the run's records: FCMNET_SETTINGS_DIR, else the folder of `__log:=` on this
/// process's command line (/proc/self/cmdline), else "".
std::string settingsRecordDir();

/// Pins `settings` of the node `node_name` (record name from it and `ns`: team_node's robots share
/// one node name). `who` names it in the log. Logs what was taken (a ROS_WARN for a change).
/// @throw std::invalid_argument with the SettingsPinError's message: a weaker or changed setting.
void pinSecuritySettings(const std::string& who, const std::string& node_name,
                         const std::string& ns, const std::vector<PinnedSetting>& settings);

/// policy_node's (and deploy_node's) security settings: require_auth, team_key_file,
/// make_team_key, weights_topic, weights_public_key.
std::vector<PinnedSetting> policySecuritySettings(const PolicyNodeOptions& o);

/// The call in PolicyNode's start-up: pins policySecuritySettings(o) for this process's node.
void pinPolicySettings(const std::string& ns, const PolicyNodeOptions& o);

}  // namespace fcmnet::bridge
