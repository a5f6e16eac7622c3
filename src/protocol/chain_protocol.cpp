#include "fcmnet/core/chain_protocol.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "fcmnet/core/team_auth.h"

namespace fcmnet {

std::string validateChainMessage(const ChainMessage& msg, int robots, int hidden, int bits,
                                 int receiver) {
  const WireMessage& w = msg.payload;
  if (msg.channel >= robots)
    return "unknown channel " + std::to_string(msg.channel) + " (team of " +
           std::to_string(robots) + ")";
  if (msg.receiver != receiver)
    return "receiver " + std::to_string(msg.receiver) + " is not this robot (" +
           std::to_string(receiver) + ")";
  if (msg.sender >= robots || msg.sender == receiver)
    return "invalid sender " + std::to_string(msg.sender);
  if (msg.position < 1 || msg.position >= robots)
    return "invalid chain position " + std::to_string(msg.position);
  // sizes and finite values: the check RobotStep::runChannel applies
  const std::string payload = wireMessageError(w, hidden, bits);
  if (!payload.empty() || bits > 0) return payload;
  // Finite but beyond what an LSTM cell can send (kMaxChannelH / kMaxChannelC).
  auto outside = [](const char* name, size_t k, float v, float bound) {
    std::ostringstream os;
    os << name << "[" << k << "] = " << v << " is outside [" << -bound << ", " << bound
       << "], the range of an LSTM cell's " << name;
    return os.str();
  };
  for (size_t k = 0; k < w.h.size(); ++k) {
    if (std::fabs(w.h[k]) > kMaxChannelH) return outside("h", k, w.h[k], kMaxChannelH);
    if (std::fabs(w.c[k]) > kMaxChannelC) return outside("c", k, w.c[k], kMaxChannelC);
  }
  return "";
}

std::string teamPrefix(const std::string& ns, int index) {
  const std::string mine = "robot_" + std::to_string(index);
  std::string prefix = "/";
  if (ns.size() >= mine.size() && ns.compare(ns.size() - mine.size(), mine.size(), mine) == 0)
    prefix = ns.substr(0, ns.size() - mine.size());
  if (prefix.empty() || prefix.back() != '/') prefix += '/';
  return prefix;
}

std::string peerCallerId(const std::string& team_prefix, int j, const std::string& peer_node_name,
                         bool peers_in_process, const std::string& process_caller_id) {
  if (peers_in_process) return process_caller_id;
  return team_prefix + "robot_" + std::to_string(j) + "/" + peer_node_name;
}

ChainCheck checkChainMessage(const ChainMessage& m, const ActorModel& model, uint64_t seed,
                             int receiver, const std::vector<std::string>& peer_caller_ids,
                             const TeamKey* team_key, bool require_auth,
                             const std::string& team_namespace, const uint64_t* run_nonce) {
  const ModelConfig& config = model.config();
  const int n = config.num_agents;
  ChainCheck c;
  c.why = validateChainMessage(m, n, config.hidden, config.bits, receiver);
  if (c.why.empty() && model.spec().numChannels() == 0) c.why = "this model has no channels";
  if (c.why.empty()) {
    // The sender must be the receiver's predecessor in that step's chain, at the stated position.
    const StepKey key{seed, m.episode, m.step};
    int order[64], chain[64];
    robotOrder(key, n, config.randomOrder(), order);
    channelChain(m.channel, order, n, chain);
    if (chain[m.position] != receiver || chain[m.position - 1] != m.sender)
      c.why = "sender " + std::to_string(m.sender) + " at position " + std::to_string(m.position) +
              " is not this robot's predecessor on channel " + std::to_string(m.channel);
  }
  if (!c.why.empty()) {
    c.verdict = ChainCheck::kMalformed;
    return c;
  }
  if (m.sender >= peer_caller_ids.size() || m.caller_id != peer_caller_ids[m.sender]) {
    c.verdict = ChainCheck::kSpoofed;
    c.why = "sender " + std::to_string(m.sender) + " but published by " + m.caller_id;
    return c;
  }
  if (team_key && !m.tag_verified && (require_auth || !m.mac.empty()) &&
      !verifyChainMessage(*team_key, m, team_namespace)) {
    c.verdict = ChainCheck::kUnauthenticated;
    c.why = m.mac.empty() ? "no authentication tag (the team requires one)"
                          : "invalid authentication tag from sender " + std::to_string(m.sender);
    return c;
  }
  // Authentic (a valid tag: not an untagged message a team without require_auth lets in): of
  // this receiver's run?
  const bool authentic = team_key && (m.tag_verified || !m.mac.empty());
  if (authentic && run_nonce && m.run_nonce != *run_nonce) {
    c.verdict = ChainCheck::kOtherRun;
    c.why = "a message of run " + std::to_string(m.run_nonce) + ", this robot follows run " +
            std::to_string(*run_nonce);
  }
  return c;
}

ObservationWindow::Verdict ObservationWindow::check(uint64_t episode, uint64_t step) {
  const StepWindow w = stepWindow(have_, episode_, step_, episode, step, max_ahead_);
  if (w == StepWindow::kAhead) {
    have_ = true;
    episode_ = episode;
    step_ = step;
    run_ = 0;
    return kTake;
  }
  // Out of the window: does it follow the previous out-of-window one, as a world's steps do?
  const bool follows = run_ > 0 && stepWindow(true, run_episode_, run_step_, episode, step,
                                              max_ahead_) == StepWindow::kAhead;
  run_ = follows ? run_ + 1 : 1;
  run_episode_ = episode;
  run_step_ = step;
  if (run_ >= resync_after_) {
    episode_ = episode;
    step_ = step;
    run_ = 0;
    return kResync;
  }
  return w == StepWindow::kTooFar ? kTooFar : kStale;
}

ChainProtocol::ChainProtocol(const ChainProtocolOptions& options)
    : opt_(options),
      n_(options.robots),
      obs_window_(kMaxStepsAhead, options.resync_after),
      deadline_(static_cast<size_t>(std::max(n_, 0))),
      status_(deadline_.size()),
      pred_(deadline_.size()),
      drop_rng_(counterHash(options.seed, 0x64726f70ULL, static_cast<uint64_t>(options.index))) {
  if (opt_.resync_after < 2 || opt_.resync_after > 1000)
    throw std::invalid_argument("chain protocol: resync_after " +
                                std::to_string(opt_.resync_after) + " is outside [2, 1000]");
  if (n_ < 1 || opt_.index < 0 || opt_.index >= n_)
    throw std::invalid_argument("chain protocol: robot " + std::to_string(opt_.index) +
                                " is not in a team of " + std::to_string(n_));
  if (static_cast<int>(opt_.peer_caller_ids.size()) != n_)
    throw std::invalid_argument("chain protocol: " + std::to_string(opt_.peer_caller_ids.size()) +
                                " peer caller ids for a team of " + std::to_string(n_));
}

void ChainProtocol::installModel(std::unique_ptr<ActorModel> model, uint32_t version) {
  if (active_) throw std::logic_error("chain protocol: weights switched mid-step");
  if (model->config().num_agents != n_)
    throw std::invalid_argument("chain protocol: weights for " +
                                std::to_string(model->config().num_agents) +
                                " robots in a team of " + std::to_string(n_));
  auto step = std::make_unique<RobotStep>(*model, opt_.index);
  if (step_) {
    step->setMemory(step_->memoryH().data(), step_->memoryC().data());
    ++counters_.weights_switches;
  }
  step_ = std::move(step);  // the old step (which uses the old model) goes first
  model_ = std::move(model);
  channels_ = model_->spec().numChannels();
  weights_version_ = version;
  newest_version_ = std::max(newest_version_, version);
}

bool ChainProtocol::weightsOffered(uint32_t version) {
  ++counters_.weights_received;
  return version > newest_version_;
}

ChainProtocol::Offer ChainProtocol::offerModel(std::unique_ptr<ActorModel> model, uint32_t version,
                                               std::string* why) {
  if (model_ && !(model->config() == model_->config())) {
    ++counters_.weights_rejected;
    if (why)
      *why = "weights version " + std::to_string(version) + " are for " +
             model->config().describe() + ", this team runs " + model_->config().describe();
    return Offer::kMismatch;
  }
  if (version <= newest_version_) return Offer::kNotNewer;
  newest_version_ = version;
  if (!model_ || !active_) {
    next_model_.reset();
    installModel(std::move(model), version);
    return Offer::kInstalled;
  }
  next_model_ = std::move(model);  // at the end of the current step
  next_version_ = version;
  return Offer::kPending;
}

bool ChainProtocol::channelPending(int k) const {
  return active_ && !step_->channelDone(k);
}

ChainCheck ChainProtocol::receive(ChainMessage m, Decisions& out) {
  ++counters_.messages_received;
  if (!model_) {
    ++counters_.dropped_malformed;
    return {ChainCheck::kMalformed, "no weights yet"};
  }
  ChainCheck check = checkChainMessage(m, *model_, opt_.seed, opt_.index, opt_.peer_caller_ids,
                                       opt_.team_key.get(), opt_.require_auth, opt_.team_namespace,
                                       opt_.check_run ? &run_nonce_ : nullptr);
  if (check.verdict == ChainCheck::kMalformed) {
    ++counters_.dropped_malformed;
    return check;
  }
  if (check.verdict == ChainCheck::kSpoofed) {
    ++counters_.dropped_spoofed;
    return check;
  }
  if (check.verdict == ChainCheck::kUnauthenticated) {
    ++counters_.dropped_unauthenticated;
    return check;
  }
  if (check.verdict == ChainCheck::kOtherRun) {
    ++counters_.dropped_other_run;
    return check;
  }
  const StepId id{m.episode, m.step};
  if (active_ && id == current_) {
    if (channelPending(m.channel)) {
      runChannel(m.channel, &m.payload, kReceived, out);
      if (pending_ == 0) finishStep(true, out);
    } else {
      ++counters_.dropped_stale;  // duplicate, late, or already given up on
    }
    return check;
  }
  const StepId ref = active_ ? current_ : finished_;
  const StepWindow w = stepWindow(active_ || have_finished_, ref.episode, ref.step, id.episode,
                                  id.step, kMaxStepsAhead);
  if (w == StepWindow::kPast || w == StepWindow::kCurrent) {
    ++counters_.dropped_stale;
    return check;
  }
  if (w == StepWindow::kTooFar || early_.size() >= kMaxBuffered) {
    ++counters_.dropped_future;
    return check;
  }
  // The first message for a (step, channel) is kept: a repeat (e.g. a replayed tagged message) is
  // stale.
  if (!early_
           .emplace(std::make_tuple(id.episode, id.step, static_cast<int>(m.channel)), std::move(m))
           .second)
    ++counters_.dropped_stale;
  return check;
}

void ChainProtocol::observe(uint64_t episode, uint32_t step, const float* obs, TimePoint now,
                            Decisions& out, const uint8_t* avail) {
  if (!model_) throw std::logic_error("chain protocol: an observation before any weights");
  const ObservationWindow::Verdict v = obs_window_.check(episode, step);
  if (v == ObservationWindow::kStale) {  // a repeat of the current step or an older one
    ++counters_.observations_stale;
    return;
  }
  if (v == ObservationWindow::kTooFar) {  // it would make every real observation stale
    ++counters_.dropped_future;
    return;
  }
  if (v == ObservationWindow::kResync) {
    // The world restarted (or this robot missed more than the window): what was buffered for the
    // old numbering means nothing in the new one.
    early_.clear();
    have_episode_ = false;  // a new episode: fresh self-memory
  }
  if (active_) {
    // The world moved on without this robot's action: complete the old step with zeros so the
    // self-memory stays consistent, but do not act on it.
    ++counters_.steps_abandoned;
    for (int k = 0; k < channels_; ++k)
      if (channelPending(k)) runChannel(k, nullptr, kLostDeadline, out);
    finishStep(false, out);
  }
  if (avail)
    avail_.assign(avail, avail + model_->config().num_actions);
  else
    avail_.clear();
  startStep(episode, step, obs, now, out);
}

void ChainProtocol::messageDropped(ChainCheck::Verdict verdict, uint64_t count) {
  counters_.messages_received += count;
  switch (verdict) {
    case ChainCheck::kMalformed:
      counters_.dropped_malformed += count;
      break;
    case ChainCheck::kSpoofed:
      counters_.dropped_spoofed += count;
      break;
    case ChainCheck::kUnauthenticated:
      counters_.dropped_unauthenticated += count;
      break;
    case ChainCheck::kAccepted:
      counters_.dropped_stale += count;
      break;
    case ChainCheck::kOtherRun:
      counters_.dropped_other_run += count;
      break;
  }
}

void ChainProtocol::adoptRun(uint64_t run_nonce, Decisions& out) {
  ++counters_.runs_adopted;
  if (active_) {
    // A step of the old run (what it still sends goes out in the old run): its messages will not
    // come, the peers follow the new run.
    ++counters_.steps_abandoned;
    for (int k = 0; k < channels_; ++k)
      if (channelPending(k)) runChannel(k, nullptr, kLostDeadline, out);
    finishStep(false, out);
  }
  run_nonce_ = run_nonce;
  // The new run numbers its episodes afresh: no reference step, nothing of the old one buffered.
  have_finished_ = false;
  early_.clear();
  obs_window_.reset();
  have_episode_ = false;
}

void ChainProtocol::startStep(uint64_t episode, uint32_t step, const float* obs, TimePoint now,
                              Decisions& out) {
  if (!have_episode_ || episode != episode_ || step == 0) step_->resetMemory();
  have_episode_ = true;
  episode_ = episode;
  current_ = {episode, step};
  key_ = StepKey{opt_.seed, episode, step};
  t_obs_ = now;
  step_->begin(obs, key_, model_->config().stochasticBits());
  active_ = true;
  pending_ = channels_;
  // Forget buffered messages of steps before this one.
  for (auto it = early_.begin(); it != early_.end();) {
    const StepId b{std::get<0>(it->first), std::get<1>(it->first)};
    if (b < current_)
      it = early_.erase(it);
    else
      ++it;
  }
  for (int k = 0; k < channels_; ++k) {
    const int p = step_->position(k);
    pred_[k] = static_cast<int16_t>(step_->predecessor(k));
    deadline_[k] = t_obs_ + std::chrono::duration_cast<Clock::duration>(
                                std::chrono::duration<double>(p * opt_.message_deadline_s));
    if (p == 0) {
      runChannel(k, nullptr, kFirst, out);
    } else if (step_->incomingLost(k)) {
      runChannel(k, nullptr, kLostInjected, out);
    } else {
      auto it = early_.find(std::make_tuple(current_.episode, current_.step, k));
      if (it != early_.end()) {
        const ChainMessage m = std::move(it->second);
        early_.erase(it);
        runChannel(k, &m.payload, kReceived, out);
      }
    }
  }
  if (pending_ == 0) finishStep(true, out);
}

void ChainProtocol::runChannel(int k, const WireMessage* in, Status status, Decisions& out) {
  WireMessage wire = step_->runChannel(k, in);
  out.runs.push_back({k, status});
  status_[k] = status;
  if (status == kLostDeadline) ++counters_.lost_deadline;
  if (status == kLostInjected) ++counters_.lost_injected;
  --pending_;
  const int succ = step_->successor(k);
  if (succ < 0 || wire.empty()) return;
  if (opt_.drop_outgoing_prob > 0 && drop_rng_.uniform() < opt_.drop_outgoing_prob) return;
  ChainMessage msg;
  msg.episode = current_.episode;
  msg.step = static_cast<uint32_t>(current_.step);
  msg.channel = static_cast<uint8_t>(k);
  msg.sender = static_cast<uint16_t>(opt_.index);
  msg.receiver = static_cast<uint16_t>(succ);
  msg.position = static_cast<uint8_t>(step_->position(k) + 1);
  msg.payload = std::move(wire);
  msg.run_nonce = run_nonce_;
  if (opt_.team_key && opt_.tag_outgoing) tagChainMessage(*opt_.team_key, msg, opt_.team_namespace);
  ++counters_.messages_sent;
  counters_.bytes_sent +=
      4 * (msg.payload.h.size() + msg.payload.c.size()) + msg.payload.bits.size();
  out.sends.push_back(std::move(msg));
}

void ChainProtocol::finishStep(bool publish_action, Decisions& out) {
  const double u = actionUniform(key_, opt_.index);
  RobotStep::Result r = step_->finish(opt_.greedy, u, avail_.empty() ? nullptr : avail_.data());
  active_ = false;
  finished_ = current_;
  have_finished_ = true;
  ++counters_.steps;
  FinishedStep f;
  f.episode = current_.episode;
  f.step = static_cast<uint32_t>(current_.step);
  f.publish_action = publish_action;
  f.action = r.action;
  f.logits = std::move(r.logits);
  f.predecessor.assign(pred_.begin(), pred_.begin() + channels_);
  f.status.assign(status_.begin(), status_.begin() + channels_);
  f.weights_version = weights_version_;
  f.run_nonce = run_nonce_;
  f.observed_at = t_obs_;
  f.counters = counters_;
  f.after_sends = out.sends.size();
  out.finished.push_back(std::move(f));
  // Step boundary: weights accepted during the step take over now.
  if (next_model_) installModel(std::move(next_model_), next_version_);
}

void ChainProtocol::expire(TimePoint now, Decisions& out) {
  if (!active_) return;
  // In chain order of deadlines: an expired input is replaced by zeros and the cell runs, so the
  // successor still gets this robot's message within its own (later) deadline.
  for (int k = 0; k < channels_; ++k)
    if (channelPending(k) && deadline_[k] <= now) runChannel(k, nullptr, kLostDeadline, out);
  if (pending_ == 0) finishStep(true, out);
}

ChainProtocol::TimePoint ChainProtocol::nextDeadline() const {
  TimePoint next = TimePoint::max();
  if (active_)
    for (int k = 0; k < channels_; ++k)
      if (channelPending(k)) next = std::min(next, deadline_[k]);
  return next;
}

}  // namespace fcmnet
