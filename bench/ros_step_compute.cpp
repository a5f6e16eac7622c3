// ros_step_compute: the compute part of the distributed step's floor (docs/design.md §7): one
// robot's full step as policy_node runs it, in-process, without ROS transport. A team of n
// RobotSteps (the weights policy_node would load: loadActorModel with ~init_seed) runs every
// channel chain by chain; for each robot the time of begin() + its n runChannel() calls (with the
// ChannelMessage conversions and validation policy_node does per message) + finish() is one sample.
//
//   ros_step_compute [--robots N] [--bits B] [--steps S]
//
// Prints a human-readable line and a `JSON {...}` line (median / p99 of one robot's full step).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench_util.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/policy_node.h"

namespace {
using Clock = std::chrono::steady_clock;
using fcmnet::bench::quantile;
}  // namespace

int main(int argc, char** argv) {
  int n = 5, bits = 0, steps = 2000;
  for (int a = 1; a + 1 < argc; a += 2) {
    const std::string k = argv[a];
    const int v = std::atoi(argv[a + 1]);
    if (k == "--robots")
      n = v;
    else if (k == "--bits")
      bits = v;
    else if (k == "--steps")
      steps = v;
  }
  fcmnet::bridge::PolicyNodeOptions opt;
  opt.robots = n;
  opt.init_seed = 1;
  opt.bits = bits;
  const fcmnet::ActorModel model = fcmnet::bridge::loadActorModel(opt);
  const int D = model.config().obsDim(), H = model.config().hidden, K = model.spec().numChannels();
  std::vector<fcmnet::RobotStep> robots;
  for (int i = 0; i < n; ++i) robots.emplace_back(model, i);
  std::vector<float> obs(static_cast<size_t>(n) * D);
  std::vector<double> per_robot_s(n), samples, team_s;
  samples.reserve(static_cast<size_t>(steps) * n);
  double sink = 0.0;
  for (int s = 0; s < steps + 50; ++s) {
    for (size_t q = 0; q < obs.size(); ++q)
      obs[q] = 0.5f * std::sin(0.1f * static_cast<float>(q + s));
    const fcmnet::StepKey key{0, 1, static_cast<uint64_t>(s)};
    std::fill(per_robot_s.begin(), per_robot_s.end(), 0.0);
    const auto team0 = Clock::now();
    for (int i = 0; i < n; ++i) {
      const auto t0 = Clock::now();
      robots[i].begin(obs.data() + static_cast<size_t>(i) * D, key, false);
      per_robot_s[i] += std::chrono::duration<double>(Clock::now() - t0).count();
    }
    for (int k = 0; k < K; ++k) {
      int r = -1;
      for (int i = 0; i < n; ++i)
        if (robots[i].position(k) == 0) r = i;
      fcmnet::ChannelMessage msg;
      for (int p = 0; p < n && r >= 0; ++p) {
        const auto t0 = Clock::now();
        fcmnet::WireMessage out;
        if (p == 0) {
          out = robots[r].runChannel(k, nullptr);
        } else {
          const std::string why = fcmnet::bridge::validateChannelMessage(msg, n, H, bits, r);
          if (!why.empty()) {
            std::fprintf(stderr, "ros_step_compute: %s\n", why.c_str());
            return 1;
          }
          const fcmnet::WireMessage in = fcmnet::bridge::wireFromChannelMessage(msg);
          out = robots[r].runChannel(k, &in);
        }
        const int next = robots[r].successor(k);
        if (next >= 0) {
          msg = fcmnet::ChannelMessage();
          msg.channel = static_cast<uint8_t>(k);
          msg.sender = static_cast<uint16_t>(r);
          msg.receiver = static_cast<uint16_t>(next);
          msg.position = static_cast<uint8_t>(p + 1);
          fcmnet::bridge::fillChannelPayload(out, msg);
        }
        per_robot_s[r] += std::chrono::duration<double>(Clock::now() - t0).count();
        r = next;
      }
    }
    for (int i = 0; i < n; ++i) {
      const auto t0 = Clock::now();
      const fcmnet::RobotStep::Result res = robots[i].finish(true);
      sink += res.logits[0];
      per_robot_s[i] += std::chrono::duration<double>(Clock::now() - t0).count();
    }
    if (s >= 50) {
      samples.insert(samples.end(), per_robot_s.begin(), per_robot_s.end());
      team_s.push_back(std::chrono::duration<double>(Clock::now() - team0).count());
    }
  }
  const double m = quantile(samples, 0.5), p99 = quantile(samples, 0.99);
  std::printf(
      "robots %d bits %d: one robot's full step (begin + %d cells + finish) median %.2f us "
      "p99 %.2f us; whole team in one thread median %.2f us  (checksum %.3g)\n",
      n, bits, K, 1e6 * m, 1e6 * p99, 1e6 * quantile(team_s, 0.5), sink);
  std::printf(
      "JSON {\"robots\": %d, \"bits\": %d, \"robot_step_median_s\": %.9f, "
      "\"robot_step_p99_s\": %.9f, \"team_median_s\": %.9f}\n",
      n, bits, m, p99, quantile(team_s, 0.5));
  return 0;
}
