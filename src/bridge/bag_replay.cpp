#include "fcmnet/bridge/bag_replay.h"

#include <rosbag/bag.h>
#include <rosbag/view.h>

#include <cmath>
#include <map>

#include "fcmnet/ChannelMessage.h"
#include "fcmnet/Observation.h"
#include "fcmnet/PolicyStep.h"
#include "fcmnet/bridge/conversions.h"

namespace fcmnet::bridge {

namespace {
/// If `topic` is `[/]<prefix>robot_<robot>/<suffix>`, sets `prefix` ("/" or "/ns/") and returns
/// true.
bool matchTopic(const std::string& topic, int robot, const std::string& suffix,
                std::string& prefix) {
  const std::string tail = "robot_" + std::to_string(robot) + "/" + suffix;
  if (topic.size() < tail.size() || topic.compare(topic.size() - tail.size(), tail.size(), tail))
    return false;
  std::string before = topic.substr(0, topic.size() - tail.size());
  if (!before.empty() && before.back() != '/') return false;  // e.g. xrobot_1/observation
  if (before.empty() || before[0] != '/') before = "/" + before;
  prefix = before;
  return true;
}
}  // namespace

std::vector<std::string> recordedPeerCallerIds(const std::string& team_prefix,
                                               const std::string& report_caller_id,
                                               const std::string& observation_caller_id,
                                               const PolicyNodeOptions& options, bool* in_process) {
  const bool one = options.peers_in_process ||
                   (!report_caller_id.empty() && report_caller_id == observation_caller_id);
  if (in_process) *in_process = one;
  std::vector<std::string> ids;
  for (int j = 0; j < options.robots; ++j)
    ids.push_back(peerCallerId(team_prefix, j, options.peer_node_name, one, report_caller_id));
  return ids;
}

bool acceptedInboxMessage(const fcmnet::ChannelMessage& msg, const std::string& caller_id,
                          const PolicyNodeOptions& options, const ActorModel& model, int robot,
                          const std::vector<std::string>& peer_caller_ids) {
  // With the team's key (~team_key_file) the tags are checked as the node checked them; without
  // it they are not (a replay needs no secret; see docs/security.md).
  return checkChainMessage(chainFromChannelMessage(msg, caller_id), model, options.seed, robot,
                           peer_caller_ids, options.team_key.get(), options.require_auth)
      .accepted();
}

ReplayReport replayBag(const std::string& bag_path, const PolicyNodeOptions& options, int robot) {
  const ActorModel model = loadActorModel(options);
  RobotStep step(model, robot);
  const int channels = model.spec().numChannels();

  struct Step {
    fcmnet::Observation::ConstPtr obs;
    fcmnet::PolicyStep::ConstPtr report;
    std::map<int, fcmnet::ChannelMessage::ConstPtr> inbox;  // channel -> message
  };
  std::map<std::pair<uint64_t, uint32_t>, Step> steps;
  // Inbox messages with their publishers, checked once the team's caller ids are known.
  std::vector<std::pair<fcmnet::ChannelMessage::ConstPtr, std::string>> inbox;
  std::string team_prefix, report_caller, obs_caller;
  bool have_report_caller = false, have_obs_caller = false;

  rosbag::Bag bag;
  bag.open(bag_path, rosbag::bagmode::Read);
  rosbag::View view(bag);
  for (const rosbag::MessageInstance& m : view) {
    const std::string& topic = m.getTopic();
    std::string prefix;
    const bool is_obs = matchTopic(topic, robot, "observation", prefix);
    const bool is_step = !is_obs && matchTopic(topic, robot, "fcmnet/step", prefix);
    const bool is_inbox = !is_obs && !is_step && matchTopic(topic, robot, "fcmnet/inbox", prefix);
    if (!is_obs && !is_step && !is_inbox) continue;
    if (team_prefix.empty()) team_prefix = prefix;  // the first one names the team
    if (prefix != team_prefix) continue;
    if (is_obs) {
      if (auto o = m.instantiate<fcmnet::Observation>()) {
        steps[{o->episode, o->step}].obs = o;
        if (!have_obs_caller) obs_caller = m.getCallerId();
        have_obs_caller = true;
      }
    } else if (is_step) {
      if (auto s = m.instantiate<fcmnet::PolicyStep>()) {
        steps[{s->episode, s->step}].report = s;
        if (!have_report_caller) report_caller = m.getCallerId();
        have_report_caller = true;
      }
    } else if (auto c = m.instantiate<fcmnet::ChannelMessage>()) {
      inbox.emplace_back(c, m.getCallerId());
    }
  }
  bag.close();
  if (team_prefix.empty()) team_prefix = "/";
  bool in_process = false;
  const std::vector<std::string> peers =
      recordedPeerCallerIds(team_prefix, report_caller, obs_caller, options, &in_process);
  for (const auto& [c, caller] : inbox) {
    // Only what the node accepted: well-formed, from its chain slot, from the peer node it claims
    // to be.
    if (!acceptedInboxMessage(*c, caller, options, model, robot, peers)) continue;
    steps[{c->episode, c->step}].inbox.emplace(c->channel, c);  // the first one counts
  }

  ReplayReport rep;
  rep.robot = robot;
  rep.team_prefix = team_prefix;
  rep.peers_in_process = in_process;
  // Memory is known only from an episode's step 0 on, and only while no step is missing.
  bool known = false;
  std::pair<uint64_t, uint32_t> prev{0, 0};
  for (const auto& [id, s] : steps) {
    if (id.second == 0) {
      known = true;
      step.resetMemory();
    } else if (known && !(id.first == prev.first && id.second == prev.second + 1)) {
      known = false;
    }
    prev = id;
    if (!known || !s.obs || !s.report || static_cast<int>(s.report->status.size()) != channels) {
      ++rep.incomplete;
      known = false;
      continue;
    }
    step.begin(s.obs->data.data(), StepKey{options.seed, id.first, id.second},
               model.config().stochasticBits());
    bool ok = true;
    for (int k = 0; k < channels && ok; ++k) {
      if (s.report->status[k] == fcmnet::PolicyStep::RECEIVED) {
        auto it = s.inbox.find(k);
        if (it == s.inbox.end()) {
          ok = false;
          break;
        }
        const WireMessage w = wireFromChannelMessage(*it->second);
        step.runChannel(k, &w);
      } else {
        step.runChannel(k, nullptr);
      }
    }
    if (!ok) {
      // The step cannot be reproduced; the memory after it is unknown, so the rest of the
      // episode is skipped too.
      ++rep.incomplete;
      known = false;
      continue;
    }
    const RobotStep::Result r = step.finish(true);
    ++rep.steps;
    if (r.action != s.report->action) ++rep.action_mismatches;
    for (size_t a = 0; a < r.logits.size() && a < s.report->logits.size(); ++a)
      rep.max_abs_logit_error =
          std::max(rep.max_abs_logit_error, std::fabs(double(r.logits[a]) - s.report->logits[a]));
  }
  return rep;
}

}  // namespace fcmnet::bridge
