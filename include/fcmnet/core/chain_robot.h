#pragma once
/// @file chain_robot.h
/// One robot of a distributed FCMNet team as a node runs it (docs/design.md §5), without ROS:
/// the chain protocol (chain_protocol.h) plus everything a node decides around it, so that the
/// node only converts, subscribes and publishes:
///
/// - its life: observations that come before start() (the node is still setting up its topics)
///   or after stop() are ignored, uncounted; channel messages are taken from construction on
///   (early ones are buffered) until stop();
/// - the time: every decision reads the injected clock (`now`), so the tests run it on a fake one;
/// - the deadlines: wakeAt() is when a deadline thread must look again (the protocol's next
///   deadline, else kIdleWake from now), expireDue() what it then does; runDeadlines() is that
///   thread's loop, which an observation wakes only when its step's first deadline is earlier
///   than the one the thread sleeps until (a wake per robot and step costs more than its cells);
/// - the order of what it hands on: each call's decisions go to ChainOutputs in the order the
///   protocol made them (the messages a step sent before it finished, then the step, then the
///   rest), under the robot's lock, so a step's report never overtakes its messages;
/// - the inbox gate of a node that hands messages over to another thread (gateMessage /
///   gateObservation, called in the receiving thread without the robot's lock): with a team key
///   it refuses untagged, forged and replayed messages and observations before they take a
///   sender's share of the hand-off, and adds what it refused to the protocol's counters at the
///   robot's next call;
/// - the weights: the checks' outcome counted in order (unsigned, not newer, mismatched), a
///   waiter for the first weights, the switch at a step boundary (the protocol's).
///
/// Thread-safe: one mutex guards the protocol (ChainOutputs runs under it, so it must not call
/// back into the robot), the gate has a leaf lock of its own. fcmnet::bridge::PolicyNode is the
/// ROS adapter. Tested with a fake clock in test/unit/test_protocol_chain_robot.cpp.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <utility>

#include "fcmnet/core/chain_protocol.h"
#include "fcmnet/core/run_follow.h"
#include "fcmnet/core/team_auth.h"

namespace fcmnet {

/// Where a ChainRobot's decisions go (a node: its publishers), called under the robot's lock.
class ChainOutputs {
 public:
  virtual ~ChainOutputs() = default;
  /// A message for robot `msg.receiver`'s inbox (tagged by the protocol where it tags).
  virtual void send(ChainMessage&& msg) = 0;
  /// A step that ended: its action (unless `step.publish_action` is false) and its report.
  virtual void finished(const ChainProtocol::FinishedStep& step) = 0;
  /// An input or a deadline failed with `e` (`doing`: "handling a message", "handling an
  /// observation", "at a deadline"); what it had decided is dropped and the robot goes on.
  virtual void error(const char* doing, const std::exception& e) = 0;
};

/// The inbox gate's verdict on a message or an observation in the receiving thread.
enum class GateVerdict { kPass, kUnauthenticated, kStale, kMalformed, kFuture, kOtherRun };

class ChainRobot {
 public:
  using Clock = ChainProtocol::Clock;
  using TimePoint = ChainProtocol::TimePoint;
  using Now = std::function<TimePoint()>;
  /// A deadline thread with no deadline to wait for looks again after this long.
  static constexpr std::chrono::milliseconds kIdleWake{200};
  /// waitForModel() looks at `keep_waiting` this often.
  static constexpr std::chrono::milliseconds kWaitSlice{100};

  /// `outputs` must outlive the robot; `now` is its clock (default: the steady clock; the
  /// deadline thread waits on the steady clock, so a fake clock is only for the tests, which call
  /// expireDue() themselves).
  ChainRobot(const ChainProtocolOptions& options, ChainOutputs& outputs, Now now = nullptr);
  ChainRobot(const ChainRobot&) = delete;
  ChainRobot& operator=(const ChainRobot&) = delete;

  TimePoint now() const { return now_(); }

  // Start-up and shutdown.
  /// Installs the weights a node starts with (a file or a seed). @throw as installModel.
  void installModel(std::unique_ptr<ActorModel> model, uint32_t version);
  /// Waits until a model is installed (offerModel), `until` passes on the robot's clock or
  /// `keep_waiting` says no (looked at every kWaitSlice); whether there is a model.
  bool waitForModel(TimePoint until, const std::function<bool()>& keep_waiting);
  /// From now on observations start steps.
  void start();
  /// From now on every input is ignored; runDeadlines() returns.
  void stop();
  /// Whether the node hands messages over through the gate (then an observation also advances
  /// the gate's replay window). Set before the first input.
  void useGate(bool on) { gated_ = on; }

  // Inputs (any thread).
  /// A validated observation of step (episode, step): whether it was taken (false: ignored
  /// before start() or after stop()).
  /// `avail`: the step's action mask (ChainProtocol::observe; null: every action).
  bool observe(uint64_t episode, uint32_t step, const float* obs, const uint8_t* avail = nullptr);
  /// An observation that failed validation: counted (as malformed) unless ignored, as observe.
  bool observationMalformed();
  /// An observation without a valid tag under the team key (counted).
  void observationUnauthenticated();

  // The run (docs/security.md, "Runs"; run_follow.h).
  /// A run announcement (`own`: the world's object in this process): RunFollower's verdict under
  /// the team key. A newer run is adopted at once (ChainProtocol::adoptRun: its nonce in every
  /// message from now on, the observations' window and the early buffer start afresh; the gate's
  /// replay window and observation window too); a refused one is counted. Without a team key
  /// nothing is adopted (and nothing counted): an unauthenticated robot has no run.
  RunFollower::Verdict offerRunAnnouncement(const AnnouncedRun& a, bool own);
  /// The run this robot follows (0: none yet).
  uint64_t runNonce() const;
  /// Whether an authentic observation (a valid tag, or the world's own object) of run
  /// `run_nonce` is of this robot's run; else it is counted (dropped_other_run). Untagged
  /// observations that the team lets in have no run: do not ask.
  bool observationOfRun(uint64_t run_nonce);
  /// An incoming message (ChainProtocol::receive). After stop() it is ignored: an accepted check.
  ChainCheck receive(ChainMessage msg);

  // The inbox gate (the receiving thread; never takes the robot's lock).
  /// A message before it takes its sender's share: first its shape (validateChainMessage against
  /// the installed model's: sizes, channel, position; kMalformed, counted, before any tag is
  /// computed; no weights yet: malformed, as the protocol says); then a message that claims to be a
  /// peer's (its sender's caller id) must, with a team key, carry a valid tag unless `own` (a
  /// peer's object handed over in-process: authentic) or untagged messages are allowed; a verified
  /// one must be of this robot's run (kOtherRun, counted) and new (ReplayGuard: once per sender,
  /// step and channel, within the step window). Sets `m.tag_verified` for the protocol. Others
  /// pass to the protocol, which counts them.
  GateVerdict gateMessage(ChainMessage& m, bool own);
  /// An observation of step (episode, step) before it takes its share: with a team key it must
  /// be `own` (the world's object, in-process) or carry a tag (`tagged`) that `tag_valid()`
  /// verifies, unless untagged ones are allowed; an authentic one must be of this robot's run
  /// (`run_nonce`; kOtherRun, counted) and newer than the last
  /// one passed and within the step window after it (ObservationWindow: kStale for a replay,
  /// kFuture for one too far ahead, both counted; the re-sync rule lets a restarted world through
  /// and makes the robot's next observe() of that step re-sync the protocol and the replay guard).
  GateVerdict gateObservation(uint64_t episode, uint32_t step, uint64_t run_nonce, bool own,
                              bool tagged, const std::function<bool()>& tag_valid);
  /// A message (`message`) or an observation its sender's share of the hand-off had no room for.
  void gateOverflow(bool message);

  // Weights.
  /// A weights message without a valid signature under the weights public key (counted as
  /// received, rejected and unsigned).
  void weightsUnsigned(uint32_t version);
  /// A weights message of `version` (counted as received): whether it is newer than the newest
  /// accepted one (else it needs no checking: a latched repeat).
  bool weightsNewer(uint32_t version);
  /// Checked weights: ChainProtocol::offerModel (installed at once or at the end of the step);
  /// an installed one ends waitForModel().
  ChainProtocol::Offer offerModel(std::unique_ptr<ActorModel> model, uint32_t version,
                                  std::string* why);
  /// A weights message that failed its checks (counted).
  void weightsRejected();

  // Deadlines.
  /// Gives up on every input whose deadline has passed (ChainProtocol::expire at now()).
  void expireDue();
  /// When a deadline thread must look again: the next deadline, else now() + kIdleWake.
  TimePoint wakeAt() const;
  /// The deadline thread's loop (steady clock): sleeps until wakeAt(), then expireDue(); returns
  /// after stop().
  void runDeadlines();

  // What it runs.
  bool hasModel() const;
  uint32_t weightsVersion() const;
  int channels() const;
  std::string describe() const;  ///< the model config in words
  /// The installed model's observation size and action count (0, 0 without weights).
  std::pair<int, int> inputSizes() const;
  ChainProtocol::Counters counters() const;
  /// The caller ids of the peers (fixed at construction).
  const std::vector<std::string>& peerCallerIds() const { return peers_; }
  /// Runs `f` under the robot's lock: no output is handed on meanwhile.
  void exclusive(const std::function<void()>& f) {
    std::lock_guard<std::mutex> lock(mutex_);
    f();
  }

 private:
  /// Adds what the gate refused to the protocol's counters (mutex_ held).
  void flushGate();
  /// Hands `decisions_` on in order, then clears it (mutex_ held).
  void dispatch();
  /// Runs `decide` (mutex_ held), then dispatch(); on an exception drops the decisions and
  /// reports it.
  void decideAndDispatch(const char* doing, const std::function<void()>& decide);

  ChainOutputs& out_;
  Now now_;
  const std::vector<std::string> peers_;
  const std::shared_ptr<const TeamKey> key_;
  const bool require_auth_;
  const std::string ns_;  ///< the team namespace, in every tag
  bool gated_ = false;

  mutable std::mutex mutex_;  ///< guards everything below but the gate
  std::condition_variable cv_;
  bool started_ = false, stopped_ = false;
  /// When the deadline thread wakes up next (min() while it is awake).
  TimePoint armed_until_ = TimePoint::min();
  ChainProtocol protocol_;
  ChainProtocol::Decisions decisions_;
  RunFollower follower_;

  // The gate: its replay guard and the newest observation it passed (under gate_mutex_, a leaf),
  // and what it refused (until flushGate).
  std::mutex gate_mutex_;
  ReplayGuard gate_replay_;
  ObservationWindow gate_obs_window_;
  uint64_t gate_run_nonce_ = 0;  ///< the run followed (as the protocol's)
  bool gate_resync_ = false;     ///< the gate re-synced to (gate_resync_episode_, _step_)
  uint64_t gate_resync_episode_ = 0;
  uint32_t gate_resync_step_ = 0;
  /// The model's shapes for the gate's size check (set when weights are installed; robots 0: none).
  std::atomic<int> shape_robots_{0}, shape_hidden_{0}, shape_bits_{0};
  std::atomic<uint64_t> gate_unauthenticated_{0}, gate_stale_{0}, gate_overflow_msgs_{0},
      gate_overflow_obs_{0}, gate_obs_unauthenticated_{0}, gate_obs_stale_{0}, gate_malformed_{0},
      gate_obs_future_{0}, gate_other_run_{0}, gate_obs_other_run_{0};
  /// Records the installed model's shapes for the gate (mutex_ held).
  void noteShapes();
};

}  // namespace fcmnet
