// DeployAdapter's inputs that decide what the robot does besides its pose: the goals (a
// sim::GoalBook per source), the stop (fcmnet::StopLatch) and the ~status counters
// (deploy_adapter.h; docs/security.md, "Deploy mode: stop and goals").
#include <diagnostic_msgs/KeyValue.h>
#include <tf2/exceptions.h>

#include <algorithm>
#include <cmath>

#include "fcmnet/bridge/deploy_adapter.h"

namespace fcmnet::bridge {

namespace {
std::string hex(const uint8_t* p, size_t n) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (size_t i = 0; i < n; ++i) {
    s += d[p[i] >> 4];
    s += d[p[i] & 15];
  }
  return s;
}
}  // namespace

void DeployAdapter::noteGoal(sim::GoalVerdict v, const std::string& from, int64_t stamp_ns) {
  if (v == sim::GoalVerdict::kNew || v == sim::GoalVerdict::kRepeat) return;
  ROS_WARN_THROTTLE(2.0, "deploy %d: a goal on %s stamped %.3f s dropped: %s", index_, from.c_str(),
                    static_cast<double>(stamp_ns) * 1e-9, sim::toString(v));
}

void DeployAdapter::onGoal(int j, const geometry_msgs::PoseStamped::ConstPtr& msg) {
  sim::HeldGoals h;
  h.stamp_ns = static_cast<int64_t>(msg->header.stamp.toNSec());
  h.frame = msg->header.frame_id;
  h.goals = {sim::Vec2(msg->pose.position.x, msg->pose.position.y)};
  const double now = ros::Time::now().toSec();
  std::lock_guard<std::mutex> lock(mutex_);
  noteGoal(books_[j].offer(std::move(h), now), "robot " + std::to_string(j) + "'s goal",
           static_cast<int64_t>(msg->header.stamp.toNSec()));
}

void DeployAdapter::onGoalSet(const fcmnet::GoalSet::ConstPtr& msg) {
  sim::HeldGoals h;
  h.stamp_ns = static_cast<int64_t>(msg->header.stamp.toNSec());
  h.frame = msg->header.frame_id;
  bool authentic = false;
  // Sizes before the tag's cost: a set of another size is malformed whatever its tag.
  if (msg->goals.size() == static_cast<size_t>(n_) && !msg->mac.empty() && opt_.team_key) {
    std::vector<double> xy;
    xy.reserve(2 * msg->goals.size());
    for (const geometry_msgs::Point& g : msg->goals) {
      xy.push_back(g.x);
      xy.push_back(g.y);
      h.goals.emplace_back(g.x, g.y);
    }
    authentic = verifyGoalSet(*opt_.team_key,
                              encodeGoalSet(team_ns_, msg->header.stamp.sec, msg->header.stamp.nsec,
                                            msg->header.frame_id, xy),
                              msg->mac.data(), msg->mac.size());
  }
  const double now = ros::Time::now().toSec();
  const int64_t stamp_ns = h.stamp_ns;
  std::lock_guard<std::mutex> lock(mutex_);
  // Of another size: malformed (an empty set, whatever its tag).
  if (msg->goals.size() != static_cast<size_t>(n_)) h = sim::HeldGoals{}, authentic = true;
  noteGoal(books_[0].offer(std::move(h), now, authentic), "goal_set", stamp_ns);
}

DeployInputs DeployAdapter::goalsAt(uint64_t k, double t, std::vector<sim::Vec2>* goals,
                                    uint64_t* episode_tick, std::string* problem) {
  goals->assign(n_, sim::Vec2::Zero());
  *episode_tick = 0;
  DeployInputs inputs = DeployInputs::kFresh;
  const sim::HeldGoals* whole = opt_.goal_auth ? books_[0].atTick(k) : nullptr;
  for (int j = 0; j < n_; ++j) {
    if (j == index_) continue;
    const sim::HeldGoals* g = opt_.goal_auth ? whole : books_[j].atTick(k);
    const std::string whose = "robot " + std::to_string(j) + "'s goal";
    if (!g) {
      *problem = whose + " has not arrived";
      return DeployInputs::kNone;
    }
    // Stale (not re-received in time): still the set in effect, held for the step's cells.
    if (inputs == DeployInputs::kFresh && map_.goalStale(true, g->received_s, t)) {
      *problem = whose + " is stale (~goal_stale_s)";
      inputs = DeployInputs::kHeld;
    }
    sim::Pose2 frame;
    if (!toWorld(g->frame, ros::Time(0), &frame)) {
      *problem =
          whose + " cannot be transformed from '" + g->frame + "' to '" + opt_.world_frame + "'";
      return DeployInputs::kNone;
    }
    const sim::Vec2& local = g->goals[opt_.goal_auth ? static_cast<size_t>(j) : 0];
    (*goals)[j] = frame.p + sim::DeployMapping::baseToWorld(local, frame.yaw);
    *episode_tick = std::max(*episode_tick, sim::tickAtOrAfter(g->stampSeconds(), map_.period()));
  }
  return inputs;
}

bool DeployAdapter::onStop(std_srvs::SetBool::Request& req, std_srvs::SetBool::Response& res) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (req.data) {
    stop_.stop();
    publishZero();
    res.success = true;
    res.message = "stopped: zero Twist until lifted (~resume with the team key's tag)";
  } else {
    const StopLatch::Lift l = stop_.lift(nullptr, 0);
    res.success = l == StopLatch::Lift::kLifted || l == StopLatch::Lift::kNotStopped;
    res.message = l == StopLatch::Lift::kLifted       ? "resumed"
                  : l == StopLatch::Lift::kNotStopped ? "not stopped"
                                                      : "refused: a stop is lifted only by a "
                                                        "tagged ~resume request (rosrun fcmnet "
                                                        "deploy_resume_node; docs/security.md)";
  }
  ROS_WARN("deploy %d: ~stop %s: %s", index_, req.data ? "true" : "false", res.message.c_str());
  publishStatus();
  return true;
}

bool DeployAdapter::onResume(fcmnet::DeployResume::Request& req,
                             fcmnet::DeployResume::Response& res) {
  std::lock_guard<std::mutex> lock(mutex_);
  const bool was = stop_.stopped();
  StopLatch::Lift l = StopLatch::Lift::kNotStopped;
  if (was && req.mac.empty() && !stop_.untaggedLifts())
    l = StopLatch::Lift::kUntaggedRefused;  // a request for the challenge: not counted
  else if (was)
    l = stop_.lift(req.mac.data(), req.mac.size());
  res.success = l == StopLatch::Lift::kLifted || l == StopLatch::Lift::kNotStopped;
  res.stopped = stop_.stopped();
  if (res.stopped) res.challenge.assign(stop_.challenge().begin(), stop_.challenge().end());
  res.message = l == StopLatch::Lift::kLifted       ? "resumed"
                : l == StopLatch::Lift::kNotStopped ? "not stopped"
                : req.mac.empty()                   ? "stopped: tag this challenge to lift the stop"
                                  : "refused: the tag does not verify for this stop";
  if (was && !req.mac.empty()) ROS_WARN("deploy %d: ~resume: %s", index_, res.message.c_str());
  publishStatus();
  return true;
}

void DeployAdapter::publishStatus(bool force) {
  diagnostic_msgs::DiagnosticStatus st;
  st.name = "deploy " + std::to_string(index_);
  st.hardware_id = "robot_" + std::to_string(index_);
  auto kv = [&](const std::string& key, const std::string& value) {
    diagnostic_msgs::KeyValue x;
    x.key = key;
    x.value = value;
    st.values.push_back(x);
  };
  kv("stopped", stop_.stopped() ? "true" : "false");
  kv("stop_challenge", stop_.stopped() ? hex(stop_.challenge().data(), kStopChallengeBytes) : "");
  kv("stops", std::to_string(stop_.stops()));
  kv("lifts", std::to_string(stop_.lifts()));
  kv("lifts_refused", std::to_string(stop_.refused()));
  kv("goal_auth", opt_.goal_auth ? "true" : "false");
  for (int v = 0; v <= static_cast<int>(sim::GoalVerdict::kOverflow); ++v) {
    uint64_t c = 0;
    for (const sim::GoalBook& b : books_) c += b.count(static_cast<sim::GoalVerdict>(v));
    kv(std::string("goals_") + sim::toString(static_cast<sim::GoalVerdict>(v)), std::to_string(c));
  }
  std::string sig;
  for (const auto& x : st.values)
    if (x.key != "goals_repeat") sig += x.value + ";";  // heartbeats alone: no new status
  if (!force && sig == status_sig_) return;
  status_sig_ = sig;
  st.level = stop_.stopped() ? diagnostic_msgs::DiagnosticStatus::WARN
                             : diagnostic_msgs::DiagnosticStatus::OK;
  st.message = stop_.stopped() ? "stopped" : "running";
  status_pub_.publish(st);
}

}  // namespace fcmnet::bridge
