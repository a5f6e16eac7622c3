#include "fcmnet/train/experience_aggregator.h"

#include <algorithm>
#include <limits>

namespace fcmnet::train {

namespace {
constexpr size_t kSeen = 1024;        // sequence numbers remembered per session
constexpr size_t kRetiredKept = 256;  // retired sessions remembered per worker
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}  // namespace

ChunkLedger::Verdict ChunkLedger::record(const ChunkId& id, double now_s) {
  auto it = workers_.find(id.worker);
  if (it == workers_.end() || it->second.session != id.session) {
    if (retire_) {
      std::set<uint64_t>& old = retired_[id.worker];
      if (old.count(id.session)) return Verdict::kRetired;
      if (it != workers_.end()) {
        old.insert(it->second.session);
        while (old.size() > kRetiredKept) old.erase(old.begin());
      }
    }
    // A new worker, or a restarted one (new session): its numbering starts afresh.
    Session s;
    s.session = id.session;
    s.last = id.sequence;
    s.last_seen_s = now_s;
    s.seen.insert(id.sequence);
    workers_[id.worker] = s;
    ++sessions_;
    return Verdict::kFresh;
  }
  Session& s = it->second;
  s.last_seen_s = now_s;
  if (s.seen.count(id.sequence)) return Verdict::kDuplicate;
  if (id.sequence < s.last) return Verdict::kOutOfOrder;
  missing_ += id.sequence - s.last - 1;
  s.last = id.sequence;
  s.seen.insert(id.sequence);
  while (s.seen.size() > kSeen) s.seen.erase(s.seen.begin());
  return Verdict::kFresh;
}

int ChunkLedger::activeSessions(double now_s, double window_s) const {
  int k = 0;
  for (const auto& [name, s] : workers_) k += now_s - s.last_seen_s <= window_s ? 1 : 0;
  return k;
}

const char* toString(ChunkVerdict v) {
  switch (v) {
    case ChunkVerdict::kQueued:
      return "queued";
    case ChunkVerdict::kStale:
      return "stale";
    case ChunkVerdict::kDuplicate:
      return "duplicate";
    case ChunkVerdict::kOutOfOrder:
      return "out of order";
    case ChunkVerdict::kReplayed:
      return "replayed";
    case ChunkVerdict::kMalformed:
      return "malformed";
    case ChunkVerdict::kOversized:
      return "oversized";
    case ChunkVerdict::kUnauthenticated:
      return "unauthenticated";
    case ChunkVerdict::kOtherRun:
      return "other run's";
  }
  return "?";
}

ExperienceAggregator::ExperienceAggregator(const AggregatorOptions& options)
    : opt_(options), ledger_(options.authenticated) {
  counts_.chunk_delay_s = 0;
}

void ExperienceAggregator::arrived(uint32_t bytes, double delay_s) {
  ++counts_.received;
  counts_.chunk_bytes = bytes;
  delay_sum_s_ += delay_s;
  ++delay_count_;
  delay_total_s_ += delay_s;
  ++delay_total_n_;
}

void ExperienceAggregator::rejected(ChunkVerdict why) {
  switch (why) {
    case ChunkVerdict::kOversized:
      ++counts_.oversized;
      break;
    case ChunkVerdict::kUnauthenticated:
      ++counts_.unauthenticated;
      break;
    case ChunkVerdict::kOtherRun:
      ++counts_.other_run;
      break;
    default:  // what the node's checks can say
      ++counts_.malformed;
      break;
  }
}

ChunkVerdict ExperienceAggregator::offer(const ChunkId& id, int arenas, Payload payload,
                                         double now_s) {
  const ChunkLedger::Verdict v = ledger_.record(id, now_s);
  if (v != ChunkLedger::Verdict::kFresh) {
    // With tags, a chunk can only repeat a genuine one: a replay, whatever the ledger's reason.
    if (opt_.authenticated || v == ChunkLedger::Verdict::kRetired) {
      ++counts_.replayed;
      return ChunkVerdict::kReplayed;
    }
    if (v == ChunkLedger::Verdict::kDuplicate) {
      ++counts_.duplicate;
      return ChunkVerdict::kDuplicate;
    }
    ++counts_.out_of_order;
    return ChunkVerdict::kOutOfOrder;
  }
  if (!withinLag(id.policy_version, published_, opt_.max_policy_lag)) {
    ++counts_.stale;  // expected at lag 0: chunks finished while the trainer was learning
    return ChunkVerdict::kStale;
  }
  pending_.push_back({id, arenas, std::move(payload)});
  // Drop what has gone stale meanwhile (a worker faster than the updates).
  while (!pending_.empty() &&
         !withinLag(pending_.front().id.policy_version, published_, opt_.max_policy_lag)) {
    pending_.pop_front();
    ++counts_.stale;
  }
  return ChunkVerdict::kQueued;
}

void ExperienceAggregator::beginUpdate(uint32_t current_version, double now_s) {
  current_ = current_version;
  candidates_.clear();
  candidates_.swap(carry_);
  filled_ = local_arenas_ = chunks_ = 0;
  last_added_s_ = now_s;
  min_version_ = max_version_ = 0;
  workers_.clear();
}

void ExperienceAggregator::account(const ChunkId& id, int arenas, double now_s) {
  filled_ += arenas;
  min_version_ = chunks_ == 0 ? id.policy_version : std::min(min_version_, id.policy_version);
  max_version_ = std::max(max_version_, id.policy_version);
  if (std::find(workers_.begin(), workers_.end(), id.worker) == workers_.end())
    workers_.push_back(id.worker);
  ++chunks_;
  last_added_s_ = now_s;
}

ExperienceAggregator::Step ExperienceAggregator::next(double now_s) {
  Step step;
  while (filled_ < opt_.update_arenas) {
    Entry c;
    if (!candidates_.empty()) {
      c = std::move(candidates_.front());
      candidates_.pop_front();
    } else if (pending_.empty()) {
      // No worker chunk waiting: the trainer collects its own share (one chunk of local_envs
      // arenas) at once, and more only when the workers have sent nothing for local_wait_s (a
      // worker's chunk of this version would otherwise come too late).
      const bool local_fits = opt_.local_envs > 0 && freeArenas() >= opt_.local_envs;
      if (local_fits &&
          (local_arenas_ < opt_.local_envs || now_s - last_added_s_ >= opt_.local_wait_s)) {
        step.kind = Step::kCollectLocal;
        return step;
      }
      step.kind = Step::kWait;
      step.wait_s = 0.1;
      if (local_fits)
        step.wait_s = std::clamp(last_added_s_ + opt_.local_wait_s - now_s, 1e-3, 0.1);
      return step;
    } else {
      c = std::move(pending_.front());
      pending_.pop_front();
    }
    if (!withinLag(c.id.policy_version, current_, opt_.max_policy_lag)) {
      ++counts_.stale;
      continue;
    }
    if (c.arenas > freeArenas()) {
      carry_.push_back(std::move(c));  // workers of different ~envs: it may fit the next update
      continue;
    }
    account(c.id, c.arenas, now_s);
    step.kind = Step::kAdd;
    step.id = std::move(c.id);
    step.payload = std::move(c.payload);
    return step;
  }
  step.kind = Step::kFull;
  return step;
}

void ExperienceAggregator::localAdded(const ChunkId& id, double now_s) {
  account(id, opt_.local_envs, now_s);
  local_arenas_ += opt_.local_envs;
  ++counts_.local;
}

void ExperienceAggregator::finishUpdate() {
  counts_.used += uint64_t(chunks_);
  counts_.update_min_version = min_version_;
  counts_.update_max_version = max_version_;
  counts_.update_workers = workers_;
  counts_.chunk_delay_s = delay_count_ > 0 ? delay_sum_s_ / double(delay_count_) : kNaN;
  delay_sum_s_ = 0;
  delay_count_ = 0;
  learning_version_ = current_;
}

AggregatorReport ExperienceAggregator::report(double now_s) const {
  AggregatorReport r = counts_;
  r.learning_version = learning_version_;
  r.missing = ledger_.missing();
  r.workers = uint32_t(ledger_.activeSessions(now_s, opt_.worker_timeout_s));
  r.worker_sessions = uint32_t(ledger_.sessions());
  if (r.used == 0) r.chunk_delay_s = kNaN;
  return r;
}

double ExperienceAggregator::meanDelay() const {
  return delay_total_n_ ? delay_total_s_ / double(delay_total_n_) : kNaN;
}

}  // namespace fcmnet::train
