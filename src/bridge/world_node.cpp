#include "fcmnet/bridge/world_node.h"

#include <geometry_msgs/TransformStamped.h>
#include <ros/master.h>
#include <rosgraph_msgs/Clock.h>
#include <visualization_msgs/MarkerArray.h>

#include <cmath>
#include <map>
#include <sstream>

#include "fcmnet/CriticState.h"
#include "fcmnet/EpisodeResult.h"
#include "fcmnet/Observation.h"
#include "fcmnet/WorldStats.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/own_messages.h"
#include "fcmnet/bridge/team_queue.h"
#include "fcmnet/bridge/untrusted_text.h"

namespace fcmnet::bridge {

const ParamTable<WorldNodeOptions>& WorldNodeOptions::paramTable() {
  static const ParamTable<WorldNodeOptions> table = [] {
    ParamTable<WorldNodeOptions> t;
    t.integer("robots", FCMNET_PARAM_FIELD(arena.num_agents), 2, 16, "team size n");
    t.choice("preset", FCMNET_PARAM_FIELD(arena.preset), {"reference", "bullet_contacts"},
             "arena preset");
    t.integer("max_steps", FCMNET_PARAM_FIELD(arena.max_steps), 1, 1000000,
              "episode time limit [steps]");
    t.real("success_radius_m", FCMNET_PARAM_FIELD(arena.success_radius_m), 1e-3, 10.0,
           "success when every robot is this close to its goal [m]");
    t.real("goal_teleport_prob", FCMNET_PARAM_FIELD(arena.goal_teleport_prob), 0.0, 1.0,
           "per goal and step");
    t.boolean("walls", FCMNET_PARAM_FIELD(arena.walls), "bullet_contacts only: static walls");
    t.integer("seed", FCMNET_PARAM_FIELD(seed), 0, INT32_MAX, "arena seed");
    t.real("rate_hz", FCMNET_PARAM_FIELD(rate_hz), 0.0, 10000.0,
           "0: lockstep; else a fixed control rate [Hz]");
    t.real("max_rate_hz", FCMNET_PARAM_FIELD(max_rate_hz), 0.0, 100000.0,
           "lockstep only: start a step at most this often, wall clock (0: no cap) [Hz]");
    t.real("deadline_s", FCMNET_PARAM_FIELD(deadline_s), 1e-4, 60.0,
           "wait at most this long for a step's actions [s]");
    t.real("wait_for_robots_s", FCMNET_PARAM_FIELD(wait_for_robots_s), 0.0, 600.0,
           "at start, wait this long for all robots to connect [s]");
    t.integer("max_episodes", FCMNET_PARAM_FIELD(max_episodes), 0, INT32_MAX,
              "exit after this many episodes (0: forever)");
    t.string("world_frame", FCMNET_PARAM_FIELD(world_frame), "fixed frame (not empty)");
    t.boolean("publish_markers", FCMNET_PARAM_FIELD(publish_markers), "markers for rviz");
    t.real("marker_rate_hz", FCMNET_PARAM_FIELD(marker_rate_hz), 0.0, 10000.0,
           "markers at most this often, wall clock (0: every step) [Hz]");
    teamAuthParamRows(t, FCMNET_PARAM_FIELD(auth));
    t.boolean("enable_services", FCMNET_PARAM_FIELD(enable_services),
              "offer ~pause and ~reset (unauthenticated)");
    return t;
  }();
  return table;
}

namespace {
// The rules across world_node's parameters.

void checkWorldFrame(const WorldNodeOptions& o) {
  if (o.world_frame.empty())
    throw std::invalid_argument("parameter ~world_frame must not be empty");
}

/// A fixed rate already paces the world; the cap is for lockstep.
void checkRateCap(ParamReader& p, const WorldNodeOptions& o) {
  if (o.rate_hz > 0 && o.max_rate_hz > 0)
    p.fail(
        "max_rate_hz", WorldNodeOptions::paramTable().row("max_rate_hz").value(o),
        "0 when ~rate_hz is set (a fixed rate already paces the world; the cap is for lockstep)");
}
}  // namespace

WorldNodeOptions WorldNodeOptions::fromParams(ParamReader& p) {
  WorldNodeOptions o;
  paramTable().read(p, o);
  checkWorldFrame(o);
  o.auth.check(p);
  p.finish();
  checkRateCap(p, o);
  o.arena.validate();
  return o;
}

namespace {
std::string robotNs(int i) {
  return "robot_" + std::to_string(i);
}
}  // namespace

WorldNode::WorldNode(ros::NodeHandle nh, const WorldNodeOptions& options)
    : nh_(nh),
      opt_(options),
      n_(options.arena.num_agents),
      arena_(options.arena, options.seed),
      actions_(n_, -1),
      missed_(n_, 0),
      rejected_(n_, 0),
      unauthenticated_(n_, 0),
      policy_steps_(n_),
      returns_(n_, 0.0) {
  ros::NodeHandle pnh("~");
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
    action_sub_.push_back(anh.subscribe<fcmnet::Action>("action", 10, cb, ros::VoidConstPtr(),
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
  ROS_INFO("world: %d robots, preset %s, seed %lu, %s, deadline %.3f s", n_,
           opt_.arena.preset.c_str(), static_cast<unsigned long>(opt_.seed), pace.str().c_str(),
           opt_.deadline_s);
}

WorldNode::~WorldNode() {
  // Subscriber::shutdown() waits for a callback of it that is running and drops queued ones.
  for (ros::Subscriber& s : action_sub_) s.shutdown();
  for (ros::Subscriber& s : policy_step_sub_) s.shutdown();
  reset_srv_.shutdown();
  pause_srv_.shutdown();
}

void WorldNode::onAction(int robot, const ros::MessageEvent<const fcmnet::Action>& event) {
  try {
    const fcmnet::Action::ConstPtr msg = event.getConstMessage();
    const fcmnet::Action& a = *msg;
    // team_node: a robot's action object handed over in-process is authentic (own_messages.h).
    const bool own = opt_.auth.team_key && opt_.team_queue && isOwn(msg);
    std::lock_guard<std::mutex> lock(mutex_);
    const ActionVerdict v =
        checkWorldAction(a, robot, wait_episode_, wait_step_, actions_[robot] >= 0, opt_.auth, own);
    if (v == ActionVerdict::kUnauthenticated) {
      ++unauthenticated_[robot];
      ROS_WARN_THROTTLE(5.0,
                        "world: dropped unauthenticated action on robot_%d/action (from %s, "
                        "episode %lu step %u)",
                        robot, clipUntrusted(event.getPublisherName()).c_str(),
                        static_cast<unsigned long>(a.episode), a.step);
      return;
    }
    if (v != ActionVerdict::kAccepted) {
      ++rejected_[robot];
      ROS_WARN_THROTTLE(
          5.0,
          "world: dropped action on robot_%d/action (robot %u, action %u, episode %lu "
          "step %u; waiting for episode %lu step %u%s)",
          robot, a.robot, a.action, static_cast<unsigned long>(a.episode), a.step,
          static_cast<unsigned long>(wait_episode_), wait_step_,
          v == ActionVerdict::kRepeat ? "; a repeat" : "");
      return;
    }
    ++received_;
    actions_[robot] = a.action;
    if (received_ == n_) cv_.notify_all();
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
  const ros::Time stamp(static_cast<double>(total_steps_) * opt_.arena.dt_s);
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
  for (int i = 0; i < n_; ++i) {
    auto obs = makeMessage<fcmnet::Observation>(own);
    fillObservation(arena_, i, stamp, opt_.world_frame, *obs);
    publishTeamMessage(obs_pub_[i], obs, opt_.auth.team_key, own, tagObservation);
  }
  for (int i = 0; i < n_; ++i) {
    auto st = boost::make_shared<fcmnet::CriticState>();
    fillCriticState(arena_, i, stamp, opt_.world_frame, *st);
    publishTeamMessage(state_pub_[i], st, opt_.auth.team_key, own, tagCriticState);
  }
}

void WorldNode::publishForObservers() {
  const ros::Time stamp(static_cast<double>(total_steps_) * opt_.arena.dt_s);
  rosgraph_msgs::Clock clock;
  clock.clock = stamp;
  clock_pub_.publish(clock);
  std::vector<geometry_msgs::TransformStamped> tfs;
  tfs.reserve(2 * n_);
  for (int i = 0; i < n_; ++i) {
    tfs.push_back(
        makeTransform(opt_.world_frame, robotNs(i) + "/base_link", arena_.position(i), stamp));
    tfs.push_back(makeTransform(opt_.world_frame, robotNs(i) + "/goal", arena_.goal(i), stamp));
  }
  tf_.sendTransform(tfs);
  if (opt_.publish_markers && marker_pub_.getNumSubscribers() > 0) {
    // rviz cannot draw thousands of frames a second (lockstep runs that fast): throttle markers.
    const ros::WallTime now = ros::WallTime::now();
    if (opt_.marker_rate_hz <= 0 || (now - last_markers_).toSec() >= 1.0 / opt_.marker_rate_hz) {
      last_markers_ = now;
      publishMarkers(stamp);
    }
  }
}

void WorldNode::publishMarkers(const ros::Time& stamp) {
  visualization_msgs::MarkerArray arr;
  for (int i = 0; i < n_; ++i) {
    const std_msgs::ColorRGBA c = robotColor(i, n_);
    visualization_msgs::Marker robot;
    robot.header.frame_id = opt_.world_frame;
    robot.header.stamp = stamp;
    robot.ns = "robots";
    robot.id = i;
    robot.type = visualization_msgs::Marker::SPHERE;
    robot.action = visualization_msgs::Marker::ADD;
    robot.pose.position.x = arena_.position(i).x();
    robot.pose.position.y = arena_.position(i).y();
    robot.pose.orientation.w = 1.0;
    const double d = 2.0 * std::max(opt_.arena.robot_radius_m, 0.05);
    robot.scale.x = robot.scale.y = robot.scale.z = d;
    robot.color = c;
    arr.markers.push_back(robot);

    visualization_msgs::Marker goal = robot;
    goal.ns = "goals";
    goal.type = visualization_msgs::Marker::CYLINDER;
    goal.pose.position.x = arena_.goal(i).x();
    goal.pose.position.y = arena_.goal(i).y();
    goal.scale.x = goal.scale.y = 2.0 * opt_.arena.success_radius_m;
    goal.scale.z = 0.01;
    goal.color.a = 0.5;
    arr.markers.push_back(goal);

    visualization_msgs::Marker line = robot;
    line.ns = "to_goal";
    line.type = visualization_msgs::Marker::LINE_LIST;
    line.pose = geometry_msgs::Pose();
    line.pose.orientation.w = 1.0;
    line.scale.x = 0.005;
    line.scale.y = line.scale.z = 0.0;
    line.color.a = 0.35;
    geometry_msgs::Point a, b;
    a.x = arena_.position(i).x();
    a.y = arena_.position(i).y();
    b.x = arena_.goal(i).x();
    b.y = arena_.goal(i).y();
    line.points = {a, b};
    arr.markers.push_back(line);
  }
  // Messages of the last step the policy nodes reported: a line from sender to receiver per
  // channel (offset a little per channel so the chains can be told apart), green when it flowed,
  // red when it was lost.
  visualization_msgs::Marker links;
  links.header.frame_id = opt_.world_frame;
  links.header.stamp = stamp;
  links.ns = "messages";
  links.id = 0;
  links.type = visualization_msgs::Marker::LINE_LIST;
  links.pose.orientation.w = 1.0;
  links.scale.x = 0.006;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (int i = 0; i < n_; ++i) {
      const auto& s = policy_steps_[i];
      if (!s) continue;
      for (size_t k = 0; k < s->status.size(); ++k) {
        const int from = s->predecessor[k];
        if (from < 0 || from >= n_ || s->status[k] == fcmnet::PolicyStep::FIRST) continue;
        const Eigen::Vector2d a = arena_.position(from), b = arena_.position(i);
        Eigen::Vector2d d = b - a;
        const double len = d.norm();
        if (len < 1e-9) continue;
        const Eigen::Vector2d off =
            Eigen::Vector2d(-d.y(), d.x()) / len * 0.008 * (static_cast<double>(k) - 0.5 * n_);
        geometry_msgs::Point p, q;
        p.x = a.x() + off.x();
        p.y = a.y() + off.y();
        q.x = b.x() + off.x();
        q.y = b.y() + off.y();
        std_msgs::ColorRGBA c;
        const bool ok = s->status[k] == fcmnet::PolicyStep::RECEIVED;
        c.r = ok ? 0.2f : 1.0f;
        c.g = ok ? 0.9f : 0.15f;
        c.b = 0.2f;
        c.a = ok ? 0.45f : 0.9f;
        links.points.push_back(p);
        links.points.push_back(q);
        links.colors.push_back(c);
        links.colors.push_back(c);
      }
    }
  }
  if (links.points.empty()) links.action = visualization_msgs::Marker::DELETE;
  arr.markers.push_back(links);

  visualization_msgs::Marker text;
  text.header.frame_id = opt_.world_frame;
  text.header.stamp = stamp;
  text.ns = "status";
  text.id = 0;
  text.type = visualization_msgs::Marker::TEXT_VIEW_FACING;
  text.pose.position.x = 0.0;
  text.pose.position.y = 1.25;
  text.pose.orientation.w = 1.0;
  text.scale.z = 0.1;
  text.color.r = text.color.g = text.color.b = text.color.a = 1.0;
  std::ostringstream os;
  os << "episode " << arena_.episode() << "  step " << arena_.stepCount() << "  done "
     << episodes_done_ << " (" << successes_ << " solved)";
  text.text = os.str();
  arr.markers.push_back(text);
  marker_pub_.publish(arr);
}

void WorldNode::finishEpisode(bool success) {
  const int length = arena_.stepCount();
  fcmnet::EpisodeResult r;
  r.header.stamp = ros::Time(static_cast<double>(total_steps_) * opt_.arena.dt_s);
  r.header.frame_id = opt_.world_frame;
  r.episode = arena_.episode();
  r.length = static_cast<uint32_t>(length);
  r.success = success;
  r.returns.assign(returns_.begin(), returns_.end());
  r.missed_actions = episode_missed_;
  r.wall_time_s = (ros::WallTime::now() - episode_start_).toSec();
  result_pub_.publish(r);
  ++episodes_done_;
  if (success) ++successes_;
  sum_lengths_ += length;
  sum_sq_lengths_ += static_cast<double>(length) * length;
  ROS_INFO("world: episode %lu %s after %d steps (missed actions %u)",
           static_cast<unsigned long>(r.episode), success ? "solved" : "ended", length,
           episode_missed_);
  std::fill(returns_.begin(), returns_.end(), 0.0);
  episode_missed_ = 0;
  episode_start_ = ros::WallTime::now();
}

void WorldNode::run() {
  waitForRobots();
  episode_start_ = ros::WallTime::now();
  ros::WallTime next_tick = ros::WallTime::now();
  const double period = opt_.rate_hz > 0 ? 1.0 / opt_.rate_hz : 0.0;
  const double deadline = period > 0 ? std::min(opt_.deadline_s, period) : opt_.deadline_s;
  const double min_period = opt_.max_rate_hz > 0 ? 1.0 / opt_.max_rate_hz : 0.0;
  std::unique_ptr<TeamQueueDriver> driver;
  if (opt_.team_queue) driver = std::make_unique<TeamQueueDriver>();
  while (ros::ok()) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait_for(lock, std::chrono::milliseconds(100), [&] { return !paused_ || !ros::ok(); });
      if (paused_) continue;
      if (reset_requested_) {
        reset_requested_ = false;
        lock.unlock();
        if (arena_.stepCount() > 0) finishEpisode(false);
        arena_.reset();
        lock.lock();
      }
      wait_episode_ = arena_.episode();
      wait_step_ = static_cast<uint32_t>(arena_.stepCount());
      std::fill(actions_.begin(), actions_.end(), -1);
      received_ = 0;
    }
    const ros::WallTime t0 = ros::WallTime::now();
    publishStep();
    std::vector<int> acts(n_, 0);
    if (driver) {
      // team_node: this thread runs the robots' callbacks itself until the actions are in.
      driver->run(
          [&] {
            std::lock_guard<std::mutex> lock(mutex_);
            return received_ == n_ || !ros::ok();
          },
          ros::WallDuration(deadline));
    }
    {
      std::unique_lock<std::mutex> lock(mutex_);
      if (!driver)
        cv_.wait_for(lock, std::chrono::duration<double>(deadline),
                     [&] { return received_ == n_ || !ros::ok(); });
      for (int i = 0; i < n_; ++i) {
        if (actions_[i] < 0) {
          ++missed_[i];
          ++episode_missed_;
        } else {
          acts[i] = actions_[i];
        }
      }
      // Anything arriving from now on is for a finished step.
      wait_step_ = UINT32_MAX;
    }
    last_wait_s_ = (ros::WallTime::now() - t0).toSec();
    if (!ros::ok()) break;
    publishForObservers();  // this step's state, before the arena moves on

    const sim::StepResult res = arena_.step(acts.data());
    ++total_steps_;
    for (int i = 0; i < n_; ++i) returns_[i] += arena_.rewards()[i];

    fcmnet::WorldStats stats;
    stats.header.stamp = ros::Time(static_cast<double>(total_steps_) * opt_.arena.dt_s);
    stats.episode = arena_.episode();
    stats.step = static_cast<uint32_t>(arena_.stepCount());
    stats.total_steps = total_steps_;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stats.missed_actions = missed_;
      stats.rejected_actions = rejected_;
      stats.unauthenticated_actions = unauthenticated_;
    }
    stats.last_step_wait_s = last_wait_s_;

    if (res.done) {
      finishEpisode(res.success);
      arena_.reset();
    }
    stats.episodes_done = episodes_done_;
    stats.successes = successes_;
    stats_pub_.publish(stats);
    if (opt_.max_episodes > 0 && episodes_done_ >= static_cast<uint64_t>(opt_.max_episodes)) break;
    if (period > 0) {
      next_tick += ros::WallDuration(period);
      const ros::WallTime now = ros::WallTime::now();
      if (next_tick > now)
        (next_tick - now).sleep();
      else
        next_tick = now;
    } else if (min_period > 0) {  // lockstep, capped: the next step starts no earlier than this
      const ros::WallTime earliest = t0 + ros::WallDuration(min_period);
      const ros::WallTime now = ros::WallTime::now();
      if (earliest > now) (earliest - now).sleep();
    }
  }
}

std::string WorldNode::summaryJson() const {
  std::ostringstream os;
  const double n = static_cast<double>(episodes_done_);
  const double mean = n > 0 ? sum_lengths_ / n : 0.0;
  const double var = n > 1 ? (sum_sq_lengths_ - n * mean * mean) / (n - 1) : 0.0;
  // The keys of docs/training.md, "Episode summaries" (as `fcmnet eval` and `fcmnet oracle`).
  std::ostringstream ci95;  // null without two episodes, as theirs
  if (n > 1)
    ci95 << 1.96 * std::sqrt(std::max(var, 0.0) / n);
  else
    ci95 << "null";
  uint64_t missed = 0, rejected = 0, unauthenticated = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto m : missed_) missed += m;
    for (auto m : rejected_) rejected += m;
    for (auto m : unauthenticated_) unauthenticated += m;
  }
  os << "{\"robots\": " << n_ << ", \"episodes\": " << episodes_done_
     << ", \"mean_episode_length\": " << mean << ", \"episode_length_ci95\": " << ci95.str()
     << ", \"success_rate\": " << (n > 0 ? successes_ / n : 0.0)
     << ", \"total_steps\": " << total_steps_ << ", \"missed_actions\": " << missed
     << ", \"rejected_actions\": " << rejected
     << ", \"unauthenticated_actions\": " << unauthenticated << "}";
  return os.str();
}

}  // namespace fcmnet::bridge
