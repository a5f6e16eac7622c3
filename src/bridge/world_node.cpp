#include "fcmnet/bridge/world_node.h"

#include <geometry_msgs/TransformStamped.h>
#include <ros/master.h>
#include <rosgraph_msgs/Clock.h>
#include <visualization_msgs/MarkerArray.h>

#include <iostream>
#include <map>
#include <sstream>
#include <thread>

#include "fcmnet/CriticState.h"
#include "fcmnet/EpisodeResult.h"
#include "fcmnet/Observation.h"
#include "fcmnet/RunAnnouncement.h"
#include "fcmnet/WorldStats.h"
#include "fcmnet/bridge/bounded_messages.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/own_messages.h"
#include "fcmnet/bridge/team_queue.h"
#include "fcmnet/bridge/untrusted_text.h"
#include "fcmnet/bridge/world_markers.h"

namespace fcmnet::bridge {

namespace {
std::string robotNs(int i) {
  return "robot_" + std::to_string(i);
}

/// The team's namespace as the robots' teamPrefix spells it: the world's, ending in '/'.
std::string teamNamespace(const std::string& world_ns) {
  return world_ns.empty() || world_ns.back() != '/' ? world_ns + "/" : world_ns;
}

/// Seconds from `a` to `b`.
double secondsBetween(std::chrono::steady_clock::time_point a,
                      std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}
}  // namespace

WorldNode::WorldNode(ros::NodeHandle nh, const WorldNodeOptions& options)
    : nh_(nh),
      opt_(options),
      n_(options.arena.num_agents),
      world_(options.makeWorld()),
      arena_(dynamic_cast<sim::WorldStepper*>(world_.get())),
      smac_(dynamic_cast<train::SmacWorldStepper*>(world_.get())),
      gate_(n_, world_->numActions()),
      policy_steps_(n_) {
  ros::NodeHandle pnh("~");
  // This run (docs/security.md, "Runs"): a fresh nonce, in every tag the world makes and checks.
  opt_.auth.team_namespace = teamNamespace(nh_.getNamespace());
  run_ = newRunIdentity(opt_.auth.team_namespace);
  if (opt_.auth.team_key) gate_.setRun(run_.nonce);
  announceRun();
  clock_pub_ = nh_.advertise<rosgraph_msgs::Clock>("/clock", 1);
  result_pub_ = nh_.advertise<fcmnet::EpisodeResult>("episode_result", 100);
  stats_pub_ = nh_.advertise<fcmnet::WorldStats>("world_stats", 1000);
  marker_pub_ = nh_.advertise<visualization_msgs::MarkerArray>("markers", 10);
  for (int i = 0; i < n_; ++i) {
    ros::NodeHandle rnh(nh_, robotNs(i));
    if (opt_.team_queue) rnh.setCallbackQueue(teamCallbackQueue());
    obs_pub_.push_back(rnh.advertise<fcmnet::Observation>("observation", 10));
    state_pub_.push_back(rnh.advertise<fcmnet::CriticState>("critic_state", 10));
    // One handler for every robot, bound to its index (no copy-pasted callbacks).
    boost::function<void(const ros::MessageEvent<const fcmnet::Action>&)> cb =
        [this, i](const ros::MessageEvent<const fcmnet::Action>& ev) { onAction(i, ev); };
    ros::NodeHandle anh(rnh);
    anh.setCallbackQueue(&inline_queue_);
    // The bounded read (bounded_messages.h): an action from a socket with more logits than an
    // action has is marked oversized at its length, never allocated (size before cost).
    action_sub_.push_back(subscribeBounded<fcmnet::Action>(anh, "action", 10, cb,
                                                           ros::TransportHints().tcpNoDelay()));
    // Policy nodes report which messages flowed into their cells: drawn as links in rviz.
    boost::function<void(const fcmnet::PolicyStep::ConstPtr&)> scb =
        [this, i](const fcmnet::PolicyStep::ConstPtr& m) { onPolicyStep(i, m); };
    policy_step_sub_.push_back(rnh.subscribe<fcmnet::PolicyStep>("fcmnet/step", 10, scb));
  }
  if (opt_.enable_services) {
    reset_srv_ = pnh.advertiseService("reset", &WorldNode::onReset, this);
    pause_srv_ = pnh.advertiseService("pause", &WorldNode::onPause, this);
    ROS_WARN(
        "world: ~enable_services: ~pause and ~reset answer any node on the ROS graph "
        "(docs/security.md)");
  }
  opt_.auth.logStartup("world", "observations, critic states and actions are");
  std::ostringstream pace;
  if (opt_.rate_hz > 0)
    pace << "rate " << opt_.rate_hz << " Hz";
  else if (opt_.max_rate_hz > 0)
    pace << "lockstep, at most " << opt_.max_rate_hz << " Hz";
  else
    pace << "lockstep";
  ROS_INFO("world: %d robots, %s %s, seed %lu, %s, deadline %.3f s", n_,
           smac_ ? "smac map" : "preset", smac_ ? opt_.smac_map.c_str() : opt_.arena.preset.c_str(),
           static_cast<unsigned long>(opt_.seed), pace.str().c_str(), opt_.deadline_s);
}

WorldNode::~WorldNode() {
  // Subscriber::shutdown() waits for a callback of it that is running and drops queued ones.
  for (ros::Subscriber& s : action_sub_) s.shutdown();
  for (ros::Subscriber& s : policy_step_sub_) s.shutdown();
  reset_srv_.shutdown();
  pause_srv_.shutdown();
}

void WorldNode::announceRun() {
  // Latched: a robot that subscribes later (or again, after a restart of this node) gets it.
  run_pub_ = nh_.advertise<fcmnet::RunAnnouncement>("run_announcement", 1, true);
  auto a = boost::make_shared<fcmnet::RunAnnouncement>();
  a->header.stamp = ros::Time::now();
  a->run_nonce = run_.nonce;
  a->team_namespace = run_.team_namespace;
  // The start on the wall clock: a robot adopts only an announcement newer than its run's.
  a->started_ns = static_cast<uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                            std::chrono::system_clock::now().time_since_epoch())
                                            .count());
  if (opt_.auth.team_key) tagRunAnnouncement(*opt_.auth.team_key, *a);
  run_pub_.publish(a);
  if (opt_.auth.team_key)
    ROS_INFO("world: run %016llx of team %s", static_cast<unsigned long long>(run_.nonce),
             run_.team_namespace.c_str());
}

void WorldNode::onAction(int robot, const ros::MessageEvent<const fcmnet::Action>& event) {
  try {
    const fcmnet::Action::ConstPtr msg = event.getConstMessage();
    const fcmnet::Action& a = *msg;
    // team_node: a robot's action object handed over in-process is authentic (own_messages.h).
    const bool own = opt_.auth.team_key && opt_.team_queue && isOwn(msg);
    sim::ActionOffer offer = actionOffer(a, gate_.numActions());
    offer.carries_run = offer.carries_run || own;
    offer.sized = offer.sized && !receivedOversized(msg);  // malformed (rejected_actions)
    std::lock_guard<std::mutex> lock(mutex_);
    const sim::ActionVerdict v = gate_.offer(
        robot, offer, [&] { return authenticAction(opt_.auth, a, own, gate_.numActions()); });
    if (v == sim::ActionVerdict::kUnauthenticated) {
      ROS_WARN_THROTTLE(5.0,
                        "world: dropped unauthenticated action on robot_%d/action (from %s, "
                        "episode %lu step %u)",
                        robot, clipUntrusted(event.getPublisherName()).c_str(),
                        static_cast<unsigned long>(a.episode), a.step);
      return;
    }
    if (v != sim::ActionVerdict::kAccepted) {
      ROS_WARN_THROTTLE(5.0,
                        "world: dropped action on robot_%d/action (robot %u, action %u, episode "
                        "%lu step %u; waiting for %s%s)",
                        robot, a.robot, a.action, static_cast<unsigned long>(a.episode), a.step,
                        gate_.isOpen() ? ("episode " + std::to_string(gate_.episode()) + " step " +
                                          std::to_string(gate_.step()))
                                             .c_str()
                                       : "no step",
                        v == sim::ActionVerdict::kRepeat     ? "; a repeat"
                        : v == sim::ActionVerdict::kOtherRun ? "; of another run"
                        : v == sim::ActionVerdict::kTooFar   ? "; beyond the step window"
                                                             : "");
      return;
    }
    if (gate_.complete()) cv_.notify_all();
  } catch (const std::exception& e) {
    ROS_ERROR_THROTTLE(5.0, "world: error handling an action of robot %d: %s", robot, e.what());
  }
}

void WorldNode::onPolicyStep(int robot, const fcmnet::PolicyStep::ConstPtr& msg) {
  if (msg->robot != robot || msg->status.size() != msg->predecessor.size()) return;
  std::lock_guard<std::mutex> lock(mutex_);
  policy_steps_[robot] = msg;
}

bool WorldNode::onReset(std_srvs::Empty::Request&, std_srvs::Empty::Response&) {
  std::lock_guard<std::mutex> lock(mutex_);
  reset_requested_ = true;
  cv_.notify_all();
  return true;
}

bool WorldNode::onPause(std_srvs::SetBool::Request& req, std_srvs::SetBool::Response& res) {
  std::lock_guard<std::mutex> lock(mutex_);
  paused_ = req.data;
  res.success = true;
  res.message = paused_ ? "paused" : "running";
  cv_.notify_all();
  return true;
}

namespace {
/// Subscribers registered at the master per topic (resolved names).
std::map<std::string, size_t> registeredSubscribers() {
  std::map<std::string, size_t> out;
  XmlRpc::XmlRpcValue args, result, payload;
  args[0] = ros::this_node::getName();
  if (!ros::master::execute("getSystemState", args, result, payload, false)) return out;
  if (payload.getType() != XmlRpc::XmlRpcValue::TypeArray || payload.size() < 2) return out;
  XmlRpc::XmlRpcValue& subs = payload[1];
  for (int t = 0; t < subs.size(); ++t)
    out[static_cast<std::string>(subs[t][0])] = static_cast<size_t>(subs[t][1].size());
  return out;
}
}  // namespace

void WorldNode::waitForRobots() {
  // A robot is ready when its action publisher is connected to us and every subscriber registered
  // on its observation / critic state topics is connected (controllers subscribe before they
  // advertise their action, so the first observation is not lost to connection set-up).
  const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(opt_.wait_for_robots_s);
  while (ros::ok() && ros::WallTime::now() < until) {
    const auto registered = registeredSubscribers();
    auto connected = [&](const ros::Publisher& p) {
      auto it = registered.find(p.getTopic());
      return it == registered.end() || p.getNumSubscribers() >= it->second;
    };
    bool all = true;
    for (int i = 0; i < n_; ++i)
      all = all && action_sub_[i].getNumPublishers() > 0 &&
            (obs_pub_[i].getNumSubscribers() > 0 || state_pub_[i].getNumSubscribers() > 0) &&
            connected(obs_pub_[i]) && connected(state_pub_[i]);
    // A recorder of world_stats that registered before us gets every step, too (lockstep runs
    // thousands of steps a second: it would miss the first ones while its link comes up).
    all = all && connected(stats_pub_);
    // Robots with a key subscribe to the run before their observations: they have it by now.
    all = all && connected(run_pub_);
    if (all) {
      ROS_INFO("world: all %d robots connected", n_);
      return;
    }
    ros::WallDuration(0.02).sleep();
  }
  for (int i = 0; i < n_; ++i)
    if (action_sub_[i].getNumPublishers() == 0)
      ROS_WARN("world: no publisher on robot_%d/action after %.1f s; its actions will be no-ops", i,
               opt_.wait_for_robots_s);
}

void WorldNode::publishStep() {
  if (smac_) return publishSmacStep();
  const ros::Time stamp(world_->simTime());
  // In team_node the robots stamp their messages in this process: give them this step's time now,
  // not when roscpp's own /clock subscription gets round to it.
  if (opt_.team_queue && ros::Time::isSimTime()) ros::Time::setNow(stamp);
  // Observations and critic states start the step (the policies act on the former, the oracle
  // robots on the latter); what only observers read (clock, tf, markers) follows in
  // publishForObservers(), once the actions are in: it is off the step's critical path.
  // team_node: the robots in it recognise the world's objects; tags only for a reader outside
  // the process (own_messages.h). Critic states are read by oracle robots, in processes of their
  // own (team_node has none): an in-process reader would get them untagged and would have to
  // recognise them (isOwn) to take them.
  const bool own = opt_.team_queue && opt_.auth.team_key;
  const sim::Arena& arena = arena_->arena();
  // With a key every tag names this run (without one the messages stay as they were: run 0).
  const uint64_t run = opt_.auth.team_key ? run_.nonce : 0;
  const std::string& ns = opt_.auth.team_namespace;
  for (int i = 0; i < n_; ++i) {
    auto obs = makeMessage<fcmnet::Observation>(own);
    fillObservation(arena, i, stamp, opt_.world_frame, *obs);
    obs->run_nonce = run;
    publishTeamMessage(
        obs_pub_[i], obs, opt_.auth.team_key, own,
        [&ns](const TeamKey& k, fcmnet::Observation& m) { tagObservation(k, m, ns); });
  }
  for (int i = 0; i < n_; ++i) {
    auto st = boost::make_shared<fcmnet::CriticState>();
    fillCriticState(arena, i, stamp, opt_.world_frame, *st);
    st->run_nonce = run;
    publishTeamMessage(
        state_pub_[i], st, opt_.auth.team_key, own,
        [&ns](const TeamKey& k, fcmnet::CriticState& m) { tagCriticState(k, m, ns); });
  }
}

void WorldNode::publishForObservers() {
  const ros::Time stamp(world_->simTime());
  rosgraph_msgs::Clock clock;
  clock.clock = stamp;
  clock_pub_.publish(clock);
  if (smac_) return publishSmacObservers(stamp);
  const sim::Arena& arena = arena_->arena();
  std::vector<geometry_msgs::TransformStamped> tfs;
  tfs.reserve(2 * n_);
  for (int i = 0; i < n_; ++i) {
    tfs.push_back(
        makeTransform(opt_.world_frame, robotNs(i) + "/base_link", arena.position(i), stamp));
    tfs.push_back(makeTransform(opt_.world_frame, robotNs(i) + "/goal", arena.goal(i), stamp));
  }
  tf_.sendTransform(tfs);
  if (opt_.publish_markers && marker_pub_.getNumSubscribers() > 0) {
    // rviz cannot draw thousands of frames a second (lockstep runs that fast): throttle markers.
    const Clock::time_point now = Clock::now();
    if (opt_.marker_rate_hz <= 0 ||
        secondsBetween(last_markers_, now) >= 1.0 / opt_.marker_rate_hz) {
      last_markers_ = now;
      std::vector<fcmnet::PolicyStep::ConstPtr> reports;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        reports = policy_steps_;
      }
      marker_pub_.publish(worldMarkers(arena_->snapshot(), reports, opt_.world_frame, stamp));
    }
  }
}

void WorldNode::publishEpisodeEnd(const sim::EpisodeEnd& e) {
  fcmnet::EpisodeResult r;
  r.header.stamp = ros::Time(e.sim_time_s);
  r.header.frame_id = opt_.world_frame;
  r.episode = e.episode;
  r.length = e.length;
  r.success = e.success;
  r.returns.assign(e.returns.begin(), e.returns.end());
  r.missed_actions = e.missed_actions;
  r.wall_time_s = e.wall_time_s;
  result_pub_.publish(r);
  ROS_INFO("world: episode %lu %s after %u steps (missed actions %u)",
           static_cast<unsigned long>(e.episode), e.success ? "solved" : "ended", e.length,
           e.missed_actions);
}

void WorldNode::publishStats(const sim::StepOutcome& step, double wait_s) {
  fcmnet::WorldStats stats;
  stats.header.stamp = ros::Time(step.sim_time_s);
  stats.episode = step.episode;
  stats.step = step.step;
  stats.total_steps = step.total_steps;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stats.missed_actions = gate_.counters().missed;
    stats.rejected_actions = gate_.counters().rejected;
    stats.unauthenticated_actions = gate_.counters().unauthenticated;
    stats.other_run_actions = gate_.counters().other_run;
    stats.future_actions = gate_.counters().future;
  }
  stats.last_step_wait_s = wait_s;
  stats.episodes_done = world_->episodesDone();
  stats.successes = world_->successes();
  stats_pub_.publish(stats);
}

bool WorldNode::prepareStep() {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait_for(lock, std::chrono::milliseconds(100), [&] { return !paused_ || !ros::ok(); });
  if (paused_) return false;
  if (reset_requested_) {
    reset_requested_ = false;
    lock.unlock();
    if (auto e = world_->reset(Clock::now())) publishEpisodeEnd(*e);
    lock.lock();
  }
  gate_.open(world_->currentEpisode(), world_->currentStep());
  return true;
}

void WorldNode::run() {
  waitForRobots();
  world_->start(Clock::now());
  std::unique_ptr<TeamQueueDriver> driver;
  if (opt_.team_queue) driver = std::make_unique<TeamQueueDriver>();
  std::vector<int> actions;
  while (ros::ok()) {
    if (!prepareStep()) continue;  // paused
    const Clock::time_point t0 = Clock::now();
    publishStep();
    uint32_t missed = 0;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      gate_.setDeadline(world_->actionDeadline(Clock::now()));
      if (driver) {
        // team_node: this thread runs the robots' callbacks itself until the actions are in.
        lock.unlock();
        driver->run(
            [&] {
              std::lock_guard<std::mutex> l(mutex_);
              return gate_.due(Clock::now()) || !ros::ok();
            },
            ros::WallDuration(world_->actionWaitS()));
        lock.lock();
      } else {
        cv_.wait_until(lock, gate_.deadline(), [&] { return gate_.complete() || !ros::ok(); });
      }
      // Anything arriving from now on is for a finished step.
      missed = gate_.close(actions, world_->missingAction());
    }
    const double wait_s = secondsBetween(t0, Clock::now());
    if (!ros::ok()) break;
    publishForObservers();  // this step's state, before the arena moves on
    const sim::StepOutcome step = world_->step(actions, missed, Clock::now());
    if (step.ended) publishEpisodeEnd(*step.ended);
    publishStats(step, wait_s);
    if (world_->finished()) break;
    const Clock::time_point next = world_->nextStepAt(t0, Clock::now());
    std::this_thread::sleep_until(next);
  }
}

std::string WorldNode::summaryJson() const {
  sim::ActionGate::Counters counters;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    counters = gate_.counters();
  }
  return world_->summaryJson(counters);
}

int runWorldNode(ros::NodeHandle& nh, ros::NodeHandle& pnh) {
  ParamReader params(pnh);
  WorldNode node(nh, WorldNodeOptions::fromParams(params));
  ros::AsyncSpinner spinner(2);
  spinner.start();
  node.run();
  std::cout << "fcmnet world summary: " << node.summaryJson() << std::endl;
  ROS_INFO("world: summary %s", node.summaryJson().c_str());
  return 0;
}

}  // namespace fcmnet::bridge
