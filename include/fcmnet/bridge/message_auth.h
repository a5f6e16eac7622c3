#pragma once
/// @file message_auth.h
/// Team authentication of the messages between the world and the robots over ROS
/// (docs/security.md): the team-key parameters every team node reads (~team_key_file,
/// ~make_team_key, ~require_auth), the tags of fcmnet/Observation and fcmnet/CriticState (world ->
/// robot i) and fcmnet/Action (robot i -> world) over their canonical encodings
/// (fcmnet/core/team_auth.h: a type tag of their own each, so a tag of one kind is never valid for
/// another), and the world's acceptance rule for an action. Channel messages are tagged by the
/// chain protocol itself (fcmnet/core/chain_protocol.h).

#include <memory>
#include <string>

#include "fcmnet/Action.h"
#include "fcmnet/ChannelMessage.h"
#include "fcmnet/CriticState.h"
#include "fcmnet/Observation.h"
#include "fcmnet/RunAnnouncement.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/core/run_follow.h"
#include "fcmnet/core/team_auth.h"
#include "fcmnet/sim/world_stepper.h"

namespace fcmnet::bridge {

/// A team node's key parameters, read (and the key loaded) at start-up.
struct TeamAuthOptions {
  /// The team key file ("" = an unauthenticated node: nothing tagged, nothing checked).
  std::string team_key_file;
  /// Make the key file (mode 0600) when it does not exist: the launch files' default key of a
  /// one-machine team ($ROS_HOME/fcmnet_team.key). Never for a key given by the user: robots on
  /// other machines must get the same file.
  bool make_team_key = false;
  /// With a key: refuse untagged messages (default); false also accepts them (tagged ones must
  /// still verify). Without a key it must be false.
  bool require_auth = false;
  std::shared_ptr<const TeamKey> team_key;
  /// The team's namespace (teamPrefix: ends in '/'), in every tag (docs/security.md, "Runs"):
  /// not a parameter, the node sets it from its own namespace.
  std::string team_namespace = "/";

  /// The key parameters' rows (teamAuthParamRows), for a node whose table includes them.
  static const ParamTable<TeamAuthOptions>& paramTable();
  /// Reads the rows (not finish(): they belong to a node's parameters), then checks them and
  /// loads the key (check). @throw std::invalid_argument naming the parameter, its value and what
  /// is wrong.
  static TeamAuthOptions fromParams(ParamReader& params);
  /// The rules across the key parameters (require_auth and make_team_key need a key file), then
  /// the key read from the file (team_key). @throw std::invalid_argument as fromParams.
  void check(ParamReader& params);
  /// Whether a message with tag `mac` (`valid`: it verified) passes: no key, or a valid tag, or
  /// (require_auth false) no tag at all.
  bool accepts(bool has_tag, bool valid) const {
    return !team_key || valid || (!has_tag && !require_auth);
  }
  /// Logs at start-up what `who` (e.g. "world", "policy 2") authenticates: a ROS_WARN when it
  /// runs without a key or with require_auth false.
  void logStartup(const std::string& who, const std::string& what) const;
};

/// The rows of the key parameters (~team_key_file, ~make_team_key, ~require_auth) in a node's
/// table, filling the members of the same names of `auth` (a TeamAuthOptions, or the node's options
/// themselves when they have those members: FCMNET_PARAM_SELF). The one declaration of these
/// parameters for every node that has them.
template <class O, class G>
void teamAuthParamRows(ParamTable<O>& t, ParamField<G> auth) {
  t.string("team_key_file", nestedField(auth, FCMNET_PARAM_FIELD(team_key_file)),
           "the team key file (docs/security.md); \"\": an unauthenticated team");
  t.boolean("make_team_key", nestedField(auth, FCMNET_PARAM_FIELD(make_team_key)),
            "make the key file (mode 0600) when it does not exist");
  t.boolean(
      "require_auth", nestedField(auth, FCMNET_PARAM_FIELD(require_auth)),
      [g = auth.get](const O& o) { return !g(o).team_key_file.empty(); },
      "true with ~team_key_file, else false",
      "with a key: refuse untagged messages; false also accepts them (a wrong tag never)");
}

/// Tags (mac) and checks of the world's and the robots' messages under `key`, in the run each
/// names (its run_nonce) of team `team_namespace` (team_auth.h's encodings, version 2). Whether
/// that run is the receiver's is a separate check.
void tagObservation(const TeamKey& key, fcmnet::Observation& msg,
                    const std::string& team_namespace = "/");
bool verifyObservation(const TeamKey& key, const fcmnet::Observation& msg,
                       const std::string& team_namespace = "/");
void tagCriticState(const TeamKey& key, fcmnet::CriticState& msg,
                    const std::string& team_namespace = "/");
bool verifyCriticState(const TeamKey& key, const fcmnet::CriticState& msg,
                       const std::string& team_namespace = "/");
void tagAction(const TeamKey& key, fcmnet::Action& msg, const std::string& team_namespace = "/");
bool verifyAction(const TeamKey& key, const fcmnet::Action& msg,
                  const std::string& team_namespace = "/");
/// The chain protocol's tag (tagChainMessage) written into a ROS channel message: for team_node,
/// whose robots leave the tag to the moment roscpp serializes the message (own_messages.h).
void tagChannelMessage(const TeamKey& key, fcmnet::ChannelMessage& msg,
                       const std::string& team_namespace = "/");
/// The run announcement's tag (run_follow.h) written into `msg`, and its fields for RunFollower
/// (a namespace or tag longer than any valid one is cut short, never tagged whole).
void tagRunAnnouncement(const TeamKey& key, fcmnet::RunAnnouncement& msg);
AnnouncedRun runAnnouncementFrom(const fcmnet::RunAnnouncement& msg);

/// Whether an incoming observation / critic state / action passes `auth` (verifies the tag only
/// when there is a key and a tag). `own`: the message is one this process published itself
/// (own_messages.h: team_node's intra-process link), which passes without a check.
bool authenticObservation(const TeamAuthOptions& auth, const fcmnet::Observation& msg,
                          bool own = false);
bool authenticCriticState(const TeamAuthOptions& auth, const fcmnet::CriticState& msg);

/// Whether an action's sizes are an action's: logits empty (a scripted robot) or one per action
/// (`num_actions`: sim::kNumActions in the path-finding arena, the task's in a SMAC world).
/// Checked before a tag is computed over them.
bool actionSized(const fcmnet::Action& msg, int num_actions = sim::kNumActions);
/// Whether an action passes `auth` (as authenticObservation; `own`: one this process published
/// itself, own_messages.h, authentic without a check). An action that is not actionSized() does
/// not (its tag is not computed).
bool authenticAction(const TeamAuthOptions& auth, const fcmnet::Action& msg, bool own = false,
                     int num_actions = sim::kNumActions);
/// An action's fields for the world's acceptance rule (fcmnet/sim/world_stepper.h), its sizes
/// judged for a task of `num_actions` actions.
sim::ActionOffer actionOffer(const fcmnet::Action& msg, int num_actions = sim::kNumActions);

/// The world's acceptance rule (sim::checkAction) for a message on robot_<robot>/action while it
/// waits for step (wait_episode, wait_step), in this order: malformed (another robot's index, an
/// action outside 0..4, not actionSized(): checked before the tag), unauthenticated
/// (authenticAction), for another step (late, early or a replay of an old step), a repeat (this
/// robot's action for the step is already in: the first one counts). `own`: an action this
/// process published itself (own_messages.h), authentic without a check; the other rules apply
/// as to any action.
using ActionVerdict = sim::ActionVerdict;
/// `run_nonce`: the world's run (sim::checkAction; 0: none checked).
ActionVerdict checkWorldAction(const fcmnet::Action& msg, int robot, uint64_t wait_episode,
                               uint32_t wait_step, bool have_action, const TeamAuthOptions& auth,
                               bool own = false, uint64_t run_nonce = 0);

}  // namespace fcmnet::bridge
