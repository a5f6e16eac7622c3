// Start-up parameter validation and message conversions of the ROS side (no master needed).
#include <gtest/gtest.h>

#include <sys/stat.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/oracle_robot.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/bridge/world_node.h"
#include "fcmnet/core/team_auth.h"
#include "fcmnet/core/weights_signing.h"
#include "test_util.h"

using fcmnet::bridge::ParamReader;

namespace {

XmlRpc::XmlRpcValue dict() {
  XmlRpc::XmlRpcValue v;
  v.begin();  // make it a struct
  v["_"] = 0;
  v.clear();
  XmlRpc::XmlRpcValue s;
  s["robots"] = 5;  // becomes TypeStruct
  return s;
}

std::string errorOf(XmlRpc::XmlRpcValue v) {
  try {
    ParamReader p(v, "/world");
    fcmnet::bridge::WorldNodeOptions::fromParams(p);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(WorldParams, DefaultsAreValid) {
  XmlRpc::XmlRpcValue v = dict();
  ParamReader p(v, "/world");
  const auto o = fcmnet::bridge::WorldNodeOptions::fromParams(p);
  EXPECT_EQ(o.arena.num_agents, 5);
  EXPECT_EQ(o.arena.preset, "reference");
  EXPECT_EQ(o.world_frame, "world");
  EXPECT_DOUBLE_EQ(o.deadline_s, 1.0);
}

TEST(WorldParams, OutOfRangeNamesParameterValueAndRange) {
  XmlRpc::XmlRpcValue v = dict();
  v["robots"] = 1;
  const std::string e = errorOf(v);
  EXPECT_NE(e.find("/world/robots"), std::string::npos) << e;
  EXPECT_NE(e.find("= 1"), std::string::npos) << e;
  EXPECT_NE(e.find("[2, 16]"), std::string::npos) << e;
}

TEST(WorldParams, WrongTypeAndBadChoiceAndUnknownKey) {
  XmlRpc::XmlRpcValue a = dict();
  a["deadline_s"] = std::string("fast");
  EXPECT_NE(errorOf(a).find("deadline_s = 'fast' is invalid: expected a number"), std::string::npos)
      << errorOf(a);
  XmlRpc::XmlRpcValue b = dict();
  b["preset"] = std::string("mujoco");
  EXPECT_NE(errorOf(b).find("allowed values: reference, bullet_contacts"), std::string::npos)
      << errorOf(b);
  XmlRpc::XmlRpcValue c = dict();
  c["dedline_s"] = 0.5;
  EXPECT_NE(errorOf(c).find("unknown parameter(s) under /world: dedline_s"), std::string::npos)
      << errorOf(c);
  XmlRpc::XmlRpcValue d = dict();
  d["deadline_s"] = -1.0;
  EXPECT_NE(errorOf(d).find("deadline_s = -1"), std::string::npos) << errorOf(d);
}

TEST(WorldParams, RateCapOnlyForLockstep) {
  XmlRpc::XmlRpcValue v = dict();
  v["max_rate_hz"] = 500.0;
  {
    ParamReader p(v, "/world");
    EXPECT_DOUBLE_EQ(fcmnet::bridge::WorldNodeOptions::fromParams(p).max_rate_hz, 500.0);
  }
  v["rate_hz"] = 10.0;
  const std::string e = errorOf(v);
  EXPECT_NE(e.find("/world/max_rate_hz = 500"), std::string::npos) << e;
  EXPECT_NE(e.find("0 when ~rate_hz is set"), std::string::npos) << e;
  XmlRpc::XmlRpcValue w = dict();
  w["max_rate_hz"] = -1.0;
  EXPECT_NE(errorOf(w).find("max_rate_hz = -1"), std::string::npos) << errorOf(w);
}

TEST(WorldParams, IntegerAcceptedForReal) {
  XmlRpc::XmlRpcValue v = dict();
  v["deadline_s"] = 2;
  ParamReader p(v, "/world");
  EXPECT_DOUBLE_EQ(fcmnet::bridge::WorldNodeOptions::fromParams(p).deadline_s, 2.0);
}

TEST(OracleParams, IndexRequiredAndBelowRobots) {
  XmlRpc::XmlRpcValue v = dict();
  v["robots"] = 3;
  {
    ParamReader p(v, "/robot_0/oracle");
    EXPECT_THROW(fcmnet::bridge::OracleRobotOptions::fromParams(p), std::invalid_argument);
  }
  v["index"] = 3;
  try {
    ParamReader p(v, "/robot_3/oracle");
    fcmnet::bridge::OracleRobotOptions::fromParams(p);
    FAIL() << "index 3 of 3 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("~index = 3"), std::string::npos) << e.what();
  }
  v["index"] = 2;
  ParamReader p(v, "/robot_2/oracle");
  EXPECT_EQ(fcmnet::bridge::OracleRobotOptions::fromParams(p).index, 2);
}

TEST(OracleParams, RefusesTheSmacTask) {
  // team.launch task:=smac controller:=oracle: there is no scripted SMAC player, so the oracle
  // refuses the world's task by name, with what it allows.
  XmlRpc::XmlRpcValue v = dict();
  v["robots"] = 3;
  v["index"] = 0;
  v["task"] = std::string("smac");
  try {
    ParamReader p(v, "/robot_0/oracle");
    fcmnet::bridge::OracleRobotOptions::fromParams(p);
    FAIL() << "task smac accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("/robot_0/oracle/task = smac"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("path-finding only"), std::string::npos) << e.what();
  }
  v["task"] = std::string("pathfinding");
  ParamReader p(v, "/robot_0/oracle");
  EXPECT_EQ(fcmnet::bridge::OracleRobotOptions::fromParams(p).task, "pathfinding");
}

/// A policy node's parameters: robot 0 of 5 with the given extras.
XmlRpc::XmlRpcValue policyParams() {
  XmlRpc::XmlRpcValue v;
  v["index"] = 0;
  v["robots"] = 5;
  return v;
}

std::string policyErrorOf(XmlRpc::XmlRpcValue v) {
  try {
    ParamReader p(v, "/robot_0/policy");
    fcmnet::bridge::PolicyNodeOptions::fromParams(p);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

bool contains(const std::string& s, const std::string& what) {
  return s.find(what) != std::string::npos;
}

// An empty ~peer_node_name made every peer's caller id "/robot_<j>/", so the robot dropped every
// legitimate message as spoofed: it is refused at start-up, named, with what is allowed.
TEST(PolicyParams, PeerNodeNameMustBeANodeName) {
  XmlRpc::XmlRpcValue v = policyParams();
  v["init_seed"] = 1;
  {
    ParamReader p(v, "/robot_0/policy");
    EXPECT_EQ(fcmnet::bridge::PolicyNodeOptions::fromParams(p).peer_node_name, "policy");
  }
  for (const char* ok : {"ctrl", "policy_2", "team/policy"}) {
    v["peer_node_name"] = std::string(ok);
    ParamReader p(v, "/robot_0/policy");
    EXPECT_EQ(fcmnet::bridge::PolicyNodeOptions::fromParams(p).peer_node_name, ok);
  }
  v["peer_node_name"] = std::string("");
  std::string e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "/robot_0/policy/peer_node_name = '' is invalid")) << e;
  EXPECT_TRUE(contains(e, "letters, digits and _")) << e;
  for (const char* bad : {"/policy", "policy/", "my policy", "2policy", "a//b", "~policy"}) {
    v["peer_node_name"] = std::string(bad);
    e = policyErrorOf(v);
    EXPECT_TRUE(contains(e, std::string("peer_node_name = '") + bad + "' is invalid")) << bad << e;
  }
}

// ~team_key_file is read (and checked) at start-up; ~require_auth defaults to whether there is
// one, and needs one.
TEST(PolicyParams, TeamKeyFile) {
  const std::string dir = fcmnet::test::makeTempDir("params_key"), key = dir + "/team.key",
                    open_key = dir + "/open.key";
  fcmnet::makeTeamKey(key);
  fcmnet::makeTeamKey(open_key);
  ::chmod(open_key.c_str(), 0644);
  XmlRpc::XmlRpcValue v = policyParams();
  v["init_seed"] = 1;
  {
    ParamReader p(v, "/robot_0/policy");
    const auto o = fcmnet::bridge::PolicyNodeOptions::fromParams(p);
    EXPECT_EQ(o.team_key, nullptr);  // the default: an unauthenticated team
    EXPECT_FALSE(o.require_auth);
    const auto c = fcmnet::bridge::policyProtocolOptions("/robot_0", "/robot_0/policy", o);
    EXPECT_EQ(c.team_key, nullptr);
  }
  v["team_key_file"] = key;
  {
    ParamReader p(v, "/robot_0/policy");
    const auto o = fcmnet::bridge::PolicyNodeOptions::fromParams(p);
    ASSERT_NE(o.team_key, nullptr);
    EXPECT_TRUE(o.require_auth);
    const auto c = fcmnet::bridge::policyProtocolOptions("/robot_0", "/robot_0/policy", o);
    EXPECT_EQ(c.team_key, o.team_key);
    EXPECT_TRUE(c.require_auth);
  }
  v["require_auth"] = false;
  {
    ParamReader p(v, "/robot_0/policy");
    EXPECT_FALSE(fcmnet::bridge::PolicyNodeOptions::fromParams(p).require_auth);
  }
  v["team_key_file"] = open_key;
  std::string e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "/robot_0/policy/team_key_file = '" + open_key + "' is invalid")) << e;
  EXPECT_TRUE(contains(e, "group or others")) << e;
  v["team_key_file"] = dir + "/missing.key";
  e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "missing.key")) << e;
  EXPECT_TRUE(contains(e, "No such file")) << e;
  v["team_key_file"] = std::string("");
  v["require_auth"] = true;
  e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "require_auth = true is invalid")) << e;
  EXPECT_TRUE(contains(e, "~team_key_file")) << e;
  std::filesystem::remove_all(dir);
}

// ~wait_for_weights_s bounds the wait for the first weights from ~weights_topic, which only
// happens without ~weights and ~init_seed: given otherwise it would be ignored, so it is an error.
TEST(PolicyParams, WaitForWeightsOnlyWhenWaiting) {
  XmlRpc::XmlRpcValue v = policyParams();
  v["weights_topic"] = true;
  v["wait_for_weights_s"] = 5.0;
  {
    ParamReader p(v, "/robot_0/policy");
    EXPECT_DOUBLE_EQ(fcmnet::bridge::PolicyNodeOptions::fromParams(p).wait_for_weights_s, 5.0);
  }
  v["init_seed"] = 1;
  std::string e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "/robot_0/policy/wait_for_weights_s = 5 is invalid")) << e;
  EXPECT_TRUE(contains(e, "~init_seed")) << e;
  v = policyParams();
  v["weights"] = std::string("models/fcmnet_fixed.safetensors");
  v["wait_for_weights_s"] = 5.0;
  e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "wait_for_weights_s = 5 is invalid")) << e;
  EXPECT_TRUE(contains(e, "~weights")) << e;
}

// ~weights_public_key is read and checked at start-up, and only with ~weights_topic (without it
// there is nothing to check: an ignored parameter is an error).
TEST(PolicyParams, WeightsPublicKey) {
  const std::string dir = fcmnet::test::makeTempDir("params_wkey"), sk = dir + "/t.sign",
                    pk = dir + "/t.pub";
  const fcmnet::WeightsPublicKey made = fcmnet::makeWeightsKeyPair(sk, pk);
  XmlRpc::XmlRpcValue v = policyParams();
  v["weights_topic"] = true;
  {
    ParamReader p(v, "/robot_0/policy");
    EXPECT_EQ(fcmnet::bridge::PolicyNodeOptions::fromParams(p).weights_key, nullptr);
  }
  v["weights_public_key"] = pk;
  {
    ParamReader p(v, "/robot_0/policy");
    const auto o = fcmnet::bridge::PolicyNodeOptions::fromParams(p);
    ASSERT_NE(o.weights_key, nullptr);
    EXPECT_EQ(*o.weights_key, made);
  }
  v["weights_public_key"] = sk;  // the secret key by mistake
  std::string e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "/robot_0/policy/weights_public_key = '" + sk + "' is invalid")) << e;
  EXPECT_TRUE(contains(e, "expected exactly 32")) << e;
  ::chmod(pk.c_str(), 0666);
  v["weights_public_key"] = pk;
  e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "group or others write")) << e;
  ::chmod(pk.c_str(), 0644);
  v["weights_topic"] = false;
  v["init_seed"] = 1;
  e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "weights_public_key = '" + pk + "' is invalid")) << e;
  EXPECT_TRUE(contains(e, "~weights_topic, which is off")) << e;
  std::filesystem::remove_all(dir);
}

// ~init_seed, ~variant and ~bits describe freshly initialised weights: with a weight file they
// used to be ignored without a word. Given with ~weights (or, for variant and bits, without
// ~init_seed) they are an error naming both parameters.
TEST(PolicyParams, InitParametersConflictWithAWeightFile) {
  XmlRpc::XmlRpcValue base = policyParams();
  base["weights"] = std::string("models/fcmnet_fixed.safetensors");
  {
    ParamReader p(base, "/robot_0/policy");
    EXPECT_EQ(fcmnet::bridge::PolicyNodeOptions::fromParams(p).weights,
              "models/fcmnet_fixed.safetensors");
  }
  XmlRpc::XmlRpcValue v = base;
  v["init_seed"] = 3;
  std::string e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "/robot_0/policy/init_seed = 3 is invalid")) << e;
  EXPECT_TRUE(contains(e, "~weights")) << e;
  v = base;
  v["init_seed"] = -1;  // given, even as "none": the file decides, so say so
  EXPECT_TRUE(contains(policyErrorOf(v), "init_seed = -1 is invalid")) << policyErrorOf(v);
  v = base;
  v["bits"] = 20;
  e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "/robot_0/policy/bits = 20 is invalid")) << e;
  EXPECT_TRUE(contains(e, "~weights")) << e;
  v = base;
  v["bits"] = 0;
  EXPECT_TRUE(contains(policyErrorOf(v), "bits = 0 is invalid")) << policyErrorOf(v);
  v = base;
  v["variant"] = std::string("nocomm");
  e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "/robot_0/policy/variant = 'nocomm' is invalid")) << e;
  EXPECT_TRUE(contains(e, "~weights")) << e;
  // Following the trainer without initial weights: variant and bits have nothing to describe.
  v = policyParams();
  v["weights_topic"] = true;
  v["bits"] = 20;
  e = policyErrorOf(v);
  EXPECT_TRUE(contains(e, "bits = 20 is invalid")) << e;
  EXPECT_TRUE(contains(e, "~init_seed")) << e;
  // With ~init_seed they are what they describe.
  v = policyParams();
  v["init_seed"] = 3;
  v["variant"] = std::string("fcmnet");
  v["bits"] = 20;
  v["weights_topic"] = true;
  ParamReader p(v, "/robot_0/policy");
  const auto o = fcmnet::bridge::PolicyNodeOptions::fromParams(p);
  EXPECT_EQ(o.init_seed, 3);
  EXPECT_EQ(o.bits, 20);
}

TEST(Conversions, ObservationAndCriticStateMatchArena) {
  fcmnet::sim::ArenaOptions ao;
  ao.num_agents = 4;
  fcmnet::sim::Arena arena(ao, 11);
  const int acts[4] = {1, 2, 3, 4};
  for (int k = 0; k < 5; ++k) arena.step(acts);
  for (int i = 0; i < 4; ++i) {
    fcmnet::Observation obs;
    fcmnet::CriticState st;
    fcmnet::bridge::fillObservation(arena, i, ros::Time(1.5), "world", obs);
    fcmnet::bridge::fillCriticState(arena, i, ros::Time(1.5), "world", st);
    EXPECT_EQ(obs.robot, i);
    EXPECT_EQ(obs.robots, 4);
    EXPECT_EQ(obs.step, 5u);
    EXPECT_EQ(obs.header.frame_id, "world");
    ASSERT_EQ(obs.data.size(), 10u);
    EXPECT_FLOAT_EQ(obs.data[0], static_cast<float>(arena.position(i).x()));
    EXPECT_FLOAT_EQ(obs.data[3], static_cast<float>(arena.velocity(i).y()));
    EXPECT_EQ(fcmnet::bridge::validateObservation(obs, 4, i), "");
    EXPECT_EQ(fcmnet::bridge::validateCriticState(st, 4, i), "");
    const auto own = fcmnet::bridge::ownStateFromCriticState(st);
    EXPECT_NEAR(own.goal.x(), arena.goal(i).x(), 1e-6);
    EXPECT_NEAR(own.goal.y(), arena.goal(i).y(), 1e-6);
    EXPECT_NEAR(own.position.x(), arena.position(i).x(), 1e-6);
    EXPECT_NEAR(own.velocity.y(), arena.velocity(i).y(), 1e-6);
    // Malformed copies are rejected with a reason.
    auto bad = obs;
    bad.data.pop_back();
    EXPECT_NE(fcmnet::bridge::validateObservation(bad, 4, i), "");
    bad = obs;
    bad.data[2] = std::nanf("");
    EXPECT_NE(fcmnet::bridge::validateObservation(bad, 4, i), "");
    EXPECT_NE(fcmnet::bridge::validateObservation(obs, 4, (i + 1) % 4), "");
    EXPECT_NE(fcmnet::bridge::validateObservation(obs, 5, i), "");
  }
}

TEST(Conversions, TransformAndColours) {
  const auto t =
      fcmnet::bridge::makeTransform("world", "robot_1/base_link", {0.5, -0.25}, ros::Time(2));
  EXPECT_EQ(t.header.frame_id, "world");
  EXPECT_EQ(t.child_frame_id, "robot_1/base_link");
  EXPECT_DOUBLE_EQ(t.transform.translation.x, 0.5);
  EXPECT_DOUBLE_EQ(t.transform.translation.y, -0.25);
  EXPECT_DOUBLE_EQ(t.transform.rotation.w, 1.0);
  for (int n : {2, 5, 16})
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j) {
        const auto a = fcmnet::bridge::robotColor(i, n), b = fcmnet::bridge::robotColor(j, n);
        EXPECT_GT(std::fabs(a.r - b.r) + std::fabs(a.g - b.g) + std::fabs(a.b - b.b), 0.05)
            << "robots " << i << " and " << j << " of " << n << " look alike";
      }
}

}  // namespace
