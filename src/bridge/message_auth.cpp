#include "fcmnet/bridge/message_auth.h"

#include <ros/console.h>

#include <algorithm>

#include "fcmnet/bridge/bounded_messages.h"
#include "fcmnet/bridge/conversions.h"

namespace fcmnet::bridge {

const ParamTable<TeamAuthOptions>& TeamAuthOptions::paramTable() {
  static const ParamTable<TeamAuthOptions> table = [] {
    ParamTable<TeamAuthOptions> t;
    teamAuthParamRows(t, FCMNET_PARAM_SELF);
    return t;
  }();
  return table;
}

TeamAuthOptions TeamAuthOptions::fromParams(ParamReader& p) {
  TeamAuthOptions o;
  paramTable().read(p, o);
  o.check(p);
  return o;
}

void TeamAuthOptions::check(ParamReader& p) {
  if (require_auth && team_key_file.empty())
    p.fail("require_auth", "true",
           "authentication needs the team key: set ~team_key_file (or require_auth false for an "
           "unauthenticated team)");
  if (make_team_key && team_key_file.empty())
    p.fail("make_team_key", "true", "a key file to make needs its path: set ~team_key_file");
  if (!team_key_file.empty()) {
    try {
      team_key = std::make_shared<const TeamKey>(make_team_key ? loadOrMakeTeamKey(team_key_file)
                                                               : loadTeamKey(team_key_file));
    } catch (const TeamAuthError& e) {
      p.fail("team_key_file", "'" + team_key_file + "'", e.what());
    }
  }
}

void TeamAuthOptions::logStartup(const std::string& who, const std::string& what) const {
  if (!team_key)
    ROS_WARN(
        "%s: NO TEAM KEY (~team_key_file): %s not authenticated; any node on the ROS graph can "
        "forge them (docs/security.md)",
        who.c_str(), what.c_str());
  else if (!require_auth)
    ROS_WARN("%s: ~require_auth false: untagged %s are accepted (docs/security.md)", who.c_str(),
             what.c_str());
  else
    ROS_INFO("%s: %s authenticated (team key %s)", who.c_str(), what.c_str(),
             team_key_file.c_str());
}

namespace {
std::vector<uint8_t> encodeStateLike(const fcmnet::CriticState& m, bool, const std::string& ns) {
  return encodeCriticState(m.run_nonce, ns, m.episode, m.step, m.robot, m.robots, m.data.data(),
                           m.data.size());
}
std::vector<uint8_t> encodeStateLike(const fcmnet::Observation& m, bool, const std::string& ns) {
  return encodeObservation(m.run_nonce, ns, m.episode, m.step, m.robot, m.robots, m.data.data(),
                           m.data.size(), m.avail_actions.data(), m.avail_actions.size());
}
std::vector<uint8_t> encode(const fcmnet::Action& a, const std::string& ns) {
  return encodeAction(a.run_nonce, ns, a.episode, a.step, a.robot, a.action, a.logits.data(),
                      a.logits.size(), a.weights_version);
}
template <class Msg>
void setTag(const AuthTag& t, Msg& m) {
  m.mac.assign(t.begin(), t.end());
}
}  // namespace

void tagObservation(const TeamKey& key, fcmnet::Observation& msg, const std::string& ns) {
  setTag(authTag(key, encodeStateLike(msg, false, ns)), msg);
}
bool verifyObservation(const TeamKey& key, const fcmnet::Observation& msg, const std::string& ns) {
  if (msg.data.size() > kMaxReceivedPayload) return false;  // size before cost
  return authVerify(key, encodeStateLike(msg, false, ns), msg.mac.data(), msg.mac.size());
}
void tagCriticState(const TeamKey& key, fcmnet::CriticState& msg, const std::string& ns) {
  setTag(authTag(key, encodeStateLike(msg, true, ns)), msg);
}
bool verifyCriticState(const TeamKey& key, const fcmnet::CriticState& msg, const std::string& ns) {
  if (msg.data.size() > kMaxReceivedPayload) return false;  // size before cost
  return authVerify(key, encodeStateLike(msg, true, ns), msg.mac.data(), msg.mac.size());
}
void tagAction(const TeamKey& key, fcmnet::Action& msg, const std::string& ns) {
  setTag(authTag(key, encode(msg, ns)), msg);
}
bool verifyAction(const TeamKey& key, const fcmnet::Action& msg, const std::string& ns) {
  // Size before cost (the world checks the task's count first: actionSized).
  if (msg.logits.size() > kBoundedLogits) return false;
  return authVerify(key, encode(msg, ns), msg.mac.data(), msg.mac.size());
}

void tagChannelMessage(const TeamKey& key, fcmnet::ChannelMessage& msg, const std::string& ns) {
  ChainMessage m = chainFromChannelMessage(msg, "");
  tagChainMessage(key, m, ns);
  msg.mac = std::move(m.mac);
}

void tagRunAnnouncement(const TeamKey& key, fcmnet::RunAnnouncement& msg) {
  const AuthTag t = runAnnouncementTag(key, runAnnouncementFrom(msg));
  msg.mac.assign(t.begin(), t.end());
}

AnnouncedRun runAnnouncementFrom(const fcmnet::RunAnnouncement& msg) {
  AnnouncedRun a;
  a.run_nonce = msg.run_nonce;
  a.started_ns = msg.started_ns;
  // Size before cost: a namespace longer than any team's is compared, never tagged.
  a.team_namespace = msg.team_namespace.substr(0, kMaxTeamNamespaceBytes + 1);
  a.mac.assign(msg.mac.begin(), msg.mac.begin() + std::min<size_t>(msg.mac.size(), 64));
  return a;
}

bool authenticObservation(const TeamAuthOptions& auth, const fcmnet::Observation& msg, bool own) {
  if (own) return true;
  const bool tagged = !msg.mac.empty();
  return auth.accepts(tagged, auth.team_key && tagged &&
                                  verifyObservation(*auth.team_key, msg, auth.team_namespace));
}
bool authenticCriticState(const TeamAuthOptions& auth, const fcmnet::CriticState& msg) {
  const bool tagged = !msg.mac.empty();
  return auth.accepts(tagged, auth.team_key && tagged &&
                                  verifyCriticState(*auth.team_key, msg, auth.team_namespace));
}

bool actionSized(const fcmnet::Action& a, int num_actions) {
  return a.logits.empty() || a.logits.size() == static_cast<size_t>(num_actions);
}

bool authenticAction(const TeamAuthOptions& auth, const fcmnet::Action& a, bool own,
                     int num_actions) {
  if (own) return true;
  // Size before cost: no tag is computed over logits that no robot sends (an 80 MB action).
  if (!actionSized(a, num_actions)) return false;
  const bool tagged = !a.mac.empty();
  return auth.accepts(
      tagged, auth.team_key && tagged && verifyAction(*auth.team_key, a, auth.team_namespace));
}

sim::ActionOffer actionOffer(const fcmnet::Action& a, int num_actions) {
  sim::ActionOffer o;
  o.robot = a.robot;
  o.action = a.action;
  o.episode = a.episode;
  o.step = a.step;
  o.sized = actionSized(a, num_actions);
  o.run_nonce = a.run_nonce;
  o.carries_run = !a.mac.empty();
  return o;
}

ActionVerdict checkWorldAction(const fcmnet::Action& a, int robot, uint64_t wait_episode,
                               uint32_t wait_step, bool have_action, const TeamAuthOptions& auth,
                               bool own, uint64_t run_nonce) {
  sim::ActionOffer offer = actionOffer(a);
  offer.carries_run = offer.carries_run || own;
  return sim::checkAction(
      robot, offer, true, wait_episode, wait_step, have_action,
      [&] { return authenticAction(auth, a, own); }, run_nonce);
}

}  // namespace fcmnet::bridge
