#pragma once
/// @file goal_book.h
/// Deploy mode's goals as one robot holds them (docs/security.md, "Deploy mode: stop and goals"),
/// ROS-free: the sets a deploy_node has received from one goal source (robot j's goal topic, or
/// the tagged whole sets of `goal_set`), which of them is in effect at a control tick, and what
/// an arriving set may do to them.
///
/// A set has a stamp T (nanoseconds); it takes effect at the first tick at or after T, and the
/// newest set whose tick has come is in effect. The book's rules for an arriving set, in order:
/// - unauthenticated (the caller's verdict: no or a wrong tag where tags are required): dropped;
/// - malformed (a stamp <= 0, a goal that is not finite, in double or in single precision as
///   observations hold it, the wrong number of goals): dropped;
/// - too far ahead: stamped more than `max_ahead_s` after now: dropped, so a set that would wait
///   for hours cannot sit in the book;
/// - stale: older than the set in effect: dropped;
/// - a repeat (the stamp, frame and goals of a held set): refreshes that set's receipt time (the
///   issuers re-publish their set as a heartbeat, ~goal_stale_s);
/// - a conflict (the stamp of a held set, other goals or frame): dropped, never a replacement;
/// - otherwise new: held. At most `max_pending` sets wait for their tick besides the one in
///   effect; past that the one stamped latest is dropped (counted as overflow; it may be the new
///   one), so no run of future sets can push out the set in effect or the next one due.
/// Every dropped set is counted by its verdict.

#include <cstddef>
#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include "fcmnet/sim/arena.h"

namespace fcmnet::sim {

/// One goal set from one source: the goals in their frame (not yet transformed), its stamp.
struct HeldGoals {
  int64_t stamp_ns = 0;
  std::string frame;
  std::vector<Vec2> goals;
  double received_s = 0.0;  ///< the last (re-)receipt (ros::Time seconds)
  double stampSeconds() const { return static_cast<double>(stamp_ns) * 1e-9; }
  /// The same set: stamp, frame and goals bit for bit (receipt times aside).
  bool sameSet(const HeldGoals& o) const;
};

enum class GoalVerdict {
  kNew,
  kRepeat,
  kUnauthenticated,
  kMalformed,
  kTooFarAhead,
  kStale,
  kConflict,
  kOverflow
};
/// "new", "repeat", "unauthenticated", ...: the counter's name.
const char* toString(GoalVerdict v);

struct GoalBookOptions {
  double period_s = 0.1;     ///< the control period (0, 10] [s]
  double max_ahead_s = 10.;  ///< a set stamped further ahead than this is dropped, [0, 3600] [s]
  size_t max_pending = 4;    ///< sets held besides the one in effect, [1, 64]
  size_t goals = 1;          ///< goals per set (1: a robot's topic; n: whole sets), >= 1
  /// @throw std::invalid_argument naming the field, the value and the allowed range.
  void validate() const;
};

class GoalBook {
 public:
  /// @throw std::invalid_argument for invalid options.
  explicit GoalBook(const GoalBookOptions& options);
  const GoalBookOptions& options() const { return opt_; }

  /// A set arriving at now_s (ros::Time seconds); `authentic`: the caller's verdict on its tag
  /// (true where no tag is required). Returns what the book did with it (and counts it).
  GoalVerdict offer(HeldGoals set, double now_s, bool authentic = true);
  /// The set in effect at control tick k (the newest whose tick has come), nullptr when none;
  /// the sets it supersedes are forgotten.
  const HeldGoals* atTick(uint64_t k);
  /// The set that atTick chose last (nullptr before any).
  const HeldGoals* current() const;
  /// Sets held (the one in effect and those waiting).
  size_t held() const { return sets_.size(); }
  /// How many sets got verdict v.
  uint64_t count(GoalVerdict v) const { return counts_[static_cast<size_t>(v)]; }
  /// Sets dropped for any reason (every verdict but new and repeat).
  uint64_t dropped() const;

 private:
  uint64_t tickOf(const HeldGoals& s) const;
  GoalVerdict counted(GoalVerdict v);

  GoalBookOptions opt_;
  std::deque<HeldGoals> sets_;  ///< by stamp, oldest first; sets_[0] is in effect once chosen
  bool have_current_ = false;   ///< sets_.front() is the set atTick chose
  uint64_t counts_[8] = {};
};

}  // namespace fcmnet::sim
