#pragma once
// Helpers shared by the chain protocol's tests (test_protocol_chain_*.cpp): a fake clock, a small
// model, a robot's protocol options, deterministic observations, and a team of protocols whose
// messages are routed in-process (a test may hold, reorder, drop or forge them).
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <deque>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "fcmnet/core/chain_protocol.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/team_auth.h"
#include "fcmnet/core/wire_message.h"

namespace fcmnet::chain_test {

using Clock = ChainProtocol::Clock;
using TimePoint = ChainProtocol::TimePoint;
using Decisions = ChainProtocol::Decisions;
using FinishedStep = ChainProtocol::FinishedStep;

constexpr double kDeadline = 0.02;  // per chain position [s]

/// The fake clock: t(ms) milliseconds after an arbitrary origin.
inline TimePoint t(double ms) {
  return TimePoint{} + std::chrono::duration_cast<Clock::duration>(
                           std::chrono::duration<double, std::milli>(ms + 1e6));
}

inline ModelConfig smallConfig(int n = 3, MessageOrder order = MessageOrder::kFixed,
                               double loss = 0.0, int bits = 0,
                               Variant variant = Variant::kFcmnet) {
  ModelConfig c;
  c.variant = variant;
  c.num_agents = n;
  c.hidden = 8;
  c.actor_embed = 6;
  c.critic_embed = 7;
  c.order = order;
  c.loss_prob = loss;
  c.bits = bits;
  c.validate();
  return c;
}

inline std::unique_ptr<ActorModel> makeModel(const ModelConfig& c, uint64_t seed) {
  Parameters<float> p(actorSpec(c).layout());
  initParameters(actorSpec(c), p, seed);
  // larger weights than the init so that every input matters numerically
  for (size_t i = 0; i < p.size(); ++i) p.data()[i] += 0.1f * std::sin(float(i) * 0.37f + seed);
  return std::make_unique<ActorModel>(c, std::move(p));
}

inline std::string callerOf(int j) {
  return "/robot_" + std::to_string(j) + "/policy";
}

inline ChainProtocolOptions options(int index, int n, uint64_t seed = 5) {
  ChainProtocolOptions o;
  o.index = index;
  o.robots = n;
  o.seed = seed;
  o.message_deadline_s = kDeadline;
  for (int j = 0; j < n; ++j)
    o.peer_caller_ids.push_back(peerCallerId("/", j, "policy", false, ""));
  return o;
}

inline std::vector<float> observation(const ModelConfig& c, uint64_t episode, uint64_t step,
                                      int robot) {
  std::vector<float> o(static_cast<size_t>(c.obsDim()));
  Rng rng(counterHash(77, episode, step, static_cast<uint64_t>(robot)));
  for (float& v : o) v = static_cast<float>(rng.uniform(-1.0, 1.0));
  return o;
}

/// A team of protocols whose messages are routed in-process through a queue (a test may hold,
/// reorder, drop or forge them), each robot with its own copy of the model.
struct Team {
  ModelConfig config;
  std::unique_ptr<ActorModel> model;
  std::vector<std::unique_ptr<ChainProtocol>> robots;
  std::deque<ChainMessage> queue;
  std::vector<std::vector<FinishedStep>> finished;
  std::vector<std::vector<ChainProtocol::ChannelRun>> runs;

  /// With `key`, every robot tags and checks messages with it (require_auth as given).
  explicit Team(const ModelConfig& c, uint64_t weights_seed = 3,
                std::shared_ptr<const TeamKey> key = nullptr, bool require_auth = true)
      : config(c) {
    model = makeModel(c, weights_seed);
    for (int i = 0; i < c.num_agents; ++i) {
      ChainProtocolOptions o = options(i, c.num_agents);
      o.team_key = key;
      o.require_auth = require_auth;
      robots.push_back(std::make_unique<ChainProtocol>(o));
      robots.back()->installModel(std::make_unique<ActorModel>(model->config(), model->params()),
                                  1);
    }
    finished.resize(c.num_agents);
    runs.resize(c.num_agents);
  }
  ChainProtocol& operator[](int i) { return *robots[i]; }
  void collect(int i, Decisions& d) {
    for (ChainMessage& m : d.sends) {
      m.caller_id = callerOf(i);
      queue.push_back(std::move(m));
    }
    for (auto& f : d.finished) finished[i].push_back(std::move(f));
    for (auto& r : d.runs) runs[i].push_back(r);
    d.clear();
  }
  void observe(int i, uint64_t episode, uint32_t step, TimePoint now) {
    Decisions d;
    const std::vector<float> o = observation(config, episode, step, i);
    robots[i]->observe(episode, step, o.data(), now, d);
    collect(i, d);
  }
  void observeAll(uint64_t episode, uint32_t step, TimePoint now) {
    for (int i = 0; i < config.num_agents; ++i) observe(i, episode, step, now);
  }
  /// Hands `m` to robot `to` (default: its receiver).
  ChainCheck deliver(ChainMessage m, int to = -1) {
    Decisions d;
    if (to < 0) to = m.receiver;
    const ChainCheck c = robots[to]->receive(std::move(m), d);
    collect(to, d);
    return c;
  }
  /// Delivers queued messages (and those they cause) while `keep` says so; the others are held
  /// back in `held`.
  void pump(const std::function<bool(const ChainMessage&)>& keep = nullptr,
            std::vector<ChainMessage>* held = nullptr) {
    while (!queue.empty()) {
      ChainMessage m = std::move(queue.front());
      queue.pop_front();
      if (keep && !keep(m)) {
        if (held) held->push_back(std::move(m));
        continue;
      }
      deliver(std::move(m));
    }
  }
};

/// Robot 2's logits for a step computed directly through RobotStep, with the channels in
/// `zeros` given zero input (lost) and the others `inputs[k]`.
inline std::vector<float> directLogits(const ActorModel& model, int robot,
                                       const std::vector<float>& obs, const StepKey& key,
                                       const std::vector<const WireMessage*>& inputs) {
  RobotStep s(model, robot);
  s.begin(obs.data(), key);
  for (int k = 0; k < model.spec().numChannels(); ++k) s.runChannel(k, inputs[k]);
  return s.finish(true).logits;
}

// Robot 2 of a fixed-order team of 3: ch0 = [1, 2, 0], ch1 = [0, 2, 1], ch2 = [0, 1, 2], so it
// waits for ch0 from robot 1 (position 1), ch1 from robot 0 (position 1) and ch2 from robot 1
// (position 2, deadline 2 · message_deadline_s).

/// Runs robots 0 and 1 of step (episode, step) and returns the messages they send robot 2.
inline std::vector<ChainMessage> messagesForRobot2(Team& team, uint64_t episode, uint32_t step,
                                                   TimePoint now) {
  team.observe(0, episode, step, now);
  team.observe(1, episode, step, now);
  std::vector<ChainMessage> held;
  team.pump([](const ChainMessage& m) { return m.receiver != 2; }, &held);
  return held;
}

inline const ChainMessage& onChannel(const std::vector<ChainMessage>& ms, int k) {
  for (const auto& m : ms)
    if (m.channel == k) return m;
  throw std::runtime_error("no message on channel " + std::to_string(k));
}

inline std::shared_ptr<const TeamKey> teamKey() {
  return std::make_shared<const TeamKey>(randomTeamKey());
}

}  // namespace fcmnet::chain_test
