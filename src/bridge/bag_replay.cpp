#include "fcmnet/bridge/bag_replay.h"

#include <rosbag/bag.h>
#include <rosbag/view.h>

#include <cmath>
#include <cstdlib>
#include <map>
#include <memory>
#include <optional>
#include <ostream>
#include <sstream>
#include <stdexcept>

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

namespace {
/// A recorded step of one robot: its observation, its report and, in bag order, the inbox
/// messages for it with their publishers.
struct RecordedStep {
  fcmnet::Observation::ConstPtr obs;
  fcmnet::PolicyStep::ConstPtr report;
  std::vector<std::pair<fcmnet::ChannelMessage::ConstPtr, std::string>> inbox;
};

/// Replays one recorded step through `protocol` as the robot's node ran it: the observation, then
/// the inbox messages of the channels the report says were received (the protocol accepts or
/// drops each by the node's rule; the first accepted one of a channel is used), then the deadline
/// of every other input. Returns the step the protocol finished, or none when a received input is
/// not among the accepted messages (the step cannot be reproduced).
std::optional<ChainProtocol::FinishedStep> replayStep(ChainProtocol& protocol, uint64_t episode,
                                                      uint32_t step, const RecordedStep& s) {
  ChainProtocol::Decisions d;
  const auto t_obs = ChainProtocol::TimePoint{};  // the replay's clock: every step at its start
  protocol.observe(episode, step, s.obs->data.data(), t_obs, d,
                   s.obs->avail_actions.empty() ? nullptr : s.obs->avail_actions.data());
  for (const auto& [c, caller] : s.inbox)
    if (c->channel < s.report->status.size() &&
        s.report->status[c->channel] == fcmnet::PolicyStep::RECEIVED)
      protocol.receive(chainFromChannelMessage(*c, caller), d);
  std::vector<bool> received(s.report->status.size(), false);
  for (const ChainProtocol::ChannelRun& r : d.runs)
    if (r.status == ChainProtocol::kReceived) received[static_cast<size_t>(r.channel)] = true;
  bool complete = true;
  for (size_t k = 0; k < received.size(); ++k)
    complete = complete && (received[k] || s.report->status[k] != fcmnet::PolicyStep::RECEIVED);
  // The inputs it did not receive were lost at their deadlines (or injected, or it was first).
  protocol.expire(ChainProtocol::TimePoint::max(), d);
  if (!complete) return std::nullopt;
  for (ChainProtocol::FinishedStep& f : d.finished)
    if (f.episode == episode && f.step == step && f.publish_action) return std::move(f);
  return std::nullopt;
}
}  // namespace

ReplayReport replayBag(const std::string& bag_path, const PolicyNodeOptions& options, int robot) {
  std::map<std::pair<uint64_t, uint32_t>, RecordedStep> steps;
  // Inbox messages with their publishers, sorted into their steps once all are read.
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
  for (auto& [c, caller] : inbox) {
    auto it = steps.find({c->episode, c->step});
    if (it != steps.end()) it->second.inbox.emplace_back(c, std::move(caller));
  }

  // The robot's chain protocol as its node ran it: its options, its peers' recorded caller ids.
  PolicyNodeOptions robot_options = options;
  robot_options.index = robot;
  ChainProtocolOptions protocol_options = policyProtocolOptions(
      team_prefix + "robot_" + std::to_string(robot), report_caller, robot_options);
  protocol_options.peer_caller_ids = peers;
  // A bag holds one recorded run: each tag is checked in the run it names (docs/security.md).
  protocol_options.check_run = false;
  ChainProtocol protocol(protocol_options);
  protocol.installModel(std::make_unique<ActorModel>(loadActorModel(options)), 0);
  const int channels = protocol.channels();

  ReplayReport rep;
  rep.robot = robot;
  rep.team_prefix = team_prefix;
  rep.peers_in_process = in_process;
  // Memory is known only from an episode's step 0 on (where the protocol resets it), and only
  // while no step is missing.
  bool known = false;
  std::pair<uint64_t, uint32_t> prev{0, 0};
  for (const auto& [id, s] : steps) {
    if (id.second == 0)
      known = true;
    else if (known && !(id.first == prev.first && id.second == prev.second + 1))
      known = false;
    prev = id;
    if (!known || !s.obs || !s.report || static_cast<int>(s.report->status.size()) != channels) {
      ++rep.incomplete;
      known = false;
      continue;
    }
    const std::optional<ChainProtocol::FinishedStep> f =
        replayStep(protocol, id.first, id.second, s);
    if (!f) {
      // The step cannot be reproduced; the memory after it is unknown, so the rest of the
      // episode is skipped too.
      ++rep.incomplete;
      known = false;
      continue;
    }
    ++rep.steps;
    if (f->action != s.report->action) ++rep.action_mismatches;
    for (size_t a = 0; a < f->logits.size() && a < s.report->logits.size(); ++a)
      rep.max_abs_logit_error =
          std::max(rep.max_abs_logit_error, std::fabs(double(f->logits[a]) - s.report->logits[a]));
  }
  return rep;
}

std::string replayReportJson(const ReplayReport& r) {
  std::ostringstream os;
  os << "{\"robot\": " << r.robot << ", \"steps\": " << r.steps
     << ", \"incomplete\": " << r.incomplete << ", \"action_mismatches\": " << r.action_mismatches
     << ", \"max_abs_logit_error\": " << r.max_abs_logit_error << ", \"team_prefix\": \""
     << r.team_prefix << "\", \"peers_in_process\": " << (r.peers_in_process ? "true" : "false")
     << "}";
  return os.str();
}

namespace {
XmlRpc::XmlRpcValue parseValue(const std::string& s) {
  if (s == "true" || s == "false") return XmlRpc::XmlRpcValue(s == "true");
  char* end = nullptr;
  const long i = std::strtol(s.c_str(), &end, 10);
  if (!s.empty() && *end == '\0') return XmlRpc::XmlRpcValue(static_cast<int>(i));
  const double d = std::strtod(s.c_str(), &end);
  if (!s.empty() && *end == '\0') return XmlRpc::XmlRpcValue(d);
  return XmlRpc::XmlRpcValue(s);
}
}  // namespace

ReplayBagCommand parseReplayBagCommand(const std::vector<std::string>& args) {
  if (args.empty()) throw std::invalid_argument("usage: replay_bag_node BAG [key:=value ...]");
  ReplayBagCommand cmd;
  cmd.bag = args[0];
  XmlRpc::XmlRpcValue params;
  params["index"] = 0;  // unused: every robot is replayed in turn
  std::string robot;
  for (size_t a = 1; a < args.size(); ++a) {
    const std::string& kv = args[a];
    const auto sep = kv.find(":=");
    if (sep == std::string::npos)
      throw std::invalid_argument("argument '" + kv + "' is not key:=value");
    const std::string key = kv.substr(0, sep), value = kv.substr(sep + 2);
    if (key == "robot")
      robot = value;
    else
      params[key] = parseValue(value);
  }
  ParamReader reader(params, "replay_bag");
  cmd.options = PolicyNodeOptions::fromParams(reader);
  if (!robot.empty()) {
    char* end = nullptr;
    const long r = std::strtol(robot.c_str(), &end, 10);
    if (*end != '\0' || r < 0 || r >= cmd.options.robots)
      throw std::invalid_argument("robot:=" + robot + " is not a robot of the team (0.." +
                                  std::to_string(cmd.options.robots - 1) +
                                  "; leave it out to replay every robot)");
    cmd.robot = static_cast<int>(r);
  }
  return cmd;
}

int runReplayBag(const ReplayBagCommand& cmd, std::ostream& out) {
  int failures = 0;
  for (int i = 0; i < cmd.options.robots; ++i) {
    if (cmd.robot >= 0 && i != cmd.robot) continue;
    const ReplayReport r = replayBag(cmd.bag, cmd.options, i);
    out << replayReportJson(r) << std::endl;
    failures += r.action_mismatches + (r.steps == 0 ? 1 : 0);
  }
  return failures == 0 ? 0 : 3;
}

}  // namespace fcmnet::bridge
