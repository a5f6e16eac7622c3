#pragma once
/// @file goal_relay.h
/// Deploy mode's goal sets (docs/design.md §5, "Goals come as sets"), ROS-free: tracking the
/// set the team is on from the goals seen on the robots' goal topics, and turning one robot's
/// tool goal (rviz's "2D Nav Goal" for that robot) into a whole new set with one stamp.
///
/// A goal set is n goals (world frame) with one stamp T; it takes effect at the first control
/// tick at or after T (tickAtOrAfter), and a newer stamp supersedes an older set. A robot never
/// reads its own goal, so changing one goal means re-publishing every goal with a new stamp:
/// GoalRelay::toolGoal keeps the others' goals, replaces robot i's, and stamps the set so that it
/// begins on a tick of its own (at least `lead_s` ahead of now, and after the current set's tick,
/// so the team starts a new episode on it).

#include <cstdint>
#include <map>
#include <optional>
#include <vector>

#include "fcmnet/sim/arena.h"

namespace fcmnet::sim {

/// n goals (world frame) with one stamp.
struct StampedGoalSet {
  double stamp_s = 0.0;
  std::vector<Vec2> goals;
};

/// The newest complete goal set seen: goals arrive one robot at a time (robot j's topic); a set
/// is complete once every robot's goal with that stamp has arrived. Stamps older than the
/// current set's are ignored; a few incomplete newer stamps are held (the oldest dropped).
class GoalSetTracker {
 public:
  /// @throw std::invalid_argument unless robots >= 1.
  explicit GoalSetTracker(int robots);
  int robots() const { return n_; }
  /// Robot j's goal with stamp `stamp_s` (a re-publication of the current set is a no-op).
  /// Returns true when it completes a set newer than the current one, which becomes current.
  /// @throw std::invalid_argument for j out of range.
  bool observe(int j, double stamp_s, const Vec2& goal);
  /// Makes `set` current (a set published by the caller itself), when newer than the current.
  bool adopt(const StampedGoalSet& set);
  bool haveSet() const { return have_; }
  /// The current set (meaningful with haveSet()).
  const StampedGoalSet& current() const { return current_; }

 private:
  struct Partial {
    std::vector<Vec2> goals;
    std::vector<bool> have;
    int count = 0;
  };
  static constexpr size_t kMaxPartial = 8;
  int n_;
  bool have_ = false;
  StampedGoalSet current_;
  std::map<double, Partial> partial_;  ///< by stamp
};

struct GoalRelayOptions {
  int robots = 5;         ///< [1, 64]
  double period_s = 0.1;  ///< the team's control period (0, 10] [s]
  double lead_s = 0.3;    ///< a tool set begins at least this far ahead of now, [0, 60] [s]
  /// @throw std::invalid_argument naming the field, the value and the allowed range.
  void validate() const;
};

/// One tool goal -> a whole set with a new common stamp.
class GoalRelay {
 public:
  /// @throw std::invalid_argument for invalid options.
  explicit GoalRelay(const GoalRelayOptions& options);
  const GoalRelayOptions& options() const { return opt_; }
  /// A goal seen on robot j's goal topic (as GoalSetTracker::observe).
  bool observe(int j, double stamp_s, const Vec2& goal) {
    return tracker_.observe(j, stamp_s, goal);
  }
  /// Makes `set` current (an initial set the relay publishes itself, e.g. from a YAML file).
  bool adopt(const StampedGoalSet& set) { return tracker_.adopt(set); }
  /// Robot i's tool goal at time now_s: the current set with goal i replaced, stamped
  /// `nextStamp(now_s)`, which becomes current; nothing while some robot's goal is unknown (no
  /// complete set seen yet: tool goals are collected until every robot has one, see missing()).
  /// @throw std::invalid_argument for i out of range or a non-finite goal.
  std::optional<StampedGoalSet> toolGoal(int i, const Vec2& goal, double now_s);
  /// The stamp a set issued at now_s gets: half a period before tick k = max(tickAtOrAfter(now +
  /// lead), tickAtOrAfter(current stamp) + 1), so the set begins at tick k (its episode) and its
  /// stamp is never that of a set stamped on a tick (base_sim_node's): two issuers' sets that
  /// begin at the same tick are ordered the same way by every robot (the tick-stamped one newer).
  double nextStamp(double now_s) const;
  /// Robots whose goal is not known yet (empty once a complete set is current).
  std::vector<int> missing() const;
  bool haveSet() const { return tracker_.haveSet(); }
  const StampedGoalSet& current() const { return tracker_.current(); }

 private:
  GoalRelayOptions opt_;
  GoalSetTracker tracker_;
  std::vector<Vec2> collected_;  ///< tool goals before any complete set
  std::vector<bool> have_collected_;
};

}  // namespace fcmnet::sim
