#include "fcmnet/core/chain_robot.h"

#include <utility>

namespace fcmnet {

ChainRobot::ChainRobot(const ChainProtocolOptions& options, ChainOutputs& outputs, Now now)
    : out_(outputs),
      now_(now ? std::move(now) : Now([] { return Clock::now(); })),
      peers_(options.peer_caller_ids),
      key_(options.team_key),
      require_auth_(options.require_auth),
      ns_(options.team_namespace),
      protocol_(options),
      follower_(options.team_namespace),
      gate_obs_window_(ChainProtocol::kMaxStepsAhead, options.resync_after) {}

void ChainRobot::noteShapes() {
  if (!protocol_.hasModel()) return;
  const ModelConfig& c = protocol_.model().config();
  shape_hidden_ = protocol_.channels() > 0 ? c.hidden : 0;
  shape_bits_ = c.bits;
  shape_robots_ = c.num_agents;
}

void ChainRobot::installModel(std::unique_ptr<ActorModel> model, uint32_t version) {
  std::lock_guard<std::mutex> lock(mutex_);
  protocol_.installModel(std::move(model), version);
  noteShapes();
  cv_.notify_all();
}

bool ChainRobot::waitForModel(TimePoint until, const std::function<bool()>& keep_waiting) {
  std::unique_lock<std::mutex> lock(mutex_);
  // In slices, so that a shutdown (keep_waiting) while waiting ends the wait at once.
  while (!protocol_.hasModel() && !stopped_ && now_() < until && keep_waiting())
    cv_.wait_for(lock, kWaitSlice);
  return protocol_.hasModel();
}

void ChainRobot::start() {
  std::lock_guard<std::mutex> lock(mutex_);
  started_ = true;
}

void ChainRobot::stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopped_ = true;
  }
  cv_.notify_all();
}

void ChainRobot::flushGate() {
  if (!gated_) return;
  if (const uint64_t k = gate_unauthenticated_.exchange(0))
    protocol_.messageDropped(ChainCheck::kUnauthenticated, k);
  if (const uint64_t k = gate_stale_.exchange(0))
    protocol_.messageDropped(ChainCheck::kAccepted, k);
  const uint64_t om = gate_overflow_msgs_.exchange(0), oo = gate_overflow_obs_.exchange(0);
  if (om + oo) protocol_.overflowed(om, oo);
  if (const uint64_t k = gate_obs_unauthenticated_.exchange(0))
    protocol_.observationUnauthenticated(k);
  if (const uint64_t k = gate_obs_stale_.exchange(0)) protocol_.observationStale(k);
  if (const uint64_t k = gate_malformed_.exchange(0))
    protocol_.messageDropped(ChainCheck::kMalformed, k);
  if (const uint64_t k = gate_obs_future_.exchange(0)) protocol_.observationFuture(k);
  if (const uint64_t k = gate_other_run_.exchange(0))
    protocol_.messageDropped(ChainCheck::kOtherRun, k);
  if (const uint64_t k = gate_obs_other_run_.exchange(0)) protocol_.observationOtherRun(k);
}

void ChainRobot::dispatch() {
  ChainProtocol::Decisions& d = decisions_;
  size_t sent = 0;
  auto sendUpTo = [&](size_t end) {
    for (; sent < end; ++sent) out_.send(std::move(d.sends[sent]));
  };
  for (const ChainProtocol::FinishedStep& f : d.finished) {
    sendUpTo(f.after_sends);
    out_.finished(f);
  }
  sendUpTo(d.sends.size());
  d.clear();
}

void ChainRobot::decideAndDispatch(const char* doing, const std::function<void()>& decide) {
  try {
    flushGate();
    decide();
    dispatch();
  } catch (const std::exception& e) {
    decisions_.clear();
    out_.error(doing, e);
  }
}

bool ChainRobot::observe(uint64_t episode, uint32_t step, const float* obs, const uint8_t* avail) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (stopped_ || !started_) return false;
  decideAndDispatch("handling an observation", [&] {
    if (gated_ && key_) {
      // The gate re-synced to this observation (a restarted world): so do the protocol and the
      // replay guard, whose window would otherwise stay at the old numbering.
      std::lock_guard<std::mutex> gate(gate_mutex_);
      if (gate_resync_ && gate_resync_episode_ == episode && gate_resync_step_ == step) {
        gate_resync_ = false;
        protocol_.resyncObservations();
        gate_replay_ = ReplayGuard();
      }
    }
    uint64_t e0 = 0, e = 0;
    uint32_t s0 = 0, s = 0;
    const bool had = protocol_.referenceStep(&e0, &s0);
    protocol_.observe(episode, step, obs, now_(), decisions_, avail);
    if (gated_ && key_ && protocol_.referenceStep(&e, &s)) {
      // The gate's replay window follows this robot's steps (after a re-sync of the protocol
      // without the gate, from scratch: its old window is of the old numbering).
      std::lock_guard<std::mutex> gate(gate_mutex_);
      if (had && (e < e0 || (e == e0 && s < s0))) gate_replay_ = ReplayGuard();
      gate_replay_.advance(e, s);
    }
  });
  // The deadline thread sleeps until the earliest deadline it knew of, which is earlier than
  // this step's unless it had none (then it sleeps long): wake it only then.
  if (protocol_.nextDeadline() < armed_until_) cv_.notify_all();
  return true;
}

bool ChainRobot::observationMalformed() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (stopped_ || !started_) return false;
  flushGate();
  protocol_.observationMalformed();
  return true;
}

void ChainRobot::observationUnauthenticated() {
  std::lock_guard<std::mutex> lock(mutex_);
  protocol_.observationUnauthenticated();
}

RunFollower::Verdict ChainRobot::offerRunAnnouncement(const AnnouncedRun& a, bool own) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!key_) return RunFollower::Verdict::kUnauthenticated;
  const RunFollower::Verdict v = follower_.offer(key_.get(), a, own);
  if (v == RunFollower::Verdict::kAdopted) {
    decideAndDispatch("adopting a run", [&] {
      protocol_.adoptRun(a.run_nonce, decisions_);
      std::lock_guard<std::mutex> gate(gate_mutex_);
      gate_run_nonce_ = a.run_nonce;
      gate_replay_ = ReplayGuard();  // of the old run's numbering
      gate_obs_window_.reset();
      gate_resync_ = false;
    });
  } else if (v != RunFollower::Verdict::kRepeat) {
    protocol_.announcementRefused();
  }
  return v;
}

uint64_t ChainRobot::runNonce() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return protocol_.runNonce();
}

bool ChainRobot::observationOfRun(uint64_t run_nonce) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (run_nonce == protocol_.runNonce()) return true;
  if (!stopped_ && started_) protocol_.observationOtherRun();
  return false;
}

ChainCheck ChainRobot::receive(ChainMessage msg) {
  std::lock_guard<std::mutex> lock(mutex_);
  ChainCheck check;
  if (stopped_) return check;
  decideAndDispatch("handling a message",
                    [&] { check = protocol_.receive(std::move(msg), decisions_); });
  return check;
}

GateVerdict ChainRobot::gateMessage(ChainMessage& m, bool own) {
  // Size before cost: the shape against the model's before any tag is computed.
  const int robots = shape_robots_;
  if (gated_ &&
      (robots == 0 ||
       !validateChainMessage(m, robots, shape_hidden_, shape_bits_, protocol_.index()).empty())) {
    ++gate_malformed_;
    return GateVerdict::kMalformed;
  }
  const bool claims_peer = m.sender < peers_.size() && m.caller_id == peers_[m.sender];
  if (!claims_peer || !key_) return GateVerdict::kPass;
  // A message that claims to be a peer's (the share one can claim): its tag decides here, so
  // that a flood of forgeries or replays never takes the peer's share.
  const bool tagged = !m.mac.empty();
  const bool valid = own || (tagged && verifyChainMessage(*key_, m, ns_));
  if (!own && !valid && (tagged || require_auth_)) {
    ++gate_unauthenticated_;
    return GateVerdict::kUnauthenticated;
  }
  m.tag_verified = valid;
  if (valid) {
    std::lock_guard<std::mutex> lock(gate_mutex_);
    if (m.run_nonce != gate_run_nonce_) {
      ++gate_other_run_;  // a replay from another run (or a peer that has not adopted it yet)
      return GateVerdict::kOtherRun;
    }
    if (!gate_replay_.accept(m.sender, m.episode, m.step, m.channel)) {
      ++gate_stale_;  // a repeat, or for a step before this robot's
      return GateVerdict::kStale;
    }
  }
  return GateVerdict::kPass;
}

GateVerdict ChainRobot::gateObservation(uint64_t episode, uint32_t step, uint64_t run_nonce,
                                        bool own, bool tagged,
                                        const std::function<bool()>& tag_valid) {
  if (!key_) return GateVerdict::kPass;
  const bool valid = own || (tagged && tag_valid());
  if (!valid && (tagged || require_auth_)) {
    ++gate_obs_unauthenticated_;
    return GateVerdict::kUnauthenticated;
  }
  if (!valid) return GateVerdict::kPass;  // untagged, and the team allows it
  // Authentic observations are the world's, one per step in order: pass only a newer one (a
  // replay is an older step's) within the step window (ObservationWindow, re-sync included).
  std::lock_guard<std::mutex> lock(gate_mutex_);
  if (run_nonce != gate_run_nonce_) {
    ++gate_obs_other_run_;
    return GateVerdict::kOtherRun;
  }
  switch (gate_obs_window_.check(episode, step)) {
    case ObservationWindow::kStale:
      ++gate_obs_stale_;
      return GateVerdict::kStale;
    case ObservationWindow::kTooFar:
      ++gate_obs_future_;
      return GateVerdict::kFuture;
    case ObservationWindow::kResync:
      gate_resync_ = true;
      gate_resync_episode_ = episode;
      gate_resync_step_ = step;
      return GateVerdict::kPass;
    case ObservationWindow::kTake:
      break;
  }
  return GateVerdict::kPass;
}

void ChainRobot::gateOverflow(bool message) {
  ++(message ? gate_overflow_msgs_ : gate_overflow_obs_);
}

void ChainRobot::weightsUnsigned(uint32_t version) {
  std::lock_guard<std::mutex> lock(mutex_);
  protocol_.weightsOffered(version);  // counted as received
  protocol_.weightsUnsigned();
}

bool ChainRobot::weightsNewer(uint32_t version) {
  std::lock_guard<std::mutex> lock(mutex_);
  return protocol_.weightsOffered(version);
}

ChainProtocol::Offer ChainRobot::offerModel(std::unique_ptr<ActorModel> model, uint32_t version,
                                            std::string* why) {
  std::lock_guard<std::mutex> lock(mutex_);
  const ChainProtocol::Offer offer = protocol_.offerModel(std::move(model), version, why);
  if (offer == ChainProtocol::Offer::kInstalled) {
    noteShapes();
    cv_.notify_all();
  }
  return offer;
}

void ChainRobot::weightsRejected() {
  std::lock_guard<std::mutex> lock(mutex_);
  protocol_.weightsRejected();
}

void ChainRobot::expireDue() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (stopped_) return;
  decideAndDispatch("at a deadline", [&] { protocol_.expire(now_(), decisions_); });
}

ChainRobot::TimePoint ChainRobot::wakeAt() const {
  std::lock_guard<std::mutex> lock(mutex_);
  const TimePoint next = protocol_.nextDeadline();
  return next == TimePoint::max() ? now_() + kIdleWake : next;
}

void ChainRobot::runDeadlines() {
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stopped_) {
    TimePoint next = protocol_.nextDeadline();
    if (next == TimePoint::max()) next = now_() + kIdleWake;
    armed_until_ = next;
    cv_.wait_until(lock, next);
    armed_until_ = TimePoint::min();  // awake: it looks at the deadlines before sleeping
    if (stopped_) break;
    decideAndDispatch("at a deadline", [&] { protocol_.expire(now_(), decisions_); });
  }
}

bool ChainRobot::hasModel() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return protocol_.hasModel();
}

uint32_t ChainRobot::weightsVersion() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return protocol_.weightsVersion();
}

int ChainRobot::channels() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return protocol_.channels();
}

std::string ChainRobot::describe() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return protocol_.hasModel() ? protocol_.model().config().describe() : "no weights";
}

std::pair<int, int> ChainRobot::inputSizes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!protocol_.hasModel()) return {0, 0};
  const ModelConfig& c = protocol_.model().config();
  return {c.obsDim(), c.num_actions};
}

ChainProtocol::Counters ChainRobot::counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return protocol_.counters();
}

}  // namespace fcmnet
