#include "fcmnet/sim/goal_book.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "fcmnet/sim/deploy_mapping.h"
#include "range_check.h"

namespace fcmnet::sim {

bool HeldGoals::sameSet(const HeldGoals& o) const {
  if (stamp_ns != o.stamp_ns || frame != o.frame || goals.size() != o.goals.size()) return false;
  for (size_t j = 0; j < goals.size(); ++j)  // bit for bit: a re-publication is a copy
    if (!(goals[j].x() == o.goals[j].x() && goals[j].y() == o.goals[j].y())) return false;
  return true;
}

const char* toString(GoalVerdict v) {
  switch (v) {
    case GoalVerdict::kNew:
      return "new";
    case GoalVerdict::kRepeat:
      return "repeat";
    case GoalVerdict::kUnauthenticated:
      return "unauthenticated";
    case GoalVerdict::kMalformed:
      return "malformed";
    case GoalVerdict::kTooFarAhead:
      return "too_far_ahead";
    case GoalVerdict::kStale:
      return "stale";
    case GoalVerdict::kConflict:
      return "conflict";
    case GoalVerdict::kOverflow:
      return "overflow";
  }
  return "?";
}

void GoalBookOptions::validate() const {
  detail::checkRange("GoalBookOptions", "period_s", period_s, 0, true, 10, false);
  detail::checkRange("GoalBookOptions", "max_ahead_s", max_ahead_s, 0, false, 3600, false);
  detail::checkRange("GoalBookOptions", "max_pending", static_cast<double>(max_pending), 1, false,
                     64, false);
  detail::checkRange("GoalBookOptions", "goals", static_cast<double>(goals), 1, false, 1024, false);
}

namespace {
const GoalBookOptions& validated(const GoalBookOptions& o) {
  o.validate();
  return o;
}
}  // namespace

GoalBook::GoalBook(const GoalBookOptions& options) : opt_(validated(options)) {}

uint64_t GoalBook::tickOf(const HeldGoals& s) const {
  return tickAtOrAfter(s.stampSeconds(), opt_.period_s);
}

GoalVerdict GoalBook::counted(GoalVerdict v) {
  ++counts_[static_cast<size_t>(v)];
  return v;
}

uint64_t GoalBook::dropped() const {
  uint64_t d = 0;
  for (size_t v = 0; v < 8; ++v)
    if (v != static_cast<size_t>(GoalVerdict::kNew) &&
        v != static_cast<size_t>(GoalVerdict::kRepeat))
      d += counts_[v];
  return d;
}

GoalVerdict GoalBook::offer(HeldGoals set, double now_s, bool authentic) {
  if (!authentic) return counted(GoalVerdict::kUnauthenticated);
  bool well_formed = set.goals.size() == opt_.goals && set.stamp_ns > 0;
  // Finite in single precision, as observations hold it: a goal that is NaN or inf as a double
  // is so as a float too, and a double beyond float's range (1e300) becomes inf there.
  for (const Vec2& g : set.goals) well_formed = well_formed && g.cast<float>().allFinite();
  if (!well_formed) return counted(GoalVerdict::kMalformed);
  if (set.stampSeconds() > now_s + opt_.max_ahead_s) return counted(GoalVerdict::kTooFarAhead);
  if (have_current_ && set.stamp_ns < sets_.front().stamp_ns) return counted(GoalVerdict::kStale);
  for (HeldGoals& h : sets_) {
    if (h.stamp_ns != set.stamp_ns) continue;
    if (!h.sameSet(set)) return counted(GoalVerdict::kConflict);
    h.received_s = now_s;
    return counted(GoalVerdict::kRepeat);
  }
  set.received_s = now_s;
  const int64_t stamp = set.stamp_ns;
  const auto at = std::find_if(sets_.begin(), sets_.end(),
                               [&](const HeldGoals& h) { return stamp < h.stamp_ns; });
  sets_.insert(at, std::move(set));
  const size_t waiting = sets_.size() - (have_current_ ? 1 : 0);
  if (waiting > opt_.max_pending) {  // the latest-stamped one goes: the soonest due stay
    const bool it_is_the_new_one = sets_.back().stamp_ns == stamp;
    sets_.pop_back();
    counted(GoalVerdict::kOverflow);
    if (it_is_the_new_one) return GoalVerdict::kOverflow;
  }
  return counted(GoalVerdict::kNew);
}

const HeldGoals* GoalBook::atTick(uint64_t k) {
  size_t at = sets_.size();
  for (size_t a = 0; a < sets_.size(); ++a)
    if (tickOf(sets_[a]) <= k) at = a;
  if (at == sets_.size()) return have_current_ ? &sets_.front() : nullptr;
  sets_.erase(sets_.begin(), sets_.begin() + static_cast<std::ptrdiff_t>(at));  // superseded
  have_current_ = true;
  return &sets_.front();
}

const HeldGoals* GoalBook::current() const {
  return have_current_ ? &sets_.front() : nullptr;
}

}  // namespace fcmnet::sim
