#pragma once
/// @file chain_protocol.h
/// The per-robot chain protocol of a distributed FCMNet team (docs/design.md §5), without ROS:
/// which step a robot is in, which channel messages the step needs and from whom (the StepKey's
/// order, chain and loss), the buffer of messages that come before their step's observation, the
/// deadlines (the message into chain position p is due p · message_deadline_s after the
/// observation; after that it is lost: zeros, as a message dropped in training), the rejection
/// and counting of late, duplicate, early, spoofed and malformed messages, abandoning a step when
/// a newer observation comes, and switching weights at a step boundary only.
///
/// ChainProtocol owns no thread, clock or transport: the caller hands it observations, messages
/// and the time (`now`, a time point of any clock it likes; tests pass a fake one), holds its own
/// lock around every call, and carries out what it decides (Decisions: the cells it ran and why,
/// the messages to send and the finished steps to report). fcmnet::ChainRobot (chain_robot.h)
/// runs it as a node does (its lock and clock, the deadline thread's loop, the order of the
/// outputs, the inbox gate), and fcmnet::bridge::PolicyNode is their ROS adapter;
/// bridge::replayBag and the tests use the same acceptance rule (checkChainMessage). With a team
/// key (ChainProtocolOptions::team_key, fcmnet/core/team_auth.h) it tags the messages it sends and
/// the acceptance rule checks the tags of those it receives (docs/security.md). Tested with a fake
/// clock in test/unit/test_protocol_chain_{inbox,auth,team}.cpp.

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <tuple>
#include <vector>

#include "fcmnet/core/random.h"
#include "fcmnet/core/robot_step.h"

namespace fcmnet {

class TeamKey;  // fcmnet/core/team_auth.h

/// One hop of a channel, as the protocol sees it: the (h, c) or bits of the sender's cell on
/// `channel`, for the cell of `receiver` at chain `position` (1..n-1) of step (episode, step).
/// The field widths are those of the wire format (fcmnet/ChannelMessage).
struct ChainMessage {
  uint64_t episode = 0;
  uint32_t step = 0;
  uint8_t channel = 0;
  uint16_t sender = 0;
  uint16_t receiver = 0;
  uint8_t position = 0;
  WireMessage payload;
  /// The run the sender follows (the world's announced run nonce; docs/security.md, "Runs"):
  /// inside the tag, and checked against the receiver's run. 0: none adopted.
  uint64_t run_nonce = 0;
  /// Authentication tag (team_auth.h: crypto_auth over encodeChainMessage); empty: untagged.
  std::vector<uint8_t> mac;
  /// Who sent it, as the transport saw it (ROS: the publishing node's name, its caller id).
  /// Outgoing messages leave it empty.
  std::string caller_id;
  /// Set by a transport that has already checked `mac` under the protocol's own team key (the
  /// policy node's inbox gate, ~callbacks spinner / team): the acceptance rule does not check it
  /// again.
  bool tag_verified = false;
};

/// The shape of a channel message for a team of `robots`, cells of `hidden` floats and `bits`
/// encoded bits (0: real-valued), addressed to `receiver`: channel and position in range, the
/// receiver, a sender other than the receiver, payload sizes and finite values (wireMessageError,
/// the check RobotStep applies), values within kMaxChannelH / kMaxChannelC. Empty when valid,
/// else what is wrong.
std::string validateChainMessage(const ChainMessage& msg, int robots, int hidden, int bits,
                                 int receiver);
/// Bounds of a real-valued message's payload: an LSTM cell's |h| <= 1 and, after T <= 15 cells
/// from a zero state, |c| <= T; 1e4 is a generous bound (see fcmnet/bridge/conversions.h).
constexpr float kMaxChannelH = 1.0f;
constexpr float kMaxChannelC = 1e4f;

/// The team's namespace prefix, from a robot node's namespace: "/team/robot_2" -> "/team/" for
/// robot 2; "/" when the namespace does not end in robot_<index>. Always ends in '/'.
std::string teamPrefix(const std::string& robot_namespace, int index);
/// The caller id that robot `j`'s messages must come from:
/// `<team_prefix>robot_<j>/<peer_node_name>` (one node per robot), or, with `peers_in_process`
/// (team_node: every robot is an object in one node), that node's own name `process_caller_id`.
std::string peerCallerId(const std::string& team_prefix, int j, const std::string& peer_node_name,
                         bool peers_in_process, const std::string& process_caller_id);

/// What the acceptance rule says about an incoming message.
struct ChainCheck {
  enum Verdict { kAccepted, kMalformed, kSpoofed, kUnauthenticated, kOtherRun };
  Verdict verdict = kAccepted;
  std::string why;  ///< empty when accepted
  bool accepted() const { return verdict == kAccepted; }
};
/// The one acceptance rule for a message into robot `receiver`'s inbox, whatever its step:
/// well-formed for the model (validateChainMessage; a model without channels accepts none), the
/// sender is the receiver's predecessor at the stated chain position of that step's chain (order
/// from StepKey{seed, episode, step}), and its caller id is `peer_caller_ids[sender]` (else
/// spoofed). With a `team_key`, its `mac` must be a valid tag (verifyChainMessage), else
/// unauthenticated; an untagged message (empty mac) passes only when `require_auth` is false. The
/// tag is checked in the run the message names (its run_nonce) of team `team_namespace`; with
/// `run_nonce` (the receiver's run), an authentic message (a valid tag, or tag_verified) that names
/// another run is kOtherRun (a replay from another run; untagged messages have no run to check).
/// Malformed is checked first, then spoofed, then the tag, then the run.
ChainCheck checkChainMessage(const ChainMessage& msg, const ActorModel& model, uint64_t seed,
                             int receiver, const std::vector<std::string>& peer_caller_ids,
                             const TeamKey* team_key = nullptr, bool require_auth = true,
                             const std::string& team_namespace = "/",
                             const uint64_t* run_nonce = nullptr);

/// The step window of a robot's observations (the same stepWindow() as its channel messages):
/// against the newest observation it took, one of the current or an older step is stale, one more
/// than `max_ahead` steps ahead (same episode; in the next episode: its steps below `max_ahead`)
/// is too far ahead, so that one far-future observation cannot make every real one after it
/// stale. Re-sync: `resync_after` consecutive out-of-window observations (stale or too far) that
/// follow one another (each within the window after the one before it, as a world's steps do) are
/// a world that restarted (episode ids from 0 again) or a robot that missed more than the window:
/// the last of them is taken and the window follows it. A taken observation breaks the run.
class ObservationWindow {
 public:
  enum Verdict { kTake, kStale, kTooFar, kResync };
  ObservationWindow(uint64_t max_ahead, uint64_t resync_after)
      : max_ahead_(max_ahead), resync_after_(resync_after) {}
  /// The verdict on an observation of (episode, step); kTake and kResync move the window to it.
  Verdict check(uint64_t episode, uint64_t step);
  /// Forgets the reference: the next observation is taken whatever its step.
  void reset() {
    have_ = false;
    run_ = 0;
  }

 private:
  uint64_t max_ahead_, resync_after_;
  bool have_ = false;
  uint64_t episode_ = 0, step_ = 0;  ///< the newest taken
  uint64_t run_ = 0;                 ///< consecutive out-of-window ones that follow one another
  uint64_t run_episode_ = 0, run_step_ = 0;  ///< the last of them
};

struct ChainProtocolOptions {
  int index = 0;                     ///< this robot
  int robots = 5;                    ///< team size n
  uint64_t seed = 0;                 ///< step-key seed, the same on every robot
  double message_deadline_s = 0.02;  ///< per chain position [s]
  double drop_outgoing_prob = 0.0;   ///< fault injection: this robot fails to send a message
  bool greedy = true;                ///< argmax (true) or sample the action from the step key
  /// [j]: the caller id robot j's messages must come from (peerCallerId); n entries.
  std::vector<std::string> peer_caller_ids;
  /// The team key (team_auth.h): outgoing messages are tagged with it and incoming ones checked
  /// against it. Null: messages go untagged and tags are not checked (an unauthenticated team).
  std::shared_ptr<const TeamKey> team_key;
  /// With a team key: false also accepts untagged messages (a team part-way through adopting
  /// keys); a message with a tag must still carry a valid one.
  bool require_auth = true;
  /// With a team key: false leaves outgoing messages untagged for the transport to tag where
  /// needed (team_node: only messages someone outside the process may read; own_messages.h).
  bool tag_outgoing = true;
  /// The team's namespace (teamPrefix: ends in '/'): part of every tag (docs/security.md, "Runs").
  std::string team_namespace = "/";
  /// With a team key: drop authentic messages of another run than the adopted one (adoptRun;
  /// kOtherRun). false (a bag replay of one recorded run): tags are checked in the run each names.
  bool check_run = true;
  /// Observations: this many consecutive out-of-window ones that follow one another re-sync the
  /// robot to them (ObservationWindow: a restarted world). [2, 1000].
  uint32_t resync_after = 3;
};

class ChainProtocol {
 public:
  using Clock = std::chrono::steady_clock;
  using TimePoint = Clock::time_point;

  /// What happened to the message into a cell (the values of fcmnet/PolicyStep's constants).
  enum Status : uint8_t { kFirst = 0, kReceived = 1, kLostDeadline = 2, kLostInjected = 3 };

  /// Counters since start (the fields of fcmnet/PolicyStep of the same names).
  struct Counters {
    uint64_t steps = 0;
    uint64_t messages_sent = 0;
    uint64_t messages_received = 0;
    uint64_t lost_deadline = 0;
    uint64_t lost_injected = 0;
    uint64_t dropped_malformed = 0;  ///< observations and messages
    uint64_t dropped_spoofed = 0;
    uint64_t dropped_unauthenticated = 0;  ///< no valid tag under the team key
    uint64_t dropped_stale = 0;   ///< late, duplicate, for a finished step or from the past
    uint64_t dropped_future = 0;  ///< messages and observations too far ahead, or the buffer full
    uint64_t steps_abandoned = 0;
    uint64_t bytes_sent = 0;
    uint64_t weights_received = 0;
    uint64_t weights_rejected = 0;
    uint64_t weights_unsigned = 0;  ///< of the rejected: no valid signature (weights public key)
    uint64_t weights_switches = 0;
    uint64_t observations_unauthenticated = 0;  ///< no valid tag under the team key
    uint64_t observations_stale = 0;     ///< a repeat of the current or an older step (a replay)
    uint64_t dropped_overflow = 0;       ///< a sender's share of the hand-off queue was full
    uint64_t dropped_other_run = 0;      ///< authentic messages and observations of another run
    uint64_t runs_adopted = 0;           ///< runs adopted (adoptRun)
    uint64_t announcements_refused = 0;  ///< run announcements refused (RunFollower)
  };

  /// A cell this robot ran: channel, and what came in (the message, or zeros and why).
  struct ChannelRun {
    int channel = 0;
    Status status = kFirst;
  };

  /// A step that ended: the action to publish (unless abandoned) and the step's report.
  struct FinishedStep {
    uint64_t episode = 0;
    uint32_t step = 0;
    bool publish_action = true;  ///< false: abandoned (a newer observation came first)
    int action = 0;
    std::vector<float> logits;
    std::vector<int16_t> predecessor;  ///< per channel; -1 where first
    std::vector<uint8_t> status;       ///< per channel: Status
    uint32_t weights_version = 0;      ///< of the weights that computed it
    uint64_t run_nonce = 0;            ///< the run the step was in (its action names it)
    TimePoint observed_at{};           ///< `now` of the step's observation
    Counters counters;                 ///< after this step
    size_t after_sends = 0;  ///< how many of Decisions::sends come before it (publish in order)
  };

  /// What one call decided, in order. Reused between calls (clear() keeps the capacity).
  struct Decisions {
    std::vector<ChannelRun> runs;
    std::vector<ChainMessage> sends;  ///< each to robot `receiver`'s inbox
    std::vector<FinishedStep> finished;
    void clear() {
      runs.clear();
      sends.clear();
      finished.clear();
    }
  };

  /// Messages may arrive before this robot's own observation of their step: those at most
  /// kMaxStepsAhead steps ahead (same episode) or at the start of the next episode are kept, up to
  /// kMaxBuffered of them, the first one for each (step, channel) (a repeat is stale). Observations
  /// have the same window (ObservationWindow), and so has the inbox gate's ReplayGuard: one
  /// constant, not a parameter, so that the three cannot disagree.
  static constexpr uint64_t kMaxStepsAhead = kStepWindowAhead;
  static constexpr size_t kMaxBuffered = 256;

  /// @throw std::invalid_argument for an index outside [0, robots), peer_caller_ids not of n, or
  /// resync_after outside [2, 1000].
  explicit ChainProtocol(const ChainProtocolOptions& options);

  /// Weights. A model must be installed (installModel) before the first observation.
  bool hasModel() const { return model_ != nullptr; }
  const ActorModel& model() const { return *model_; }
  uint32_t weightsVersion() const { return weights_version_; }
  /// Runs `model` (for this team size) from now on, keeping the self-memory; no step may be in
  /// progress. Counts a switch when it replaces a model. @throw std::logic_error mid-step.
  void installModel(std::unique_ptr<ActorModel> model, uint32_t version);
  /// A weights message of `version` arrived (counted): whether it is newer than the newest
  /// accepted one (else it needs no checking: a latched repeat).
  bool weightsOffered(uint32_t version);
  /// A checked model of `version`: installed at once when no step is in progress, else at the end
  /// of the current one (a later offer replaces a pending one).
  enum class Offer { kInstalled, kPending, kNotNewer, kMismatch };
  /// kMismatch (counted as rejected, `why` says why) when its config differs from the running
  /// model's.
  Offer offerModel(std::unique_ptr<ActorModel> model, uint32_t version, std::string* why = nullptr);
  /// A weights message that failed its checks (counted).
  void weightsRejected() { ++counters_.weights_rejected; }
  /// A weights message without a valid signature under the weights public key (counted as
  /// rejected and as unsigned).
  void weightsUnsigned() {
    ++counters_.weights_rejected;
    ++counters_.weights_unsigned;
  }

  /// This robot's observation of step (episode, step) at `now` (obs_dim floats, already
  /// validated). Out of the step window (ObservationWindow) it is ignored: a repeat of the current
  /// or an older step counted stale, one too far ahead counted in dropped_future; a re-sync
  /// (resync_after of them in a row) is taken as a newer one. A newer one
  /// abandons a step in progress (its pending cells run with zeros, its memory is kept, its action
  /// is not published). Starts the step: first cells, injected losses and buffered messages run at
  /// once. `avail` [the model's num_actions] (null: every action): the actions the task allows
  /// this step (train/task.h's mask, e.g. SMAC's); the step's action is chosen among them.
  void observe(uint64_t episode, uint32_t step, const float* obs, TimePoint now, Decisions& out,
               const uint8_t* avail = nullptr);
  /// An observation that failed validation (counted as malformed).
  void observationMalformed() { ++counters_.dropped_malformed; }
  /// An observation without a valid tag under the team key (counted).
  void observationUnauthenticated(uint64_t count = 1) {
    counters_.observations_unauthenticated += count;
  }
  /// Observations dropped before they reached observe() as repeats of older steps (counted).
  void observationStale(uint64_t count = 1) { counters_.observations_stale += count; }
  /// Observations dropped before they reached observe() as too far ahead (counted).
  void observationFuture(uint64_t count = 1) { counters_.dropped_future += count; }
  /// The next observation is taken whatever its step (the inbox gate re-synced to it).
  void resyncObservations() { obs_window_.reset(); }
  /// Follows run `run_nonce` from now on (a validly tagged, newer announcement: RunFollower): its
  /// nonce goes into every message sent, and authentic messages of other runs are dropped. A new
  /// run numbers its episodes afresh: a step in progress is abandoned (not published), the early
  /// buffer and the self-memory are cleared, and the next observation is taken whatever its step
  /// (the re-sync without waiting for resync_after). Counted in runs_adopted.
  void adoptRun(uint64_t run_nonce, Decisions& out);
  uint64_t runNonce() const { return run_nonce_; }
  /// Authentic observations of another run dropped before observe() (counted).
  void observationOtherRun(uint64_t count = 1) { counters_.dropped_other_run += count; }
  /// A run announcement refused (RunFollower: counted).
  void announcementRefused(uint64_t count = 1) { counters_.announcements_refused += count; }
  /// Messages the transport dropped before receive() (the inbox gate: counted as received and by
  /// `verdict`; kAccepted stands for a duplicate or an old step, counted stale).
  void messageDropped(ChainCheck::Verdict verdict, uint64_t count = 1);
  /// Messages (`messages`) and observations the transport dropped because their sender's share
  /// of the hand-off queue was full (counted).
  void overflowed(uint64_t messages, uint64_t observations) {
    counters_.messages_received += messages;
    counters_.dropped_overflow += messages + observations;
  }

  /// An incoming message (checkChainMessage; then used at once, buffered for a future step, or
  /// dropped and counted). A message is late only once expire() has passed its deadline.
  ChainCheck receive(ChainMessage msg, Decisions& out);

  /// Gives up on every pending input whose deadline is <= now (zeros, in chain order of the
  /// channels), which may finish the step.
  void expire(TimePoint now, Decisions& out);
  /// The earliest deadline of a pending input; TimePoint::max() when none.
  TimePoint nextDeadline() const;

  bool active() const { return active_; }
  /// The step this robot is in, else the last one it finished; false when none yet.
  bool referenceStep(uint64_t* episode, uint32_t* step) const {
    const StepId& r = active_ ? current_ : finished_;
    *episode = r.episode;
    *step = static_cast<uint32_t>(r.step);
    return active_ || have_finished_;
  }
  const Counters& counters() const { return counters_; }
  int channels() const { return channels_; }
  int robots() const { return n_; }
  int index() const { return opt_.index; }
  const std::vector<std::string>& peerCallerIds() const { return opt_.peer_caller_ids; }
  /// Messages held for future steps.
  size_t buffered() const { return early_.size(); }

 private:
  struct StepId {
    uint64_t episode = 0;
    uint64_t step = 0;
    bool operator<(const StepId& o) const {
      return episode != o.episode ? episode < o.episode : step < o.step;
    }
    bool operator==(const StepId& o) const { return episode == o.episode && step == o.step; }
  };
  void startStep(uint64_t episode, uint32_t step, const float* obs, TimePoint now, Decisions& out);
  void finishStep(bool publish_action, Decisions& out);
  void runChannel(int k, const WireMessage* in, Status status, Decisions& out);
  bool channelPending(int k) const;

  ChainProtocolOptions opt_;
  int n_;
  int channels_ = 0;
  std::unique_ptr<ActorModel> model_;  // replaced only between steps
  std::vector<uint8_t> avail_;         ///< the current step's action mask (empty: none)
  std::unique_ptr<RobotStep> step_;    // uses *model_
  uint32_t weights_version_ = 0;       ///< of model_
  uint32_t newest_version_ = 0;        ///< newest accepted (== weights_version_ unless pending)
  std::unique_ptr<ActorModel> next_model_;  ///< accepted during a step: installed at its end
  uint32_t next_version_ = 0;

  ObservationWindow obs_window_;
  uint64_t run_nonce_ = 0;  ///< the run followed (adoptRun); 0: none yet
  bool active_ = false;
  bool have_episode_ = false;
  uint64_t episode_ = 0;
  StepId current_, finished_;
  bool have_finished_ = false;
  StepKey key_;
  TimePoint t_obs_{};
  std::vector<TimePoint> deadline_;
  std::vector<uint8_t> status_;
  std::vector<int16_t> pred_;
  int pending_ = 0;
  std::map<std::tuple<uint64_t, uint64_t, int>, ChainMessage> early_;
  Rng drop_rng_;
  Counters counters_;
};

}  // namespace fcmnet
