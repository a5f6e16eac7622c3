#pragma once
/// @file deploy_control.h
/// A deployed robot's control-step rules (deploy_adapter.h, "Safety"), ROS-free: at each control
/// tick whether the robot hands its policy an observation and what it sends its base, and, when
/// the step's action comes back, whether that action goes out.
///
/// - No observation can be built (the own pose is missing or older than ~stale_s, a needed goal
///   is missing or cannot be transformed, the observation is not finite): no step, a zero Twist.
/// - The goals are held but stale (not re-received within ~goal_stale_s), or the robot is stopped
///   (~stop): the step runs as usual on the goals held, and its action is replaced by a zero
///   Twist (a hold). So the robot's cells keep running, the team's chain stays whole and every
///   robot's step window (ChainProtocol: at most kStepWindowAhead steps ahead) keeps up with the
///   ticks while the world runs on: at the first tick after the goals are received again the
///   step acts. A robot that skipped its steps instead came back with step ids far ahead of its
///   window: its first resync_after - 1 observations were dropped (each a missed step), its
///   peers' first messages were dropped as too far ahead (lost: more missed steps), so it sent
///   zero Twists for several periods more: for all of a short freshness (issue: the rostest
///   deploy_goal_stale's robots that took no step after the goals were re-sent).
/// - The step's action has not come by the next tick: a no-op (as world_node applies), or a zero
///   Twist while holding or stopped or after max_missed_steps missed steps in a row; a step that
///   lost a channel message to its deadline is a missed step too.
///
/// Not thread-safe: the adapter calls it under its lock.

#include <cstdint>

namespace fcmnet::bridge {

/// What a robot has for its observation at a tick.
enum class DeployInputs {
  kNone,  ///< no observation can be built (pose or goal missing, stale pose, not finite)
  kHeld,  ///< an observation on goals held but stale (~goal_stale_s): step, send zeros
  kFresh  ///< an observation on fresh goals
};

/// What the robot sends its base at a point of the control step.
enum class DeploySend {
  kNothing,  ///< nothing (a step is pending, or none was)
  kZero,     ///< a zero Twist
  kNoop,     ///< the command of action 0 (no force) from the pending step's state
  kAction    ///< the step's action (and its ~latency message)
};
const char* toString(DeploySend s);

class DeployControl {
 public:
  /// @throw std::invalid_argument when max_missed_steps < 1.
  explicit DeployControl(int max_missed_steps);

  /// A tick starts: when the previous step's action never came, that step is a missed one and
  /// the result is what to send in its place (kNoop or kZero); else kNothing.
  DeploySend tickStart(bool stopped);
  /// The tick's inputs: true: hand the policy the observation (a step is pending); false: no
  /// step, send a zero Twist.
  bool observe(DeployInputs inputs);
  /// The pending step's report came back; `lost`: a channel message lost to its deadline. What
  /// to send: kAction or kZero; kNothing when no step was pending (a late or foreign report).
  DeploySend stepDone(bool lost, bool stopped);

  bool pending() const { return pending_; }
  /// Missed steps in a row (no action by the next tick, or a lost message).
  int missed() const { return missed_; }
  /// Whether the last tickStart or stepDone made missed() reach max_missed_steps.
  bool justReachedLimit() const { return just_reached_; }

 private:
  DeploySend missedOne(bool stopped);

  int max_missed_;
  int missed_ = 0;
  bool pending_ = false;
  bool hold_ = false;  ///< the pending step's action is replaced by zeros (goals stale)
  bool just_reached_ = false;
};

}  // namespace fcmnet::bridge
