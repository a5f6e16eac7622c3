#include "fcmnet/bridge/deploy_adapter.h"

#include <tf2/exceptions.h>

#include <algorithm>
#include <cmath>
#include <cstddef>

#include "fcmnet/DeployLatency.h"
#include "fcmnet/Observation.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/sim/diff_drive.h"

namespace fcmnet::bridge {

namespace {

double yawOf(const geometry_msgs::Quaternion& q) {
  return std::atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z));
}

/// `local` (a planar pose in some frame) composed with that frame's pose in the world.
sim::Pose2 compose(const sim::Pose2& frame, const sim::Pose2& local) {
  sim::Pose2 out;
  out.p = frame.p + sim::DeployMapping::baseToWorld(local.p, frame.yaw);
  out.yaw = frame.yaw + local.yaw;
  return out;
}

sim::Pose2 poseOf(const geometry_msgs::Pose& p) {
  sim::Pose2 out;
  out.p = sim::Vec2(p.position.x, p.position.y);
  out.yaw = yawOf(p.orientation);
  return out;
}

/// Latency samples kept for the shutdown summary (a day at 10 Hz).
constexpr size_t kMaxSamples = 864000;

double secondsBetween(std::chrono::steady_clock::time_point a,
                      std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

/// The q-quantile (nearest rank) of `v`, which it sorts.
double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t rank = static_cast<size_t>(std::ceil(q * static_cast<double>(v.size())));
  return v[std::min(v.size() - 1, rank == 0 ? 0 : rank - 1)];
}

/// The team's namespace: where robot_<index> lives, e.g. "/" for /robot_2.
std::string teamNamespace(const ros::NodeHandle& nh, int index) {
  const std::string mine = "robot_" + std::to_string(index);
  std::string ns = nh.getNamespace();
  std::string prefix = "/";
  if (ns.size() >= mine.size() && ns.compare(ns.size() - mine.size(), mine.size(), mine) == 0)
    prefix = ns.substr(0, ns.size() - mine.size());
  if (prefix.empty() || prefix.back() != '/') prefix += '/';
  return prefix;
}

sim::GoalBookOptions bookOptions(const DeployAdapterOptions& o, size_t goals) {
  sim::GoalBookOptions b;
  b.period_s = 1.0 / o.mapping.rate_hz;
  b.max_ahead_s = o.goal_max_ahead_s;
  b.goals = goals;
  return b;
}
}  // namespace

DeployAdapter::DeployAdapter(ros::NodeHandle nh, ros::NodeHandle pnh,
                             const DeployAdapterOptions& options, int index, int robots,
                             PolicyNode& policy)
    : opt_(options),
      map_(options.mapping),
      index_(index),
      n_(robots),
      policy_(policy),
      // Peers beside this robot's namespace, as PolicyNode finds them.
      team_ns_(teamNamespace(nh, index)),
      stop_(options.team_key, options.require_auth, team_ns_, static_cast<uint16_t>(index)),
      control_(options.max_missed_steps) {
  const std::string mine = "robot_" + std::to_string(index_);
  base_frame_ = opt_.base_frame.empty() ? mine + "/base_link" : opt_.base_frame;
  const std::string& prefix = team_ns_;
  status_pub_ = pnh.advertise<diagnostic_msgs::DiagnosticStatus>("status", 1, true);

  tf_listener_ = std::make_unique<tf2_ros::TransformListener>(tf_);
  ros::NodeHandle root("/");
  if (opt_.goal_auth) {  // whole tagged sets only
    books_.emplace_back(bookOptions(opt_, static_cast<size_t>(n_)));
    goal_set_sub_ = root.subscribe(prefix + "goal_set", 2, &DeployAdapter::onGoalSet, this);
  } else {
    for (int j = 0; j < n_; ++j) {
      books_.emplace_back(bookOptions(opt_, 1));
      if (j == index_) {
        goal_subs_.emplace_back();  // never its own goal
        continue;
      }
      const boost::function<void(const geometry_msgs::PoseStamped::ConstPtr&)> cb =
          [this, j](const geometry_msgs::PoseStamped::ConstPtr& m) { onGoal(j, m); };
      goal_subs_.push_back(root.subscribe<geometry_msgs::PoseStamped>(
          prefix + "robot_" + std::to_string(j) + "/goal", 2, cb));
    }
  }
  if (opt_.pose_source == PoseSource::kOdom)
    odom_sub_ =
        nh.subscribe("odom", 10, &DeployAdapter::onOdom, this, ros::TransportHints().tcpNoDelay());
  stop_srv_ = pnh.advertiseService("stop", &DeployAdapter::onStop, this);
  resume_srv_ = pnh.advertiseService("resume", &DeployAdapter::onResume, this);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    publishStatus(true);
  }
  cmd_pub_ = nh.advertise<geometry_msgs::Twist>("cmd_vel", 10);
  latency_pub_ = pnh.advertise<fcmnet::DeployLatency>("latency", 50);
  policy_.setStepCallback([this](const fcmnet::PolicyStep& s) { onStep(s); });
  thread_ = std::thread([this] { controlLoop(); });
  ROS_INFO(
      "deploy %d/%d: pose from %s (%s -> %s), %.1f Hz, scale %.3f m per arena unit, max %.2f "
      "m/s, stale after %.2f s",
      index_, n_, toString(opt_.pose_source).c_str(), opt_.world_frame.c_str(), base_frame_.c_str(),
      opt_.mapping.rate_hz, opt_.mapping.scale_m, opt_.mapping.max_speed_mps, opt_.mapping.stale_s);
  if (opt_.goal_auth)
    ROS_INFO("deploy %d: goals only as tagged sets on %sgoal_set", index_, prefix.c_str());
  if (!stop_.untaggedLifts())
    ROS_INFO("deploy %d: a stop is lifted only by a tagged ~resume (deploy_resume_node)", index_);
  else
    ROS_WARN("deploy %d: ~stop false lifts a stop: no team key, or ~require_auth false", index_);
}

DeployAdapter::~DeployAdapter() {
  shutdown();
}

void DeployAdapter::shutdown() {
  quit_ = true;
  if (thread_.joinable()) thread_.join();
  policy_.setStepCallback(nullptr);  // waits for a callback in progress
  std::lock_guard<std::mutex> lock(mutex_);
  if (shut_down_) return;
  shut_down_ = true;
  stop_.stop();
  control_.stepDone(false, true);  // a step in progress: its action never goes out
  publishZero();
  logLatencySummary();
}

void DeployAdapter::recordLatency(SteadyTime published) {
  fcmnet::DeployLatency m;
  m.header.stamp = ros::Time(pending_.tick_s);
  m.header.frame_id = opt_.world_frame;
  m.episode = pending_.episode;
  m.step = pending_.step;
  m.robot = static_cast<uint16_t>(index_);
  m.from_pose_s = secondsBetween(pending_.pose_rx, published);
  m.from_tick_s = secondsBetween(pending_.tick_start, published);
  m.tick_late_s = pending_.tick_late_s;
  if (from_pose_s_.size() < kMaxSamples) {
    from_pose_s_.push_back(m.from_pose_s);
    from_tick_s_.push_back(m.from_tick_s);
  }
  latency_pub_.publish(m);
}

void DeployAdapter::logLatencySummary() const {
  if (from_pose_s_.empty()) return;
  ROS_INFO(
      "deploy %d: control-step latency over %zu steps [ms]: pose -> cmd_vel median %.2f, p99 "
      "%.2f; tick -> cmd_vel median %.2f, p99 %.2f",
      index_, from_pose_s_.size(), 1e3 * quantile(from_pose_s_, 0.5),
      1e3 * quantile(from_pose_s_, 0.99), 1e3 * quantile(from_tick_s_, 0.5),
      1e3 * quantile(from_tick_s_, 0.99));
}

void DeployAdapter::publish(const sim::Vec2& v_base) {
  geometry_msgs::Twist t;
  if (opt_.drive == Drive::kDiff) {  // v_base is the look-ahead point's
    const sim::DiffDriveCommand c = sim::diffDriveCommand(v_base, opt_.lookahead_m);
    t.linear.x = c.v;
    t.angular.z = c.omega;
  } else {
    t.linear.x = v_base.x();
    t.linear.y = v_base.y();
  }
  cmd_pub_.publish(t);
}

void DeployAdapter::onOdom(const nav_msgs::Odometry::ConstPtr& msg) {
  const SteadyTime received = std::chrono::steady_clock::now();
  std::lock_guard<std::mutex> lock(mutex_);
  odom_ = msg;
  odom_rx_ = received;
}

bool DeployAdapter::toWorld(const std::string& frame, const ros::Time& at, sim::Pose2* pose) const {
  if (frame.empty() || frame == opt_.world_frame) {
    *pose = sim::Pose2{};
    return true;
  }
  try {
    const geometry_msgs::TransformStamped t = tf_.lookupTransform(opt_.world_frame, frame, at);
    pose->p = sim::Vec2(t.transform.translation.x, t.transform.translation.y);
    pose->yaw = yawOf(t.transform.rotation);
    return true;
  } catch (const tf2::TransformException&) {
    return false;
  }
}

bool DeployAdapter::ownState(double t, SteadyTime since, sim::Pose2* pose, double* stamp,
                             sim::Vec2* v_world, SteadyTime* pose_rx, std::string* why) {
  // Wait (wall clock, at most half a period) for data of this tick: a base publishes the state
  // of a tick about when the clock reaches it.
  const ros::WallTime until = ros::WallTime::now() + ros::WallDuration(0.5 * map_.period());
  if (opt_.pose_source == PoseSource::kOdom) {
    nav_msgs::Odometry::ConstPtr odom;
    while (true) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        odom = odom_;
        *pose_rx = odom_rx_;
      }
      if ((odom && odom->header.stamp.toSec() >= t - 1e-6) || ros::WallTime::now() >= until ||
          quit_)
        break;
      ros::WallDuration(0.0005).sleep();
    }
    if (!odom) {
      *why = "no odometry yet";
      return false;
    }
    sim::Pose2 frame;
    if (!toWorld(odom->header.frame_id, ros::Time(0), &frame)) {
      *why = "no transform from the odometry frame '" + odom->header.frame_id + "' to '" +
             opt_.world_frame + "'";
      return false;
    }
    *pose = compose(frame, poseOf(odom->pose.pose));
    *stamp = odom->header.stamp.toSec();
    if (*stamp < t - 1e-6)
      ROS_WARN_THROTTLE(5.0,
                        "deploy %d: no odometry of this period within half a period: using "
                        "one %.3f s old",
                        index_, t - *stamp);
    // REP 105: the twist is in the child frame (the base).
    const sim::Vec2 v_base(odom->twist.twist.linear.x, odom->twist.twist.linear.y);
    if (opt_.drive == Drive::kDiff) {  // the look-ahead point stands in for the robot
      *v_world =
          sim::lookaheadVelocity(pose->yaw, v_base, odom->twist.twist.angular.z, opt_.lookahead_m);
      *pose = sim::lookaheadPoint(*pose, opt_.lookahead_m);
    } else {
      *v_world = sim::DeployMapping::baseToWorld(v_base, pose->yaw);
    }
    return true;
  }
  const ros::Time at(t);
  // tf gives no receipt times: the tick's transform counts as arriving when first seen here
  // (polled every 0.5 ms), or at `since` when it was there at once.
  *pose_rx = since;
  while (!tf_.canTransform(opt_.world_frame, base_frame_, at, ros::Duration(0)) &&
         ros::WallTime::now() < until && !quit_) {
    ros::WallDuration(0.0005).sleep();
    *pose_rx = std::chrono::steady_clock::now();
  }
  geometry_msgs::TransformStamped tr;
  try {
    tr = tf_.lookupTransform(opt_.world_frame, base_frame_, ros::Time(0));
  } catch (const tf2::TransformException& e) {
    *why = std::string("no transform ") + opt_.world_frame + " -> " + base_frame_ + ": " + e.what();
    return false;
  }
  pose->p = sim::Vec2(tr.transform.translation.x, tr.transform.translation.y);
  pose->yaw = yawOf(tr.transform.rotation);
  // Differential drive: the look-ahead point (its velocity from its successive positions).
  if (opt_.drive == Drive::kDiff) *pose = sim::lookaheadPoint(*pose, opt_.lookahead_m);
  *stamp = tr.header.stamp.toSec();
  if (*stamp < t - 1e-6)
    ROS_WARN_THROTTLE(5.0,
                      "deploy %d: no pose of this period within half a period: using one "
                      "%.3f s old",
                      index_, t - *stamp);
  // Velocity from successive poses (the previous tick's), when they are close in time.
  const double dt = *stamp - prev_tf_t_;
  if (have_prev_tf_ && dt > 1e-9 && dt <= 3.0 * map_.period())
    prev_tf_v_ = (pose->p - prev_tf_p_) / dt;
  else if (!have_prev_tf_ || dt > 3.0 * map_.period())
    prev_tf_v_ = sim::Vec2::Zero();
  if (!have_prev_tf_ || dt > 1e-9) {
    prev_tf_p_ = pose->p;
    prev_tf_t_ = *stamp;
    have_prev_tf_ = true;
  }
  *v_world = prev_tf_v_;
  return true;
}

void DeployAdapter::controlLoop() {
  const double period = map_.period();
  bool started = false;
  uint64_t k = 0;
  while (!quit_ && ros::ok()) {
    const double now = ros::Time::now().toSec();
    if (!(now > 0)) {  // simulated time before the first /clock
      ros::WallDuration(0.001).sleep();
      continue;
    }
    const uint64_t cur = sim::tickAtOrBefore(now, period);
    if (!started || cur + 10 < k) {  // first tick, or the clock went back (a restarted sim)
      k = cur;
      started = true;
    }
    if (cur < k) {
      ros::WallDuration(0.001).sleep();
      continue;
    }
    if (cur > k) {
      ROS_WARN_THROTTLE(5.0, "deploy %d: %llu control periods skipped (the node fell behind)",
                        index_, static_cast<unsigned long long>(cur - k));
      k = cur;
    }
    try {
      tick(k);
    } catch (const std::exception& e) {
      ROS_ERROR_THROTTLE(5.0, "deploy %d: error in a control step: %s", index_, e.what());
      std::lock_guard<std::mutex> lock(mutex_);
      publishZero();
    }
    ++k;
  }
}

void DeployAdapter::tick(uint64_t k) {
  const SteadyTime tick_start = std::chrono::steady_clock::now();
  const double t = double(k) * map_.period();
  const double tick_late_s = ros::Time::now().toSec() - t;
  {
    // The previous step's action never came: as world_node does, a no-op; repeatedly: stop.
    std::lock_guard<std::mutex> lock(mutex_);
    const DeploySend instead = control_.tickStart(stop_.stopped());
    if (instead != DeploySend::kNothing)
      ROS_WARN_THROTTLE(5.0, "deploy %d: no action for step %u before the next period", index_,
                        pending_.step);
    if (instead == DeploySend::kZero) publishZero();
    if (instead == DeploySend::kNoop) publish(map_.command(pending_.pose, pending_.v_world, 0));
  }
  sim::Pose2 pose;
  double stamp = 0;
  sim::Vec2 v_world;
  std::string why;
  SteadyTime pose_rx = tick_start;
  const bool have = ownState(t, tick_start, &pose, &stamp, &v_world, &pose_rx, &why);
  std::unique_lock<std::mutex> lock(mutex_);
  if (!have || map_.poseStale(true, stamp, t)) {
    control_.observe(DeployInputs::kNone);
    publishZero();
    if (have) why = "own pose is " + std::to_string(t - stamp) + " s old (~stale_s)";
    ROS_WARN_THROTTLE(2.0, "deploy %d: zero Twist: %s", index_, why.c_str());
    return;
  }
  publishStatus();
  std::vector<sim::Vec2> goals;
  uint64_t episode_tick = 0;
  std::string problem;
  const DeployInputs inputs = goalsAt(k, t, &goals, &episode_tick, &problem);
  if (inputs == DeployInputs::kNone) {
    control_.observe(inputs);
    publishZero();
    ROS_WARN_THROTTLE(2.0, "deploy %d: zero Twist: %s", index_, problem.c_str());
    return;
  }
  // Stale goals: the step runs on the goals held (the chain stays whole), zeros go out.
  if (inputs == DeployInputs::kHeld)
    ROS_WARN_THROTTLE(2.0, "deploy %d: zero Twist: %s", index_, problem.c_str());
  const sim::TeamStep id = sim::teamStep(k, episode_tick);
  auto obs = boost::make_shared<fcmnet::Observation>();
  obs->header.stamp = ros::Time(t);
  obs->header.frame_id = opt_.world_frame;
  obs->episode = id.episode;
  obs->step = id.step;
  obs->robot = static_cast<uint16_t>(index_);
  obs->robots = static_cast<uint16_t>(n_);
  obs->data.resize(sim::obsDim(n_));
  map_.observation(index_, pose.p, v_world, goals, obs->data.data());
  // Never a step on garbage: the check the policy makes of every observation, here first so
  // that the robot says why it stands.
  const std::string bad = validateObservation(*obs, n_, index_);
  if (!bad.empty()) {
    control_.observe(DeployInputs::kNone);
    publishZero();
    ROS_WARN_THROTTLE(2.0,
                      "deploy %d: zero Twist: observation %s in single precision (own pose, "
                      "velocity or a goal out of range for the arena scale)",
                      index_, bad.c_str());
    return;
  }
  control_.observe(inputs);
  pending_.episode = id.episode;
  pending_.step = id.step;
  pending_.pose = pose;
  pending_.v_world = v_world;
  pending_.tick_s = t;
  pending_.tick_late_s = tick_late_s;
  pending_.tick_start = tick_start;
  pending_.pose_rx = pose_rx;
  lock.unlock();
  policy_.observe(obs);  // the action comes back through onStep (perhaps within this call)
}

void DeployAdapter::onStep(const fcmnet::PolicyStep& s) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!control_.pending() || s.episode != pending_.episode || s.step != pending_.step) return;
  const bool lost = std::any_of(s.status.begin(), s.status.end(),
                                [](uint8_t x) { return x == fcmnet::PolicyStep::LOST_DEADLINE; });
  if (control_.stepDone(lost, stop_.stopped()) != DeploySend::kAction) {
    if (control_.justReachedLimit())
      ROS_WARN("deploy %d: %d steps in a row lost messages to their deadline: zero Twist", index_,
               control_.missed());
    publishZero();
    return;
  }
  publish(map_.command(pending_.pose, pending_.v_world, s.action));
  recordLatency(std::chrono::steady_clock::now());
}

}  // namespace fcmnet::bridge
