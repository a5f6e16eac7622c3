// deploy_node's and base_sim_node's start-up parameters (no master needed): defaults, the
// policy's parameters read beside the adapter's, and errors naming the parameter, the value and
// what is allowed; the goal-set file.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "fcmnet/bridge/base_sim.h"
#include "fcmnet/bridge/deploy_adapter.h"
#include "fcmnet/bridge/goal_relay.h"
#include "fcmnet/bridge/params.h"

using fcmnet::bridge::ParamReader;

namespace {

XmlRpc::XmlRpcValue robot0() {
  XmlRpc::XmlRpcValue s;
  s["index"] = 0;
  s["init_seed"] = 1;
  return s;
}

std::string deployError(XmlRpc::XmlRpcValue v) {
  try {
    ParamReader p(v, "/robot_0/deploy");
    fcmnet::bridge::DeployNodeOptions::fromParams(p);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

std::string simError(XmlRpc::XmlRpcValue v) {
  try {
    ParamReader p(v, "/base_sim");
    fcmnet::bridge::BaseSimOptions::fromParams(p);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(DeployParams, DefaultsAreValid) {
  XmlRpc::XmlRpcValue v = robot0();
  v["message_deadline_s"] = 0.05;  // a policy parameter, read beside the adapter's
  ParamReader p(v, "/robot_0/deploy");
  const auto o = fcmnet::bridge::DeployNodeOptions::fromParams(p);
  EXPECT_EQ(o.deploy.pose_source, fcmnet::bridge::PoseSource::kOdom);
  EXPECT_EQ(o.deploy.drive, fcmnet::bridge::Drive::kHolonomic);
  EXPECT_EQ(o.policy.callbacks, fcmnet::bridge::CallbackMode::kInline);
  EXPECT_EQ(o.deploy.world_frame, "world");
  EXPECT_DOUBLE_EQ(o.deploy.mapping.rate_hz, 10.0);
  EXPECT_DOUBLE_EQ(o.deploy.mapping.scale_m, 1.0);
  EXPECT_DOUBLE_EQ(o.deploy.mapping.stale_s, 0.5);
  EXPECT_EQ(o.deploy.max_missed_steps, 3);
  EXPECT_DOUBLE_EQ(o.policy.message_deadline_s, 0.05);
  EXPECT_EQ(o.policy.index, 0);
}

TEST(DeployParams, ErrorsNameParameterValueAndAllowed) {
  XmlRpc::XmlRpcValue a = robot0();
  a["pose_source"] = std::string("gps");
  std::string e = deployError(a);
  EXPECT_NE(e.find("/robot_0/deploy/pose_source = 'gps'"), std::string::npos) << e;
  EXPECT_NE(e.find("odom"), std::string::npos) << e;
  XmlRpc::XmlRpcValue b = robot0();
  b["scale_m"] = 0.0;
  e = deployError(b);
  EXPECT_NE(e.find("scale_m = 0"), std::string::npos) << e;
  XmlRpc::XmlRpcValue c = robot0();
  c["stale_s"] = -1.0;
  EXPECT_NE(deployError(c).find("stale_s"), std::string::npos);
  XmlRpc::XmlRpcValue d = robot0();
  d["world_frame"] = std::string("");
  EXPECT_NE(deployError(d).find("world_frame"), std::string::npos);
  XmlRpc::XmlRpcValue u = robot0();
  u["scale"] = 2.0;  // a typo: unknown parameters are errors
  EXPECT_NE(deployError(u).find("scale"), std::string::npos) << deployError(u);
  XmlRpc::XmlRpcValue w = robot0();
  w["drive"] = std::string("ackermann");
  e = deployError(w);
  EXPECT_NE(e.find("/robot_0/deploy/drive = 'ackermann'"), std::string::npos) << e;
  EXPECT_NE(e.find("diff"), std::string::npos) << e;
  XmlRpc::XmlRpcValue l = robot0();
  l["drive"] = std::string("diff");
  l["lookahead_m"] = 0.0;
  EXPECT_NE(deployError(l).find("lookahead_m = 0"), std::string::npos) << deployError(l);
  EXPECT_FALSE(deployError(robot0()).size());
}

TEST(DeployParams, RefusesTheSmacTask) {
  // A policy node's SMAC parameters that are valid for a policy node (3m, its agent count): the
  // deploy adapter builds path-finding observations, so ~task smac is refused by name.
  XmlRpc::XmlRpcValue v = robot0();
  v["robots"] = 3;
  v["task"] = std::string("smac");
  v["map"] = std::string("3m");
  v["smac_data_dir"] = std::string("config/smac");  // tests run from the repository root
  const std::string e = deployError(v);
  EXPECT_NE(e.find("/robot_0/deploy/task = smac"), std::string::npos) << e;
  EXPECT_NE(e.find("pathfinding"), std::string::npos) << e;
}

TEST(GoalRelayParams, DefaultsAndErrors) {
  XmlRpc::XmlRpcValue v;
  v["robots"] = 3;
  v["rate_hz"] = 20.0;
  ParamReader p(v, "/goal_relay");
  const auto o = fcmnet::bridge::GoalRelayNodeOptions::fromParams(p);
  EXPECT_EQ(o.relay.robots, 3);
  EXPECT_DOUBLE_EQ(o.relay.period_s, 0.05);
  EXPECT_EQ(o.tool_topic, "goal_tool");
  const auto relayError = [](XmlRpc::XmlRpcValue x) -> std::string {
    try {
      ParamReader q(x, "/goal_relay");
      fcmnet::bridge::GoalRelayNodeOptions::fromParams(q);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  XmlRpc::XmlRpcValue a;
  a["tool_topic"] = std::string("goal");  // would feed the relay its own output
  EXPECT_NE(relayError(a).find("/goal_relay/tool_topic = 'goal'"), std::string::npos)
      << relayError(a);
  XmlRpc::XmlRpcValue b;
  b["lead_s"] = -0.1;
  EXPECT_NE(relayError(b).find("lead_s"), std::string::npos) << relayError(b);
  XmlRpc::XmlRpcValue c;
  c["robots"] = 1;
  EXPECT_NE(relayError(c).find("robots"), std::string::npos) << relayError(c);
}

TEST(BaseSimParams, DefaultsAndErrors) {
  XmlRpc::XmlRpcValue v;
  v["robots"] = 3;
  v["latency_s"] = 0.1;
  ParamReader p(v, "/base_sim");
  const auto o = fcmnet::bridge::BaseSimOptions::fromParams(p);
  EXPECT_EQ(o.bases.robots, 3);
  EXPECT_EQ(o.bases.latency_steps, 1);
  EXPECT_DOUBLE_EQ(o.bases.tau_s, 0.05);
  EXPECT_TRUE(o.lockstep);
  XmlRpc::XmlRpcValue a;
  a["latency_s"] = 10.0;  // 100 periods at 10 Hz is the most
  a["rate_hz"] = 20.0;
  EXPECT_NE(simError(a).find("latency_s"), std::string::npos) << simError(a);
  XmlRpc::XmlRpcValue b;
  b["velocity_noise"] = 1.5;
  EXPECT_NE(simError(b).find("/base_sim/velocity_noise = 1.5"), std::string::npos) << simError(b);
}

TEST(BaseSimParams, GoalSetFile) {
  const std::string path = "/tmp/fcmnet_test_goal_sets.yaml";
  {
    std::ofstream f(path);
    f << "- starts: [[0, 0], [0.5, 0.5]]\n  goals: [[1, 1], [-1, -1]]\n- goals: [[0, 1], [1, 0]]\n";
  }
  const auto sets = fcmnet::bridge::loadGoalSets(path, 2);
  ASSERT_EQ(sets.size(), 2u);
  EXPECT_EQ(sets[0].starts.size(), 2u);
  EXPECT_DOUBLE_EQ(sets[0].goals[1].x(), -1.0);
  EXPECT_TRUE(sets[1].starts.empty());
  // The shipped example is valid for 5 robots.
  EXPECT_EQ(fcmnet::bridge::loadGoalSets("config/deploy_goals.yaml", 5).size(), 3u);
  try {
    fcmnet::bridge::loadGoalSets(path, 3);
    FAIL() << "accepted 2 goals for 3 robots";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("set 0"), std::string::npos) << e.what();
  }
  std::remove(path.c_str());
  EXPECT_THROW(fcmnet::bridge::loadGoalSets("/nonexistent/goals.yaml", 2), std::invalid_argument);
}

}  // namespace
