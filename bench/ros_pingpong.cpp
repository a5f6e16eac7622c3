// ros_pingpong: the TCPROS hop floor on loopback (docs/design.md §7, §8). Two nodes in two
// processes (this binary spawns itself with the role `pong`) bounce an fcmnet/ChannelMessage back
// and forth N times, each side republishing from its subscriber callback (as policy_node forwards
// (h, c)), and the ping side prints median and p99 of the round trip, of the one-way time (round
// trip / 2) and of the directly measured pong -> ping time (both processes read the same
// CLOCK_MONOTONIC).
//
// Payloads: `real` = 64 + 64 floats (the FCMNet (h, c) message), `tiny` = 3 bytes of bits (a
// binarized 20-bit message); each with and without TCP_NODELAY on both subscribers. Also the
// on-CPU time of both processes (all threads) per one-way message.
//
//   ros_pingpong [--n N] [--warmup W] [--hidden H] [--only real_nd|real_d|tiny_nd|tiny_d]
//                [--inline | --in-process]
//
// --inline: both sides run their subscription callbacks directly in roscpp's poll thread (a
// callback queue that calls at once) instead of a spinner thread: one thread hand-off less per
// message.
// --in-process: ping and pong in this one process, both on the team queue (team_queue.h), as the
// robots of team_node: roscpp's intra-process link (a shared pointer, no serialization, no socket)
// and one thread; the hop of the single-process team. CPU per message is this process's.
//
// Needs a running master (ROS_MASTER_URI). Output: one human-readable line and one `JSON {...}`
// line per configuration.
#include <dirent.h>
#include <ros/callback_queue_interface.h>
#include <ros/ros.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "bench_util.h"
#include "fcmnet/ChannelMessage.h"
#include "fcmnet/bridge/team_queue.h"

namespace {

using Clock = std::chrono::steady_clock;
using fcmnet::bench::quantile;

struct Config {
  std::string name;
  bool real;
  bool nodelay;
};

const std::vector<Config> kConfigs = {{"real_nd", true, true},
                                      {"real_d", true, false},
                                      {"tiny_nd", false, true},
                                      {"tiny_d", false, false}};

ros::Time monoStamp() {
  const auto ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
  ros::Time t;
  t.fromNSec(static_cast<uint64_t>(ns));
  return t;
}

double secondsSinceStamp(const ros::Time& stamp) {
  const auto ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now().time_since_epoch()).count();
  return (static_cast<double>(ns) - static_cast<double>(stamp.toNSec())) * 1e-9;
}

/// On-CPU time of every thread of a process [s] (/proc/<pid>/task/*/schedstat).
double processCpuSeconds(pid_t pid) {
  const std::string dir = "/proc/" + std::to_string(pid) + "/task";
  DIR* d = opendir(dir.c_str());
  if (!d) return 0.0;
  double total = 0.0;
  while (dirent* e = readdir(d)) {
    if (e->d_name[0] == '.') continue;
    std::ifstream f(dir + "/" + e->d_name + "/schedstat");
    double ns = 0.0;
    if (f >> ns) total += ns * 1e-9;
  }
  closedir(d);
  return total;
}

pid_t g_pong_pid = 0;

ros::TransportHints hints(bool nodelay) {
  return nodelay ? ros::TransportHints().tcpNoDelay() : ros::TransportHints();
}

/// --inline: a callback queue that runs each subscription callback at once in the thread that
/// queues it (roscpp's poll thread, which read the message), instead of handing it to a spinner.
class InlineCallbackQueue : public ros::CallbackQueueInterface {
 public:
  void addCallback(const ros::CallbackInterfacePtr& cb, uint64_t) override {
    while (cb->call() == ros::CallbackInterface::TryAgain) std::this_thread::yield();
  }
  void removeByID(uint64_t) override {}
};
InlineCallbackQueue g_inline_queue;
bool g_inline = false;
bool g_in_process = false;

ros::CallbackQueueInterface* callbackQueue() {
  if (g_in_process) return fcmnet::bridge::teamCallbackQueue();
  return g_inline ? &g_inline_queue : nullptr;
}

template <class M>
ros::Subscriber subscribe(ros::NodeHandle& nh, const std::string& topic,
                          const boost::function<void(const boost::shared_ptr<M const>&)>& cb,
                          bool nodelay) {
  ros::SubscribeOptions ops =
      ros::SubscribeOptions::create<M>(topic, 10, cb, ros::VoidPtr(), callbackQueue());
  ops.transport_hints = hints(nodelay);
  return nh.subscribe(ops);
}

// ---- pong: echo every ping on the matching pong topic, stamped with its send time. ----
struct Pong {
  std::vector<ros::Publisher> pubs;
  std::vector<ros::Subscriber> subs;
};

void startPong(Pong& pong) {
  ros::NodeHandle nh("pingpong");
  std::vector<ros::Publisher>& pubs = pong.pubs;
  std::vector<ros::Subscriber>& subs = pong.subs;
  pubs.reserve(kConfigs.size());
  for (size_t i = 0; i < kConfigs.size(); ++i)
    pubs.push_back(nh.advertise<fcmnet::ChannelMessage>("pong_" + kConfigs[i].name, 10));
  for (size_t i = 0; i < kConfigs.size(); ++i) {
    ros::Publisher* pub = &pubs[i];
    boost::function<void(const fcmnet::ChannelMessage::ConstPtr&)> cb =
        [pub](const fcmnet::ChannelMessage::ConstPtr& m) {
          auto out = boost::make_shared<fcmnet::ChannelMessage>(*m);
          out->header.stamp = monoStamp();
          pub->publish(out);
        };
    subs.push_back(
        subscribe<fcmnet::ChannelMessage>(nh, "ping_" + kConfigs[i].name, cb, kConfigs[i].nodelay));
  }
}

int runPong() {
  Pong pong;
  startPong(pong);
  ros::spin();
  return 0;
}

// ---- ping: callback-driven ping-pong, timing in the callback. ----
struct Run {
  std::mutex mutex;
  std::condition_variable cv;
  ros::Publisher pub;
  fcmnet::ChannelMessage::Ptr msg;
  int total = 0, done = 0, warmup = 0;
  Clock::time_point t_send;
  double cpu0 = 0.0;  // both processes' CPU when the timed round trips start
  std::vector<double> rtt, back;

  void send() {
    t_send = Clock::now();
    msg->header.seq = static_cast<uint32_t>(done);
    msg->header.stamp = monoStamp();
    auto copy = boost::make_shared<fcmnet::ChannelMessage>(*msg);
    pub.publish(copy);
  }
  void onPong(const fcmnet::ChannelMessage::ConstPtr& m) {
    const auto now = Clock::now();
    const double back_s = secondsSinceStamp(m->header.stamp);
    std::lock_guard<std::mutex> lock(mutex);
    if (static_cast<int>(m->header.seq) != done) return;  // not the one in flight
    if (done == warmup) cpu0 = processCpuSeconds(getpid()) + processCpuSeconds(g_pong_pid);
    if (done >= warmup) {
      rtt.push_back(std::chrono::duration<double>(now - t_send).count());
      back.push_back(back_s);
    }
    ++done;
    if (done < total)
      send();
    else
      cv.notify_all();
  }
};

int runPing(int n, int warmup, int hidden, const std::string& only) {
  ros::NodeHandle nh("pingpong");
  ros::AsyncSpinner spinner(1);  // one callback thread, like ros::spin() in policy_node
  spinner.start();
  for (const Config& cfg : kConfigs) {
    if (!only.empty() && only != cfg.name) continue;
    Run run;
    run.total = warmup + n;
    run.warmup = warmup;
    run.msg = boost::make_shared<fcmnet::ChannelMessage>();
    run.msg->episode = 1;
    run.msg->step = 2;
    run.msg->channel = 0;
    run.msg->sender = 0;
    run.msg->receiver = 1;
    run.msg->position = 1;
    if (cfg.real) {
      run.msg->h.assign(hidden, 0.25f);
      run.msg->c.assign(hidden, -0.5f);
    } else {
      run.msg->bits = {0x5a, 0xa5, 0x0f};
    }
    const uint32_t bytes = ros::serialization::serializationLength(*run.msg);
    run.pub = nh.advertise<fcmnet::ChannelMessage>("ping_" + cfg.name, 10);
    boost::function<void(const fcmnet::ChannelMessage::ConstPtr&)> on_pong =
        [&run](const fcmnet::ChannelMessage::ConstPtr& m) { run.onPong(m); };
    ros::Subscriber sub =
        subscribe<fcmnet::ChannelMessage>(nh, "pong_" + cfg.name, on_pong, cfg.nodelay);
    const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(20.0);
    while (ros::ok() && (run.pub.getNumSubscribers() == 0 || sub.getNumPublishers() == 0)) {
      if (ros::WallTime::now() > until) {
        std::fprintf(stderr, "ros_pingpong: %s: the pong node did not connect\n", cfg.name.c_str());
        return 1;
      }
      ros::WallDuration(0.01).sleep();
    }
    ros::WallDuration(0.2).sleep();  // both directions' links up (the pong's publisher side too)
    bool ok;
    {
      std::unique_lock<std::mutex> lock(run.mutex);
      run.send();
      ok = run.cv.wait_for(lock, std::chrono::seconds(60), [&] { return run.done >= run.total; });
    }
    if (!ok) {
      std::fprintf(stderr, "ros_pingpong: %s: timed out after %d of %d round trips\n",
                   cfg.name.c_str(), run.done, run.total);
      return 1;
    }
    // CPU of both processes per one-way message (send + receive + callback), over the timed part.
    const double msg_cpu =
        (processCpuSeconds(getpid()) + processCpuSeconds(g_pong_pid) - run.cpu0) / (2.0 * n);
    std::vector<double> oneway(run.rtt);
    for (double& x : oneway) x *= 0.5;
    const double rtt50 = quantile(run.rtt, 0.5), rtt99 = quantile(run.rtt, 0.99);
    const double ow50 = quantile(oneway, 0.5), ow99 = quantile(oneway, 0.99);
    const double bk50 = quantile(run.back, 0.5), bk99 = quantile(run.back, 0.99);
    std::printf(
        "%-8s payload %-4s tcp_nodelay %-3s msg %4u B (+4 B TCPROS length)  N %d:  round trip "
        "median %7.1f us p99 %7.1f us | one way (rtt/2) median %6.1f us p99 %7.1f us | pong->ping "
        "measured median %6.1f us p99 %7.1f us | CPU per message %5.1f us\n",
        cfg.name.c_str(), cfg.real ? "real" : "tiny", cfg.nodelay ? "on" : "off", bytes, n,
        1e6 * rtt50, 1e6 * rtt99, 1e6 * ow50, 1e6 * ow99, 1e6 * bk50, 1e6 * bk99, 1e6 * msg_cpu);
    std::printf(
        "JSON {\"config\": \"%s\", \"payload\": \"%s\", \"nodelay\": %s, \"msg_bytes\": %u, \"n\": "
        "%d, \"rtt_median_s\": %.9f, \"rtt_p99_s\": %.9f, \"oneway_median_s\": %.9f, "
        "\"oneway_p99_s\": %.9f, \"back_median_s\": %.9f, \"back_p99_s\": %.9f, "
        "\"msg_cpu_s\": %.9f}\n",
        cfg.name.c_str(), cfg.real ? "real" : "tiny", cfg.nodelay ? "true" : "false", bytes, n,
        rtt50, rtt99, ow50, ow99, bk50, bk99, msg_cpu);
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const bool pong = argc > 1 && std::strcmp(argv[1], "pong") == 0;
  int n = 2000, warmup = 200, hidden = 64;
  std::string only;
  for (int a = 1; a < argc; ++a) {
    const std::string s = argv[a];
    auto next = [&]() -> std::string {
      if (a + 1 >= argc) {
        std::fprintf(stderr, "ros_pingpong: %s needs a value\n", s.c_str());
        std::exit(2);
      }
      return argv[++a];
    };
    if (s == "--n")
      n = std::max(1, std::atoi(next().c_str()));
    else if (s == "--warmup")
      warmup = std::max(0, std::atoi(next().c_str()));
    else if (s == "--hidden")
      hidden = std::max(1, std::atoi(next().c_str()));
    else if (s == "--only")
      only = next();
    else if (s == "--inline")
      g_inline = true;
    else if (s == "--in-process")
      g_in_process = true;
  }
  if (g_in_process) {
    ros::init(argc, argv, "ros_pingpong_ping");
    if (!ros::master::check()) {
      std::fprintf(stderr, "ros_pingpong: no master at %s\n", ros::master::getURI().c_str());
      return 1;
    }
    Pong pong;  // g_pong_pid stays 0: the CPU per message is this process's alone
    startPong(pong);
    const int rc = runPing(n, warmup, hidden, only);
    ros::shutdown();
    return rc;
  }
  if (pong) {
    ros::init(argc, argv, "ros_pingpong_pong");  // SIGINT: ros's handler shuts the node down
    return runPong();
  }
  // Spawn the pong process before ros::init (no threads to worry about across fork()).
  const pid_t child = fork();
  if (child < 0) {
    std::perror("fork");
    return 1;
  }
  if (child == 0) {
    char self[] = "/proc/self/exe";
    char role[] = "pong";
    char inl[] = "--inline";
    char* args[] = {self, role, g_inline ? inl : nullptr, nullptr};
    execv(self, args);
    std::perror("execv");
    _exit(127);
  }
  g_pong_pid = child;
  ros::init(argc, argv, "ros_pingpong_ping");
  int rc = 1;
  if (ros::master::check())
    rc = runPing(n, warmup, hidden, only);
  else
    std::fprintf(stderr, "ros_pingpong: no master at %s\n", ros::master::getURI().c_str());
  kill(child, SIGINT);
  int status = 0;
  for (int i = 0; i < 100; ++i) {
    if (waitpid(child, &status, WNOHANG) == child) return rc;
    usleep(20000);
  }
  kill(child, SIGKILL);
  waitpid(child, &status, 0);
  return rc;
}
