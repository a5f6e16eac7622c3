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

bool acceptedInboxMessage(const fcmnet::ChannelMessage& msg, const std::string& caller_id,
                          const PolicyNodeOptions& options, const ModelConfig& config, int robot) {
  return msg.sender < config.num_agents &&
         caller_id == "/robot_" + std::to_string(msg.sender) + "/" + options.peer_node_name &&
         validateChannelMessage(msg, config.num_agents, config.hidden, config.bits, robot).empty();
}

ReplayReport replayBag(const std::string& bag_path, const PolicyNodeOptions& options, int robot) {
  const ActorModel model = loadActorModel(options);
  RobotStep step(model, robot);
  const int channels = model.spec().numChannels();
  const std::string ns = "robot_" + std::to_string(robot);

  struct Step {
    fcmnet::Observation::ConstPtr obs;
    fcmnet::PolicyStep::ConstPtr report;
    std::map<int, fcmnet::ChannelMessage::ConstPtr> inbox;  // channel -> message
  };
  std::map<std::pair<uint64_t, uint32_t>, Step> steps;

  rosbag::Bag bag;
  bag.open(bag_path, rosbag::bagmode::Read);
  rosbag::View view(bag);
  for (const rosbag::MessageInstance& m : view) {
    std::string topic = m.getTopic();
    if (!topic.empty() && topic[0] == '/') topic = topic.substr(1);
    if (topic == ns + "/observation") {
      if (auto o = m.instantiate<fcmnet::Observation>()) steps[{o->episode, o->step}].obs = o;
    } else if (topic == ns + "/fcmnet/step") {
      if (auto s = m.instantiate<fcmnet::PolicyStep>()) steps[{s->episode, s->step}].report = s;
    } else if (topic == ns + "/fcmnet/inbox") {
      auto c = m.instantiate<fcmnet::ChannelMessage>();
      // Only what the node accepted: well-formed, from the peer node it claims to be.
      if (!c || !acceptedInboxMessage(*c, m.getCallerId(), options, model.config(), robot))
        continue;
      steps[{c->episode, c->step}].inbox.emplace(c->channel, c);  // the first one counts
    }
  }
  bag.close();

  ReplayReport rep;
  rep.robot = robot;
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
