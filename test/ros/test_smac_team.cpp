// rostest node for a SMAC team over ROS (smac_team.test): world_node steps the map (~task smac),
// one policy_node per agent acts over the chain protocol with freshly initialised weights
// (init_seed), and this node checks, step by step from an episode's first step, that
//  - the world's observations and action masks are the in-process engine's (smac::Env with the
//    world's seed at the same episode index, stepped with the same actions), bit for bit, and
//  - every robot's published action is the in-process model's greedy action: the same weights
//    (bridge::loadActorModel of the same options), the centralized team forward
//    (fcmnet::TeamForward, Network::forward at batch 1) on the engine's observations with the
//    robots' step keys, then the evaluator's masked argmax (maskedArgmaxAction of core/policy.h).
// It starts from a fresh episode: it calls the world's ~reset once it is subscribed (so it sees
// that episode from its first step whenever it came up). Equality, not timing: every wait is
// bounded by ~timeout_s, nothing asserts on the wall clock.
//
// Private parameters: ~map, ~smac_data_dir, ~seed (the world's and the robots' step-key seed),
// ~init_seed (the robots'), ~min_steps (steps compared), ~min_episodes (episode ends crossed),
// ~timeout_s.
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <std_srvs/Empty.h>

#include <cstring>
#include <iostream>
#include <map>
#include <mutex>
#include <tuple>
#include <vector>

#include "fcmnet/Action.h"
#include "fcmnet/Observation.h"
#include "fcmnet/bridge/policy_node.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/step_key.h"
#include "fcmnet/smac/env.h"
#include "fcmnet/train/smac_world.h"
#include "ros_test_util.h"

namespace {

using Key = std::tuple<uint64_t, uint32_t, int>;  // episode, step, robot

/// What the world and the robots published, by (episode, step, robot).
class Recorder {
 public:
  Recorder(ros::NodeHandle& nh, int n) {
    for (int i = 0; i < n; ++i) {
      const std::string ns = "/robot_" + std::to_string(i) + "/";
      subs_.push_back(nh.subscribe<fcmnet::Observation>(
          ns + "observation", 100000, [this, i](const fcmnet::Observation::ConstPtr& m) {
            std::lock_guard<std::mutex> l(mutex_);
            obs_[Key{m->episode, m->step, i}] = m;
            if (i == 0 && m->step == 0) starts_.push_back(m->episode);
          }));
      subs_.push_back(nh.subscribe<fcmnet::Action>(
          ns + "action", 100000, [this, i](const fcmnet::Action::ConstPtr& m) {
            std::lock_guard<std::mutex> l(mutex_);
            actions_.emplace(Key{m->episode, m->step, i}, m);  // the first one counts
          }));
    }
  }
  /// Robot i's observation and action of (episode, step), once both are in.
  bool get(const Key& k, fcmnet::Observation::ConstPtr* obs, fcmnet::Action::ConstPtr* act) {
    std::lock_guard<std::mutex> l(mutex_);
    auto o = obs_.find(k);
    auto a = actions_.find(k);
    if (o == obs_.end() || a == actions_.end()) return false;
    *obs = o->second;
    *act = a->second;
    return true;
  }
  /// Every subscription has its publisher connected (the world's observations, each robot's
  /// actions): from now on nothing they publish is missed.
  bool connected() const {
    for (const auto& sub : subs_)
      if (sub.getNumPublishers() == 0) return false;
    return true;
  }
  /// Episodes whose first observation came, in arrival order.
  std::vector<uint64_t> starts() {
    std::lock_guard<std::mutex> l(mutex_);
    return starts_;
  }

 private:
  std::mutex mutex_;
  std::vector<ros::Subscriber> subs_;
  std::map<Key, fcmnet::Observation::ConstPtr> obs_;
  std::map<Key, fcmnet::Action::ConstPtr> actions_;
  std::vector<uint64_t> starts_;
};

TEST(SmacTeam, ActionsAreTheInProcessModelsGreedyActions) {
  ros::NodeHandle p("~"), nh;
  std::string map = "3m", data_dir;
  int seed = 0, init_seed = 11, min_steps = 150, min_episodes = 1;
  double timeout_s = 120;
  p.param("map", map, map);
  p.param("smac_data_dir", data_dir, data_dir);
  p.param("seed", seed, seed);
  p.param("init_seed", init_seed, init_seed);
  p.param("min_steps", min_steps, min_steps);
  p.param("min_episodes", min_episodes, min_episodes);
  p.param("timeout_s", timeout_s, timeout_s);

  const fcmnet::train::SmacMapData data = fcmnet::train::loadSmacMap(data_dir, map);
  const fcmnet::smac::Sizes z = fcmnet::smac::sizesOf(data.map);
  const int n = z.n_agents, A = z.n_actions, D = z.obs_dim;
  // The robots' model, made as the policy nodes make it (their options, policy_node_params.cpp).
  fcmnet::bridge::PolicyNodeOptions o;
  o.task = "smac";
  o.smac_map = map;
  o.smac_data_dir = data_dir;
  o.robots = n;
  o.init_seed = init_seed;
  o.task_obs_dim = D;
  o.task_state_dim = z.state_dim + z.obs_dim;
  o.task_num_actions = A;
  const fcmnet::ActorModel model = fcmnet::bridge::loadActorModel(o);
  ASSERT_EQ(model.config().num_actions, A);
  const int H = model.config().hidden;
  fcmnet::TeamForward forward(model);

  Recorder rec(nh, n);
  ros::AsyncSpinner spinner(2);
  spinner.start();

  // A fresh episode from its first step: reset the world once every link is up.
  ASSERT_TRUE(fcmnet::test::waitFor([&] { return rec.connected(); }, timeout_s))
      << "not every observation and action topic connected";
  ASSERT_TRUE(ros::service::waitForService("/world/reset", ros::Duration(timeout_s)));
  ASSERT_TRUE(fcmnet::test::waitFor([&] { return !rec.starts().empty(); }, timeout_s))
      << "the world never started an episode";
  const size_t before = rec.starts().size();
  std_srvs::Empty call;
  ASSERT_TRUE(ros::service::call("/world/reset", call));
  ASSERT_TRUE(fcmnet::test::waitFor([&] { return rec.starts().size() > before; }, timeout_s));
  const uint64_t first = rec.starts()[before];

  // The in-process engine at that episode: episode k of a seed is a function of (seed, k).
  fcmnet::smac::Env env(data.map, data.units, static_cast<uint64_t>(seed));
  while (env.episode() < first) env.reset();
  ASSERT_EQ(env.episode(), first);
  std::vector<float> t_obs(size_t(n) * D), mem_h(size_t(n) * H, 0.f), mem_c(size_t(n) * H, 0.f),
      new_h(mem_h.size()), new_c(mem_c.size()), logits(size_t(n) * A);
  std::vector<uint8_t> t_avail(size_t(n) * A);
  std::vector<int> greedy(static_cast<size_t>(n));
  int compared = 0, episodes = 0, attacks = 0;
  while (compared < min_steps || episodes < min_episodes) {
    const uint64_t episode = env.episode();
    const uint32_t step = static_cast<uint32_t>(env.episodeStep());
    std::vector<fcmnet::Observation::ConstPtr> obs(n);
    std::vector<fcmnet::Action::ConstPtr> act(n);
    const bool in = fcmnet::test::waitFor(
        [&] {
          for (int i = 0; i < n; ++i)
            if (!rec.get(Key{episode, step, i}, &obs[i], &act[i])) return false;
          return true;
        },
        timeout_s);
    ASSERT_TRUE(in) << "episode " << episode << " step " << step
                    << ": not every robot's observation and action came within " << timeout_s
                    << " s (" << compared << " steps compared)";
    env.observations(t_obs.data());
    env.availActions(t_avail.data());
    for (int i = 0; i < n; ++i) {
      ASSERT_EQ(obs[i]->data.size(), size_t(D));
      ASSERT_EQ(0, std::memcmp(obs[i]->data.data(), &t_obs[size_t(i) * D], sizeof(float) * D))
          << "episode " << episode << " step " << step << " robot " << i
          << ": the world's observation is not the in-process engine's";
      ASSERT_EQ(obs[i]->avail_actions,
                std::vector<uint8_t>(&t_avail[size_t(i) * A], &t_avail[size_t(i) * A] + A))
          << "episode " << episode << " step " << step << " robot " << i << ": action mask";
    }
    const fcmnet::StepKey key{static_cast<uint64_t>(seed), episode, step};
    forward.run(t_obs.data(), mem_h.data(), mem_c.data(), key, false, false, logits.data(),
                new_h.data(), new_c.data());
    mem_h.swap(new_h);
    mem_c.swap(new_c);
    for (int i = 0; i < n; ++i) {
      greedy[i] = fcmnet::maskedArgmaxAction(&logits[size_t(i) * A], &t_avail[size_t(i) * A], A);
      ASSERT_EQ(int(act[i]->action), greedy[i])
          << "episode " << episode << " step " << step << " robot " << i
          << ": the robot's action is not the in-process model's greedy action";
      attacks += greedy[i] >= fcmnet::smac::kAttackFirst;
    }
    const fcmnet::smac::StepResult r = env.step(greedy.data());
    ++compared;
    if (r.terminated || r.truncated) {
      ++episodes;
      env.reset();
      std::fill(mem_h.begin(), mem_h.end(), 0.f);
      std::fill(mem_c.begin(), mem_c.end(), 0.f);
    }
  }
  RecordProperty("steps_compared", compared);
  RecordProperty("episodes", episodes);
  RecordProperty("attacks", attacks);
  std::cout << "compared " << compared << " steps over " << episodes << " episode ends, " << attacks
            << " attack actions" << std::endl;
}

}  // namespace

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_smac_team");
  return RUN_ALL_TESTS();
}
