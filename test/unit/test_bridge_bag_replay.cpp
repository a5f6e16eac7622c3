// Bag replay (fcmnet::bridge::replayBag) without a master or a clock: bags written with the rosbag
// C++ API holding the messages exactly as a team publishes them (the robots' chain protocols with
// the policy node's options and conversions, each message under the caller id rosbag would record:
// the one team_node process, or one node per robot, under a namespace), replayed in full.
#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <deque>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "fcmnet/Action.h"
#include "fcmnet/ChannelMessage.h"
#include "fcmnet/Observation.h"
#include "fcmnet/PolicyStep.h"
#include "fcmnet/bridge/bag_replay.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/policy_node.h"
#include "test_util.h"

namespace fcmnet::bridge {
namespace {

/// How the recorded team was run.
struct Layout {
  std::string ns;               ///< the team's namespace prefix, "/" or "/team/"
  bool one_process = true;      ///< team_node (the world's node runs every robot) or a node each
  std::string world = "world";  ///< the world's node name in the namespace
  /// Record the inbox messages as published by this node instead (a forged recording).
  std::string inbox_caller_override;
};

std::string worldName(const Layout& l) {
  return l.ns + l.world;
}
std::string robotNode(const Layout& l, int i) {
  return l.one_process ? worldName(l) : l.ns + "robot_" + std::to_string(i) + "/policy";
}

template <typename M>
boost::shared_ptr<ros::M_string> connectionHeader(const std::string& topic,
                                                  const std::string& caller_id) {
  auto h = boost::make_shared<ros::M_string>();
  (*h)["topic"] = topic;
  (*h)["type"] = ros::message_traits::DataType<M>::value();
  (*h)["md5sum"] = ros::message_traits::MD5Sum<M>::value();
  (*h)["message_definition"] = ros::message_traits::Definition<M>::value();
  (*h)["callerid"] = caller_id;
  (*h)["latching"] = "0";
  return h;
}

PolicyNodeOptions teamOptions(int robots, int index) {
  PolicyNodeOptions o;
  o.robots = robots;
  o.index = index;
  o.init_seed = 11;
  o.order = MessageOrder::kRandom;
  o.loss_prob = 0.2;
  o.seed = 5;
  o.message_deadline_s = 0.02;
  return o;
}

/// Runs a team of `n` for `episodes` x `steps` through the robots' chain protocols as `layout`'s
/// nodes would and records it into `path`. In step 3 of every episode the messages into robot 1
/// are held back until it has given up on them at their deadlines (they are recorded late, as
/// rosbag would record them). Returns the number of step reports per robot.
int recordTeam(const std::string& path, const Layout& layout, int n, int episodes, int steps,
               bool greedy = true) {
  const ActorModel model = loadActorModel(teamOptions(n, 0));
  std::vector<std::unique_ptr<ChainProtocol>> robots;
  for (int i = 0; i < n; ++i) {
    PolicyNodeOptions o = teamOptions(n, i);
    o.peers_in_process = layout.one_process;  // as team_node sets it
    o.greedy = greedy;
    robots.push_back(std::make_unique<ChainProtocol>(
        policyProtocolOptions(layout.ns + "robot_" + std::to_string(i), robotNode(layout, i), o)));
    robots.back()->installModel(std::make_unique<ActorModel>(model.config(), model.params()), 0);
  }
  rosbag::Bag bag;
  bag.open(path, rosbag::bagmode::Write);
  double clock = 1000.0;
  auto stamp = [&] { return ros::Time(clock += 1e-4); };
  std::deque<fcmnet::ChannelMessage::ConstPtr> wire;  // published, not yet handled
  std::vector<fcmnet::ChannelMessage::ConstPtr> late;
  bool late_phase = false;
  int reports = 0;
  auto carryOut = [&](int i, ChainProtocol::Decisions& d) {
    const std::string robot = layout.ns + "robot_" + std::to_string(i);
    for (ChainMessage& c : d.sends) {
      auto m = boost::make_shared<fcmnet::ChannelMessage>();
      fillChannelMessage(std::move(c), stamp(), *m);
      wire.push_back(m);
    }
    for (const ChainProtocol::FinishedStep& f : d.finished) {
      fcmnet::PolicyStep s;
      fillPolicyStep(f, i, stamp(), 1e-4, s);
      const std::string topic = robot + "/fcmnet/step";
      bag.write(topic, stamp(), s,
                connectionHeader<fcmnet::PolicyStep>(topic, robotNode(layout, i)));
      if (i == 0) ++reports;
    }
    d.clear();
  };
  auto record = [&](const fcmnet::ChannelMessage::ConstPtr& m) {
    const std::string topic = layout.ns + "robot_" + std::to_string(m->receiver) + "/fcmnet/inbox";
    const std::string caller = layout.inbox_caller_override.empty() ? robotNode(layout, m->sender)
                                                                    : layout.inbox_caller_override;
    bag.write(topic, stamp(), m, connectionHeader<fcmnet::ChannelMessage>(topic, caller));
  };
  auto deliver = [&](const fcmnet::ChannelMessage::ConstPtr& m) {
    record(m);
    ChainProtocol::Decisions d;
    robots[m->receiver]->receive(chainFromChannelMessage(*m, robotNode(layout, m->sender)), d);
    carryOut(m->receiver, d);
  };
  for (int e = 0; e < episodes; ++e)
    for (int t = 0; t < steps; ++t) {
      const auto now =
          ChainProtocol::TimePoint{} + std::chrono::milliseconds(100 * (e * steps + t));
      for (int i = 0; i < n; ++i) {
        fcmnet::Observation o;
        o.header.stamp = stamp();
        o.episode = static_cast<uint64_t>(7 + e);
        o.step = static_cast<uint32_t>(t);
        o.robot = static_cast<uint16_t>(i);
        o.robots = static_cast<uint16_t>(n);
        o.data.resize(static_cast<size_t>(model.config().obsDim()));
        for (size_t k = 0; k < o.data.size(); ++k)
          o.data[k] = static_cast<float>(std::sin(0.7 * k + 1.3 * i + 0.1 * t + e));
        EXPECT_EQ(validateObservation(o, n, i), "");
        const std::string topic = layout.ns + "robot_" + std::to_string(i) + "/observation";
        bag.write(topic, stamp(), o,
                  connectionHeader<fcmnet::Observation>(topic, worldName(layout)));
        ChainProtocol::Decisions d;
        robots[i]->observe(o.episode, o.step, o.data.data(), now, d);
        carryOut(i, d);
      }
      // The hops, as they are handled; at step 3 robot 1's inputs are late.
      auto pump = [&] {
        while (!wire.empty()) {
          auto m = wire.front();
          wire.pop_front();
          if (t == 3 && m->receiver == 1 && late_phase)
            late.push_back(m);
          else
            deliver(m);
        }
      };
      late_phase = true;
      pump();
      late_phase = false;
      // The deadline threads, at each chain position's deadline in turn.
      for (int p = 1; p < n; ++p) {
        for (int i = 0; i < n; ++i) {
          ChainProtocol::Decisions d;
          robots[i]->expire(now + std::chrono::milliseconds(20 * p), d);
          carryOut(i, d);
        }
        pump();
      }
      for (const auto& m : late) deliver(m);  // after their deadlines: stale, but in the bag
      late.clear();
      for (int i = 0; i < n; ++i) EXPECT_FALSE(robots[i]->active()) << "robot " << i;
    }
  bag.close();
  return reports;
}

std::string tempBag(const std::string& name) {
  return fcmnet::test::tempPath(name + ".bag");
}

void expectCompleteReplay(const Layout& layout, const std::string& name) {
  const int n = 4, episodes = 2, steps = 6;
  const std::string path = tempBag(name);
  const int reports = recordTeam(path, layout, n, episodes, steps);
  ASSERT_EQ(reports, episodes * steps);
  for (int i = 0; i < n; ++i) {
    const ReplayReport r = replayBag(path, teamOptions(n, 0), i);
    EXPECT_EQ(r.steps, episodes * steps) << name << ", robot " << i;
    EXPECT_EQ(r.incomplete, 0) << name << ", robot " << i;
    EXPECT_EQ(r.action_mismatches, 0) << name << ", robot " << i;
    EXPECT_EQ(r.max_abs_logit_error, 0.0) << name << ", robot " << i;
    EXPECT_EQ(r.team_prefix, layout.ns);
    EXPECT_EQ(r.peers_in_process, layout.one_process);
  }
  std::remove(path.c_str());
}

TEST(BridgeBagReplay, TeamNodeUnderANamespaceReplaysComplete) {
  expectCompleteReplay({"/team/", true, "world", ""}, "team_ns");
}

TEST(BridgeBagReplay, TeamNodeAtTheRootReplaysComplete) {
  expectCompleteReplay({"/", true, "world", ""}, "team_root");
}

TEST(BridgeBagReplay, NodePerRobotUnderANamespaceReplaysComplete) {
  expectCompleteReplay({"/team/", false, "world", ""}, "nodes_ns");
}

TEST(BridgeBagReplay, TheRecordedStatusesIncludeLossesAndDeadlines) {
  // The runs above are not trivially complete: they hold injected losses, a deadline miss and
  // stale messages in the inboxes, which the replay must tell from the used ones.
  const std::string path = tempBag("statuses");
  recordTeam(path, {"/team/", true, "world", ""}, 4, 2, 6);
  rosbag::Bag bag;
  bag.open(path, rosbag::bagmode::Read);
  int injected = 0, deadline = 0, stale = 0;
  for (const rosbag::MessageInstance& m : rosbag::View(bag))
    if (auto s = m.instantiate<fcmnet::PolicyStep>()) {
      for (uint8_t st : s->status) {
        injected += st == fcmnet::PolicyStep::LOST_INJECTED;
        if (st == fcmnet::PolicyStep::LOST_DEADLINE) {
          ++deadline;
          EXPECT_EQ(s->robot, 1);  // only robot 1's inputs were late
          EXPECT_EQ(s->step, 3u);
        }
      }
      stale = std::max<int>(stale, static_cast<int>(s->dropped_stale));
    }
  bag.close();
  std::remove(path.c_str());
  EXPECT_GT(injected, 0);
  EXPECT_GT(deadline, 0);
  EXPECT_GT(stale, 0);
}

TEST(BridgeBagReplay, InboxMessagesFromTheWrongNodeAreNotUsed) {
  // The same team_node run with its inbox messages recorded as if published by another node:
  // the robots would have dropped them as spoofed, so no step replays.
  const std::string path = tempBag("forged");
  recordTeam(path, {"/team/", true, "world", "/team/intruder"}, 3, 1, 4);
  for (int i = 0; i < 3; ++i) {
    const ReplayReport r = replayBag(path, teamOptions(3, 0), i);
    EXPECT_EQ(r.steps, 0) << "robot " << i;
    EXPECT_EQ(r.incomplete, 4) << "robot " << i;
  }
  std::remove(path.c_str());
}

TEST(BridgeBagReplay, AcceptanceIsTheNodesRule) {
  // recordedPeerCallerIds: one process when the robot's reports and observations come from one
  // node (or the options say so), else a node per robot under the team's prefix.
  PolicyNodeOptions o = teamOptions(3, 0);
  bool one = false;
  EXPECT_EQ(recordedPeerCallerIds("/t/", "/t/world", "/t/world", o, &one),
            (std::vector<std::string>{"/t/world", "/t/world", "/t/world"}));
  EXPECT_TRUE(one);
  EXPECT_EQ(
      recordedPeerCallerIds("/t/", "/t/robot_0/policy", "/t/world", o, &one),
      (std::vector<std::string>{"/t/robot_0/policy", "/t/robot_1/policy", "/t/robot_2/policy"}));
  EXPECT_FALSE(one);
  EXPECT_EQ(recordedPeerCallerIds("/", "", "", o, &one)[2], "/robot_2/policy");  // no headers
  EXPECT_FALSE(one);
  o.peers_in_process = true;
  EXPECT_EQ(recordedPeerCallerIds("/", "/team_node", "/world", o, &one)[1], "/team_node");
  EXPECT_TRUE(one);
  // A message in the wrong chain slot is not accepted, whoever sent it (the node's check).
  const ActorModel model = loadActorModel(teamOptions(3, 0));
  const auto peers = recordedPeerCallerIds("/", "/world", "/world", teamOptions(3, 0));
  fcmnet::ChannelMessage m;
  m.episode = 1;
  m.step = 0;
  m.receiver = 2;
  m.h.assign(static_cast<size_t>(model.config().hidden), 0.f);
  m.c = m.h;
  int accepted = 0, well_formed = 0;
  for (int k = 0; k < 3; ++k)
    for (int s = 0; s < 2; ++s)
      for (int p = 1; p < 3; ++p) {
        m.channel = static_cast<uint8_t>(k);
        m.sender = static_cast<uint16_t>(s);
        m.position = static_cast<uint8_t>(p);
        well_formed += validateChannelMessage(m, 3, model.config().hidden, 0, 2).empty();
        accepted += acceptedInboxMessage(m, "/world", teamOptions(3, 0), model, 2, peers);
        EXPECT_FALSE(
            acceptedInboxMessage(m, "/robot_0/policy", teamOptions(3, 0), model, 2, peers));
      }
  EXPECT_EQ(well_formed, 12);
  // Robot 2 has one predecessor slot on each channel where it is not first (random order: where
  // it is first, none).
  EXPECT_LE(accepted, 3);
  EXPECT_GE(accepted, 2);
}

TEST(BridgeBagReplay, TheCommandLine) {
  const ReplayBagCommand c =
      parseReplayBagCommand({"run.bag", "robots:=3", "init_seed:=11", "greedy:=false", "robot:=2"});
  EXPECT_EQ(c.bag, "run.bag");
  EXPECT_EQ(c.options.robots, 3);
  EXPECT_EQ(c.options.init_seed, 11);
  EXPECT_FALSE(c.options.greedy);
  EXPECT_EQ(c.robot, 2);
  EXPECT_EQ(parseReplayBagCommand({"run.bag", "init_seed:=1"}).robot, -1);  // every robot
  auto error = [](const std::vector<std::string>& args) {
    try {
      parseReplayBagCommand(args);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(error({}).find("usage"), std::string::npos);
  EXPECT_NE(error({"run.bag", "robots=3"}).find("robots=3"), std::string::npos);
  EXPECT_NE(error({"run.bag", "init_seed:=1", "robots:=3", "robot:=3"}).find("robot:=3"),
            std::string::npos);
  EXPECT_NE(error({"run.bag", "init_seed:=1", "robot:=one"}).find("robot:=one"), std::string::npos);
  EXPECT_NE(error({"run.bag", "init_seed:=1", "robot:=-1"}).find("robot:=-1"), std::string::npos);
  EXPECT_NE(error({"run.bag", "init_seed:=1", "robotz:=1"}).find("robotz"), std::string::npos);
}

TEST(BridgeBagReplay, TheCommandPrintsALinePerRobotAndFailsOnAMismatch) {
  const std::string path = tempBag("command");
  recordTeam(path, {"/", false, "world", ""}, 3, 1, 4);
  const std::vector<std::string> args{
      path, "robots:=3", "init_seed:=11", "order:=random", "loss_prob:=0.2", "seed:=5"};
  std::ostringstream all;
  EXPECT_EQ(runReplayBag(parseReplayBagCommand(args), all), 0);
  EXPECT_EQ(all.str(),
            "{\"robot\": 0, \"steps\": 4, \"incomplete\": 0, \"action_mismatches\": 0, "
            "\"max_abs_logit_error\": 0, \"team_prefix\": \"/\", \"peers_in_process\": false}\n"
            "{\"robot\": 1, \"steps\": 4, \"incomplete\": 0, \"action_mismatches\": 0, "
            "\"max_abs_logit_error\": 0, \"team_prefix\": \"/\", \"peers_in_process\": false}\n"
            "{\"robot\": 2, \"steps\": 4, \"incomplete\": 0, \"action_mismatches\": 0, "
            "\"max_abs_logit_error\": 0, \"team_prefix\": \"/\", \"peers_in_process\": false}\n");
  std::vector<std::string> one = args;
  one.push_back("robot:=1");
  std::ostringstream single;
  EXPECT_EQ(runReplayBag(parseReplayBagCommand(one), single), 0);
  EXPECT_EQ(single.str().rfind("{\"robot\": 1, \"steps\": 4,", 0), 0u) << single.str();
  // Other weights than the team's: the decisions differ.
  std::vector<std::string> other = args;
  other[2] = "init_seed:=12";
  std::ostringstream mismatch;
  EXPECT_EQ(runReplayBag(parseReplayBagCommand(other), mismatch), 3);
  std::remove(path.c_str());
}

TEST(BridgeBagReplay, SampledActionsReplayWithTheTeamsOptions) {
  // A team that samples its actions from the step key: the replay with the same options (greedy
  // false) reproduces them.
  const std::string path = tempBag("sampled");
  recordTeam(path, {"/", false, "world", ""}, 3, 1, 6, /*greedy=*/false);
  int mismatches_greedy = 0;
  for (int i = 0; i < 3; ++i) {
    PolicyNodeOptions o = teamOptions(3, 0);
    o.greedy = false;
    const ReplayReport r = replayBag(path, o, i);
    EXPECT_EQ(r.steps, 6) << "robot " << i;
    EXPECT_EQ(r.action_mismatches, 0) << "robot " << i;
    mismatches_greedy += replayBag(path, teamOptions(3, 0), i).action_mismatches;
  }
  EXPECT_GT(mismatches_greedy, 0);  // argmax is not what the team did
  std::remove(path.c_str());
}

}  // namespace
}  // namespace fcmnet::bridge
