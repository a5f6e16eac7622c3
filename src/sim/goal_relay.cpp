#include "fcmnet/sim/goal_relay.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "fcmnet/sim/deploy_mapping.h"
#include "range_check.h"

namespace fcmnet::sim {

GoalSetTracker::GoalSetTracker(int robots) : n_(robots) {
  if (robots < 1)
    throw std::invalid_argument("GoalSetTracker: robots = " + std::to_string(robots) +
                                ": must be at least 1");
}

bool GoalSetTracker::observe(int j, double stamp_s, const Vec2& goal) {
  if (j < 0 || j >= n_)
    throw std::invalid_argument("GoalSetTracker: robot " + std::to_string(j) + " of " +
                                std::to_string(n_));
  if (have_ && stamp_s <= current_.stamp_s) return false;  // the current set or an older one
  if (!std::isfinite(stamp_s) || !goal.allFinite()) return false;
  Partial& p = partial_[stamp_s];
  if (p.goals.empty()) {
    p.goals.assign(n_, Vec2::Zero());
    p.have.assign(n_, false);
  }
  if (!p.have[j]) ++p.count;
  p.have[j] = true;
  p.goals[j] = goal;
  if (p.count < n_) {
    while (partial_.size() > kMaxPartial) partial_.erase(partial_.begin());
    return false;
  }
  StampedGoalSet s{stamp_s, p.goals};
  return adopt(s);
}

bool GoalSetTracker::adopt(const StampedGoalSet& set) {
  if (static_cast<int>(set.goals.size()) != n_)
    throw std::invalid_argument("GoalSetTracker: a set of " + std::to_string(set.goals.size()) +
                                " goals for " + std::to_string(n_) + " robots");
  if (have_ && set.stamp_s <= current_.stamp_s) return false;
  current_ = set;
  have_ = true;
  partial_.erase(partial_.begin(), partial_.upper_bound(set.stamp_s));  // this one and older
  return true;
}

void GoalRelayOptions::validate() const {
  detail::checkRange("GoalRelayOptions", "robots", robots, 1, false, 64, false);
  detail::checkRange("GoalRelayOptions", "period_s", period_s, 0, true, 10, false);
  detail::checkRange("GoalRelayOptions", "lead_s", lead_s, 0, false, 60, false);
}

namespace {
const GoalRelayOptions& validated(const GoalRelayOptions& o) {
  o.validate();
  return o;
}
}  // namespace

GoalRelay::GoalRelay(const GoalRelayOptions& options)
    : opt_(validated(options)),
      tracker_(options.robots),
      collected_(options.robots, Vec2::Zero()),
      have_collected_(options.robots, false) {}

double GoalRelay::nextStamp(double now_s) const {
  uint64_t k = tickAtOrAfter(std::max(0.0, now_s + opt_.lead_s), opt_.period_s);
  if (tracker_.haveSet())
    k = std::max(k, tickAtOrAfter(tracker_.current().stamp_s, opt_.period_s) + 1);
  // Half a period before its tick: the set begins at tick k, and its stamp never equals that of
  // a set stamped on the tick itself (base_sim_node's), which then is the newer of the two.
  return (double(k) - 0.5) * opt_.period_s;
}

std::optional<StampedGoalSet> GoalRelay::toolGoal(int i, const Vec2& goal, double now_s) {
  if (i < 0 || i >= opt_.robots)
    throw std::invalid_argument("GoalRelay: robot " + std::to_string(i) + " of " +
                                std::to_string(opt_.robots));
  if (!goal.allFinite()) throw std::invalid_argument("GoalRelay: a goal that is not finite");
  StampedGoalSet s;
  if (tracker_.haveSet()) {
    s.goals = tracker_.current().goals;
  } else {
    collected_[i] = goal;
    have_collected_[i] = true;
    if (!missing().empty()) return std::nullopt;
    s.goals = collected_;
  }
  s.goals[i] = goal;
  s.stamp_s = nextStamp(now_s);
  tracker_.adopt(s);
  return s;
}

std::vector<int> GoalRelay::missing() const {
  std::vector<int> out;
  if (tracker_.haveSet()) return out;
  for (int j = 0; j < opt_.robots; ++j)
    if (!have_collected_[j]) out.push_back(j);
  return out;
}

}  // namespace fcmnet::sim
