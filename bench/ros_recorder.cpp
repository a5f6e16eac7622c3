// ros_recorder: records a running team's control-step timing for bench/bench_ros_latency.
// Subscribes to world_stats (the world's last_step_wait_s: observations published -> last action
// in) and robot_<i>/fcmnet/step (each policy node's latency and counters) and writes them as CSV
// when the world stops publishing, after --count world steps, or at --timeout.
//
//   ros_recorder --robots N --out PREFIX [--count C] [--timeout S] [--policy 0|1]
//
// --policy 0 subscribes to world_stats only: every subscription adds messages (CPU) to the step
// being measured.
//
// Writes PREFIX_world.csv (total_steps, episode, step, last_step_wait_s, receive time t_mono_s) and
// PREFIX_policy.csv (robot, episode, step, latency_s, steps, messages_sent, messages_received,
// bytes_sent, lost_deadline, lost_injected, dropped_stale, steps_abandoned). Prints `ready` once
// subscribed.
#include <ros/ros.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <string>
#include <vector>

#include "fcmnet/PolicyStep.h"
#include "fcmnet/WorldStats.h"

namespace {

struct WorldRow {
  uint64_t total_steps, episode;
  uint32_t step;
  double wait_s;
  double t_mono;  // receive time, CLOCK_MONOTONIC [s]
};
struct PolicyRow {
  int robot;
  uint64_t episode;
  uint32_t step;
  double latency_s;
  uint64_t steps, sent, received, bytes, lost_deadline, lost_injected, stale, abandoned;
};

std::mutex g_mutex;
std::vector<WorldRow> g_world;
std::vector<PolicyRow> g_policy;
ros::WallTime g_last_msg;

}  // namespace

int main(int argc, char** argv) {
  ros::init(argc, argv, "ros_recorder", ros::init_options::AnonymousName);
  int robots = 5;
  size_t count = 100000;
  double timeout_s = 120.0;
  std::string out = "ros_latency";
  bool policy = true;
  for (int a = 1; a + 1 < argc; a += 2) {
    const std::string k = argv[a], v = argv[a + 1];
    if (k == "--robots")
      robots = std::atoi(v.c_str());
    else if (k == "--count")
      count = static_cast<size_t>(std::atol(v.c_str()));
    else if (k == "--timeout")
      timeout_s = std::atof(v.c_str());
    else if (k == "--out")
      out = v;
    else if (k == "--policy")
      policy = v != "0";
  }
  ros::NodeHandle nh("/");
  g_world.reserve(count + 16);
  g_policy.reserve((count + 16) * robots);
  boost::function<void(const fcmnet::WorldStats::ConstPtr&)> on_world =
      [](const fcmnet::WorldStats::ConstPtr& m) {
        std::lock_guard<std::mutex> lock(g_mutex);
        const double t =
            std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
                .count();
        g_world.push_back({m->total_steps, m->episode, m->step, m->last_step_wait_s, t});
        g_last_msg = ros::WallTime::now();
      };
  boost::function<void(const fcmnet::PolicyStep::ConstPtr&)> on_policy =
      [](const fcmnet::PolicyStep::ConstPtr& m) {
        std::lock_guard<std::mutex> lock(g_mutex);
        g_policy.push_back({m->robot, m->episode, m->step, m->latency_s, m->steps, m->messages_sent,
                            m->messages_received, m->bytes_sent, m->lost_deadline, m->lost_injected,
                            m->dropped_stale, m->steps_abandoned});
      };
  ros::Subscriber ws = nh.subscribe<fcmnet::WorldStats>("world_stats", 10000, on_world);
  std::vector<ros::Subscriber> ps;
  for (int i = 0; i < robots && policy; ++i)
    ps.push_back(nh.subscribe<fcmnet::PolicyStep>("robot_" + std::to_string(i) + "/fcmnet/step",
                                                  10000, on_policy));
  ros::AsyncSpinner spinner(1);
  spinner.start();
  std::printf("ready\n");
  std::fflush(stdout);
  const ros::WallTime start = ros::WallTime::now();
  bool seen = false;
  while (ros::ok()) {
    ros::WallDuration(0.05).sleep();
    std::lock_guard<std::mutex> lock(g_mutex);
    if (g_world.size() >= count) break;
    if (!g_world.empty()) seen = true;
    // The world exits after its episodes: its publisher goes away.
    if (seen && ws.getNumPublishers() == 0) break;
    if (seen && (ros::WallTime::now() - g_last_msg).toSec() > 5.0) break;
    if ((ros::WallTime::now() - start).toSec() > timeout_s) break;
  }
  ros::WallDuration(0.2).sleep();  // the last policy steps
  spinner.stop();
  std::lock_guard<std::mutex> lock(g_mutex);
  FILE* f = std::fopen((out + "_world.csv").c_str(), "w");
  if (!f) return 1;
  std::fprintf(f, "total_steps,episode,step,last_step_wait_s,t_mono_s\n");
  for (const auto& r : g_world)
    std::fprintf(f, "%lu,%lu,%u,%.9f,%.6f\n", static_cast<unsigned long>(r.total_steps),
                 static_cast<unsigned long>(r.episode), r.step, r.wait_s, r.t_mono);
  std::fclose(f);
  f = std::fopen((out + "_policy.csv").c_str(), "w");
  if (!f) return 1;
  std::fprintf(f,
               "robot,episode,step,latency_s,steps,messages_sent,messages_received,bytes_sent,"
               "lost_deadline,lost_injected,dropped_stale,steps_abandoned\n");
  for (const auto& r : g_policy)
    std::fprintf(f, "%d,%lu,%u,%.9f,%lu,%lu,%lu,%lu,%lu,%lu,%lu,%lu\n", r.robot,
                 static_cast<unsigned long>(r.episode), r.step, r.latency_s,
                 static_cast<unsigned long>(r.steps), static_cast<unsigned long>(r.sent),
                 static_cast<unsigned long>(r.received), static_cast<unsigned long>(r.bytes),
                 static_cast<unsigned long>(r.lost_deadline),
                 static_cast<unsigned long>(r.lost_injected), static_cast<unsigned long>(r.stale),
                 static_cast<unsigned long>(r.abandoned));
  std::fclose(f);
  std::printf("recorded %zu world steps, %zu policy steps\n", g_world.size(), g_policy.size());
  return 0;
}
