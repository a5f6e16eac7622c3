#pragma once
/// @file world_stepper.h
/// What the world node decides, without ROS (docs/design.md §5, "Where the world's decisions
/// live"): which action is accepted for which (episode, step) and when a step's actions are all in
/// (ActionGate), and how the arena is stepped: the wait for a step's actions, lockstep or a fixed
/// rate, episode ends, resets, per-episode results and the run's summary (WorldStepper).
///
/// Neither owns a thread, clock or transport. The caller passes `now` (a time point of the steady
/// clock, or any fake one in tests) and carries out what they decide: fcmnet::bridge::WorldNode
/// publishes the observations of the step the gate is open for, waits on its condition variable
/// until the gate is complete or its deadline has passed, applies the actions close() gives, and
/// publishes the step's and the episode's results. The gate is shared with the action callbacks:
/// the caller holds its own lock around every call; the stepper (and its arena) belongs to the
/// thread that steps it. Tested with a fake clock in test/unit/test_sim_world_stepper.cpp.

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "fcmnet/core/step_key.h"
#include "fcmnet/sim/arena.h"

namespace fcmnet::sim {

/// A robot's action as it arrived on robot_<topic robot>/action (fcmnet/Action's fields).
struct ActionOffer {
  uint32_t robot = 0;   ///< the robot index the action claims
  uint32_t action = 0;  ///< 0..kNumActions-1
  uint64_t episode = 0;
  uint32_t step = 0;
  /// The message's sizes fit an action (its logits: none or kNumActions): false makes it
  /// malformed before its tag is computed (size before cost).
  bool sized = true;
  uint64_t run_nonce = 0;  ///< the run the action names (fcmnet/Action's run_nonce)
  /// Its authenticity comes from its tag (or it is this process's own object): its run is
  /// checked. false: an untagged action that a team without ~require_auth lets in (no run).
  bool carries_run = false;
};

/// The world's acceptance rule for an action, in this order: malformed (another robot's index
/// than the topic's, an action outside 0..4, sizes that are not an action's), unauthenticated,
/// for another step (late, early, a replay of an old step, or none is open), a repeat (this
/// robot's action for the step is already in: the first one counts).
/// Then (docs/security.md, "Runs"; after the tag): of another run (a tagged action of a run other
/// than the world's: a replay from an earlier run), too far ahead (beyond the step window,
/// kStepWindowAhead, after the step the world waits for or last waited for); both before "another
/// step".
enum class ActionVerdict {
  kAccepted,
  kMalformed,
  kUnauthenticated,
  kOtherStep,
  kRepeat,
  kOtherRun,
  kTooFar
};

/// The rule for an action `a` on robot `robot`'s topic while the world waits for step
/// (`episode`, `step`) (`open`: it waits at all), `have_action`: robot's action for it is already
/// in. `authentic()` says whether the action passes the team's authentication (its tag); it is
/// called only for a well-formed action. `run_nonce`: the world's run (0: none, a world without a
/// team key: no run is checked); (episode, step) are the step last opened when none is open.
/// `num_actions`: the task's action count (kNumActions in the path-finding arena; a SMAC map's).
template <class Authentic>
ActionVerdict checkAction(int robot, const ActionOffer& a, bool open, uint64_t episode,
                          uint32_t step, bool have_action, Authentic&& authentic,
                          uint64_t run_nonce = 0, int num_actions = kNumActions) {
  if (static_cast<int64_t>(a.robot) != robot || a.action >= static_cast<uint32_t>(num_actions) ||
      !a.sized)
    return ActionVerdict::kMalformed;
  if (!authentic()) return ActionVerdict::kUnauthenticated;
  if (run_nonce != 0 && a.carries_run && a.run_nonce != run_nonce) return ActionVerdict::kOtherRun;
  if (stepWindow(true, episode, step, a.episode, a.step, kStepWindowAhead) == StepWindow::kTooFar)
    return ActionVerdict::kTooFar;
  if (!open || a.episode != episode || a.step != step) return ActionVerdict::kOtherStep;
  if (have_action) return ActionVerdict::kRepeat;
  return ActionVerdict::kAccepted;
}

/// The world's wait for one step's actions: open for one (episode, step) at a time, the first
/// valid action of each robot kept, everything else counted as rejected or unauthenticated; on
/// close a missing action is a no-op (0), counted as missed.
class ActionGate {
 public:
  using Clock = std::chrono::steady_clock;
  using TimePoint = Clock::time_point;

  /// Counters since start, per robot (fcmnet/WorldStats' fields of the same names).
  struct Counters {
    std::vector<uint32_t> missed;           ///< the deadline passed without the robot's action
    std::vector<uint32_t> rejected;         ///< malformed, for another step or a repeat
    std::vector<uint32_t> unauthenticated;  ///< no valid tag under the team key
    std::vector<uint32_t> other_run;        ///< validly tagged, of another run (kOtherRun)
    std::vector<uint32_t> future;           ///< beyond the step window ahead (kTooFar)
  };

  /// `num_actions`: the task's (checkAction). @throw std::invalid_argument for robots < 1 or
  /// num_actions < 1.
  explicit ActionGate(int robots, int num_actions = kNumActions);

  /// Waits for step (episode, step) from now on; forgets the actions of the step before. Until
  /// setDeadline, the deadline is TimePoint::max().
  void open(uint64_t episode, uint32_t step);
  /// The step's actions are due by `deadline`.
  void setDeadline(TimePoint deadline) { deadline_ = deadline; }
  /// The world's run (its announced nonce; 0, the default: no run is checked): a tagged action
  /// of another run is kOtherRun.
  void setRun(uint64_t run_nonce) { run_nonce_ = run_nonce; }
  uint64_t run() const { return run_nonce_; }

  /// An action on robot `robot`'s topic: the verdict (checkAction), counted when it is not
  /// accepted. `authentic()`: as checkAction's. A topic robot outside 0..robots-1 is malformed
  /// (and not counted: there is no such robot).
  template <class Authentic>
  ActionVerdict offer(int robot, const ActionOffer& a, Authentic&& authentic) {
    if (robot < 0 || robot >= n_) return ActionVerdict::kMalformed;
    const size_t r = static_cast<size_t>(robot);
    const ActionVerdict v =
        checkAction(robot, a, open_, episode_, step_, actions_[r] >= 0, authentic, run_nonce_, A_);
    if (v == ActionVerdict::kUnauthenticated)
      ++counters_.unauthenticated[r];
    else if (v == ActionVerdict::kOtherRun)
      ++counters_.other_run[r];
    else if (v == ActionVerdict::kTooFar)
      ++counters_.future[r];
    else if (v != ActionVerdict::kAccepted)
      ++counters_.rejected[r];
    else {
      actions_[r] = static_cast<int>(a.action);
      ++received_;
    }
    return v;
  }

  /// Every robot's action for the open step is in.
  bool complete() const { return open_ && received_ == n_; }
  /// Wait no longer at `now`: complete, or the deadline has passed.
  bool due(TimePoint now) const { return complete() || now >= deadline_; }
  TimePoint deadline() const { return deadline_; }
  bool isOpen() const { return open_; }
  uint64_t episode() const { return episode_; }
  uint32_t step() const { return step_; }

  /// Ends the wait: writes the n actions to apply into `actions` (a missing one: `missing`, by
  /// default 0, the arena's no-op; counted as missed) and returns how many were missing. From now
  /// on every action is for another step, until the next open(). @throw std::logic_error when no
  /// step is open.
  uint32_t close(std::vector<int>& actions, int missing = 0);

  const Counters& counters() const { return counters_; }
  int robots() const { return n_; }
  int numActions() const { return A_; }

 private:
  int n_;
  int A_;
  bool open_ = false;
  uint64_t episode_ = 0;
  uint32_t step_ = 0;
  uint64_t run_nonce_ = 0;
  TimePoint deadline_ = TimePoint::max();
  std::vector<int> actions_;  ///< -1: none yet for the open step
  int received_ = 0;
  Counters counters_;
};

/// How the world steps: the arena, the pace and the episodes.
struct WorldStepperOptions {
  ArenaOptions arena;
  uint64_t seed = 0;
  double rate_hz = 0.0;  ///< 0: lockstep (step as soon as every action is in); else a fixed rate
  double max_rate_hz = 0.0;  ///< lockstep only: start a step at most this often (0: no cap)
  double deadline_s = 1.0;   ///< wait for a step's actions at most this long [s]
  int64_t max_episodes = 0;  ///< finished() after this many episodes; 0: never
};

/// An episode that ended (fcmnet/EpisodeResult's fields).
struct EpisodeEnd {
  uint64_t episode = 0;
  uint32_t length = 0;  ///< steps taken
  bool success = false;
  std::vector<double> returns;  ///< undiscounted, per robot
  uint32_t missed_actions = 0;  ///< in this episode
  double wall_time_s = 0.0;     ///< from the episode's start to its end, on the caller's clock
  double sim_time_s = 0.0;      ///< the world's time at its end (total steps · dt)
};

/// One step of the arena (fcmnet/WorldStats' step fields).
struct StepOutcome {
  uint64_t episode = 0;  ///< the arena's episode and step count after the step, before a reset
  uint32_t step = 0;
  uint64_t total_steps = 0;
  double sim_time_s = 0.0;          ///< after the step
  std::optional<EpisodeEnd> ended;  ///< the step ended the episode (the arena is reset)
};

/// What the world's markers show, copied out of the arena and the stepper.
struct WorldSnapshot {
  std::vector<Vec2> positions, goals;  ///< per robot [m]
  double robot_radius_m = 0.05;
  double success_radius_m = 0.1;
  uint64_t episode = 0;
  int step = 0;
  uint64_t episodes_done = 0, successes = 0;
};

/// What the world node's loop asks of the task it steps (the path-finding arena: WorldStepper;
/// a SMAC map: train::SmacWorldStepper, fcmnet/train/smac_world.h): the step the gate waits for,
/// the pace, the step itself and the run's results. Each member is WorldStepper's, documented
/// there. Belongs to one thread.
class SteppedWorld {
 public:
  using Clock = std::chrono::steady_clock;
  using TimePoint = Clock::time_point;
  virtual ~SteppedWorld() = default;
  virtual int numAgents() const = 0;
  virtual int numActions() const = 0;
  /// The action stood in for a missing one (ActionGate::close's `missing`).
  virtual int missingAction() const { return 0; }
  virtual double simTime() const = 0;
  virtual uint64_t episodesDone() const = 0;
  virtual uint64_t successes() const = 0;
  virtual bool finished() const = 0;
  virtual void start(TimePoint now) = 0;
  virtual uint64_t currentEpisode() const = 0;
  virtual uint32_t currentStep() const = 0;
  virtual double actionWaitS() const = 0;
  virtual TimePoint actionDeadline(TimePoint published) const = 0;
  virtual StepOutcome step(const std::vector<int>& actions, uint32_t missed, TimePoint now) = 0;
  virtual std::optional<EpisodeEnd> reset(TimePoint now) = 0;
  virtual TimePoint nextStepAt(TimePoint started, TimePoint now) = 0;
  virtual std::string summaryJson(const ActionGate::Counters& counters) const = 0;
};

/// The arena stepped as the world node steps it. Belongs to one thread.
class WorldStepper final : public SteppedWorld {
 public:
  using Clock = std::chrono::steady_clock;
  using TimePoint = Clock::time_point;

  /// @throw std::invalid_argument for invalid arena options or a negative rate or deadline.
  explicit WorldStepper(const WorldStepperOptions& options);

  const Arena& arena() const { return arena_; }
  int numAgents() const override { return arena_.numAgents(); }
  int numActions() const override { return kNumActions; }
  const WorldStepperOptions& options() const { return opt_; }
  /// The world's time now: total steps · dt [s] (the stamp of what the world publishes).
  double simTime() const override { return static_cast<double>(total_steps_) * opt_.arena.dt_s; }
  uint64_t totalSteps() const { return total_steps_; }
  uint64_t episodesDone() const override { return episodes_done_; }
  uint64_t successes() const override { return successes_; }
  /// max_episodes episodes are done.
  bool finished() const override {
    return opt_.max_episodes > 0 && episodes_done_ >= static_cast<uint64_t>(opt_.max_episodes);
  }

  /// The run (and its first episode's wall time) starts at `now`; a fixed rate's ticks count
  /// from it.
  void start(TimePoint now) override;
  /// The step the arena is in: the (episode, step) the gate waits for.
  uint64_t currentEpisode() const override { return arena_.episode(); }
  uint32_t currentStep() const override { return static_cast<uint32_t>(arena_.stepCount()); }
  /// How long a step waits for its actions: deadline_s, and at a fixed rate at most one period.
  double actionWaitS() const override {
    return period_s_ > 0 ? std::min(opt_.deadline_s, period_s_) : opt_.deadline_s;
  }
  /// The deadline of a step whose observations went out at `published`.
  TimePoint actionDeadline(TimePoint published) const override;

  /// Applies the n `actions` (0..4); `missed`: how many of them stood in for a missing action.
  /// At an episode's end records its result and resets the arena.
  StepOutcome step(const std::vector<int>& actions, uint32_t missed, TimePoint now) override;
  /// A reset request (~reset): ends the current episode as unsuccessful when it has taken a step
  /// (its result), and starts a new one.
  std::optional<EpisodeEnd> reset(TimePoint now) override;

  /// When the next step may start, for a step that started at `started` and ended at `now`: at a
  /// fixed rate the next tick (or `now` when the world is behind: the ticks then count from now),
  /// in capped lockstep `started` + 1 / max_rate_hz, else `now`. Call once per step.
  TimePoint nextStepAt(TimePoint started, TimePoint now) override;

  /// Robots, goals, sizes and counts for the markers.
  WorldSnapshot snapshot() const;
  /// The run's summary as one JSON line (docs/training.md, "Episode summaries"; the action
  /// counters summed over the robots).
  std::string summaryJson(const ActionGate::Counters& counters) const override;

 private:
  EpisodeEnd endEpisode(bool success, TimePoint now);

  WorldStepperOptions opt_;
  Arena arena_;
  double period_s_ = 0.0;
  double min_period_s_ = 0.0;
  TimePoint next_tick_{};
  TimePoint episode_start_{};
  uint64_t total_steps_ = 0;
  uint64_t episodes_done_ = 0, successes_ = 0;
  double sum_lengths_ = 0, sum_sq_lengths_ = 0;
  uint32_t episode_missed_ = 0;
  std::vector<double> returns_;
};

}  // namespace fcmnet::sim
