#include "fcmnet/bridge/trainer_node.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <ostream>
#include <sstream>
#include <streambuf>

#include "fcmnet/Weights.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/training_auth.h"
#include "fcmnet/bridge/untrusted_text.h"
#include "fcmnet/core/random.h"
#include "fcmnet/core/weights_file.h"

namespace fcmnet::bridge {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// Stamps are wall-clock time: training runs on its own clock, also under /use_sim_time.
ros::Time wallStamp() {
  return ros::Time(ros::WallTime::now().toSec());
}

/// The trainer's progress lines into rosout: one ROS_INFO per line ("warning: ..." as ROS_WARN).
class RosLineBuf : public std::streambuf {
 protected:
  int overflow(int ch) override {
    if (ch == traits_type::eof()) return traits_type::not_eof(ch);
    if (ch == '\n')
      flushLine();
    else
      line_ += static_cast<char>(ch);
    return ch;
  }
  int sync() override {
    if (!line_.empty()) flushLine();
    return 0;
  }

 private:
  void flushLine() {
    if (line_.rfind("warning: ", 0) == 0)
      ROS_WARN("trainer: %s", line_.c_str() + 9);
    else
      ROS_INFO("trainer: %s", line_.c_str());
    line_.clear();
  }
  std::string line_;
};

}  // namespace

TrainerNode::TrainerNode(ros::NodeHandle nh, const TrainerNodeOptions& options)
    : nh_(nh), opt_(options) {
  if (opt_.training_key) run_ = newRunIdentity(nh_.getNamespace());
  train::TrainOptions topts;
  try {
    topts = trainOptionsFor(opt_);
  } catch (const std::exception& e) {
    throw std::invalid_argument(std::string("training options: ") + e.what());
  }
  log_buf_ = std::make_unique<RosLineBuf>();
  log_ = std::make_unique<std::ostream>(log_buf_.get());
  trainer_ = std::make_unique<train::Trainer>(topts, opt_.run_dir, opt_.resume, log_.get());
  trainer_->on_update = [this](const train::UpdateStats& st) { onUpdate(st); };
  // A few per subscriber: a subscriber that falls behind (a starved worker or robot) skips
  // versions only when it is 4 behind; the newest is what counts.
  weights_pub_ = nh_.advertise<fcmnet::Weights>("fcmnet/weights", 4, true);
  status_pub_ = nh_.advertise<fcmnet::TrainerStatus>("fcmnet/trainer_status", 1, true);
  aggregate_ = opt_.mode == TrainerMode::kAggregate;
  train::AggregatorOptions ao;
  ao.update_arenas = trainer_->rolloutShape().arenas;
  ao.max_policy_lag = opt_.max_policy_lag;
  ao.local_envs = opt_.local_envs;
  ao.local_wait_s = opt_.local_wait_s;
  ao.worker_timeout_s = opt_.worker_timeout_s;
  ao.authenticated = opt_.training_key != nullptr;
  agg_ = std::make_unique<train::ExperienceAggregator>(ao);
  publishWeights();
  if (aggregate_ && opt_.local_envs > 0) {
    const int E = trainer_->rolloutShape().arenas;
    if (E % opt_.local_envs != 0)
      throw std::invalid_argument("parameter ~local_envs = " + std::to_string(opt_.local_envs) +
                                  " does not divide ppo.num_arenas = " + std::to_string(E));
    local_ = std::make_unique<train::RolloutCollector>(trainer_->options(), opt_.local_envs,
                                                       trainer_->options().run.threads);
    local_storage_ = std::make_unique<train::RolloutStorage>(
        train::rolloutShapeFor(trainer_->options(), opt_.local_envs));
  }
  if (aggregate_) {
    chunk_shape_ = ChunkShape::of(trainer_->rolloutShape(), trainer_->modelConfig().num_actions);
    // The callback moves each chunk to agg_ at once: this queue only fills while the spinner
    // thread is starved (then the oldest are dropped; counted as missing sequence numbers).
    experience_sub_ =
        nh_.subscribe("fcmnet/experience", uint32_t(opt_.experience_queue_size),
                      &TrainerNode::onChunk, this, ros::TransportHints().tcpNoDelay());
  }
  publishStatus(fcmnet::TrainerStatus::STARTING);
  if (opt_.status_period_s > 0) {
    // Ticks at a quarter period: a status is at most 1.25 periods old (statusDue decides).
    status_timer_ = nh_.createSteadyTimer(ros::WallDuration(opt_.status_period_s / 4),
                                          &TrainerNode::onStatusTimer, this);
  }
  ROS_INFO("trainer: %s; run dir %s; %s update %ld, weights version %u (%u bytes)",
           trainer_->modelConfig().describe().c_str(), opt_.run_dir.c_str(),
           opt_.resume ? "resumed at" : "starting at", static_cast<long>(trainer_->updates()),
           version_, weights_bytes_);
  if (opt_.training_key)
    ROS_INFO("trainer: training authenticated with %s, run %016llx (docs/security.md)",
             opt_.training_key_file.c_str(), static_cast<unsigned long long>(run_.nonce));
  else if (aggregate_)
    ROS_WARN(
        "trainer: NO TRAINING KEY (~training_key_file): experience chunks and statuses are not "
        "authenticated; any node on the ROS graph can feed this trainer (docs/security.md)");
  if (opt_.weights_secret_key)
    ROS_INFO("trainer: weights signed with %s (docs/security.md)",
             opt_.weights_secret_key_file.c_str());
  else
    ROS_WARN(
        "trainer: NO WEIGHTS SECRET KEY (~weights_secret_key_file): the weights are published "
        "unsigned; robots with ~weights_public_key drop them (docs/security.md)");
  thread_ = std::thread([this] { trainLoop(); });
}

TrainerNode::~TrainerNode() {
  status_timer_.stop();
  requestStop();
  if (thread_.joinable()) thread_.join();
}

void TrainerNode::requestStop() {
  stop_ = true;
  if (trainer_) trainer_->requestStop();
  cv_.notify_all();
}

void TrainerNode::trainLoop() {
  uint8_t state = fcmnet::TrainerStatus::FINISHED;
  std::string message;
  try {
    if (opt_.wait_for_subscribers > 0) {
      const ros::WallTime until =
          ros::WallTime::now() + ros::WallDuration(opt_.wait_for_subscribers_s);
      while (ros::ok() && ros::WallTime::now() < until &&
             static_cast<int>(weights_pub_.getNumSubscribers()) < opt_.wait_for_subscribers)
        ros::WallDuration(0.01).sleep();
      if (static_cast<int>(weights_pub_.getNumSubscribers()) < opt_.wait_for_subscribers)
        ROS_WARN("trainer: %u of %d weights subscribers after %.1f s; training anyway",
                 weights_pub_.getNumSubscribers(), opt_.wait_for_subscribers,
                 opt_.wait_for_subscribers_s);
    }
    if (ros::ok()) publishStatus(fcmnet::TrainerStatus::RUNNING);
    // run() returns after total_steps, or after the update during which requestStop() came; it
    // writes the final checkpoint either way.
    if (aggregate_) {
      aggregateLoop();
      trainer_->finish();
    } else {
      trainer_->run();
    }
    if (trainer_->envSteps() < trainer_->options().run.total_steps)
      state = fcmnet::TrainerStatus::STOPPED;
    ROS_INFO("trainer: %s after %ld updates, %ld steps; weights in %s/weights.safetensors",
             state == fcmnet::TrainerStatus::FINISHED ? "done" : "stopped",
             static_cast<long>(trainer_->updates()), static_cast<long>(trainer_->envSteps()),
             opt_.run_dir.c_str());
  } catch (const std::exception& e) {
    state = fcmnet::TrainerStatus::FAILED;
    message = clipUntrusted(e.what(), kMaxUntrustedErrorChars);  // may quote a chunk's content
    ROS_ERROR("trainer: training failed: %s", message.c_str());
  }
  publishStatus(state, message);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    done_ = true;
    failed_ = state == fcmnet::TrainerStatus::FAILED;
  }
  cv_.notify_all();
}

void TrainerNode::onChunk(const fcmnet::ExperienceChunk::ConstPtr& msg) {
  // Spinner thread: checks only (a few ms for a MB-sized chunk); never throws.
  const double delay = ros::WallTime::now().toSec() - msg->header.stamp.toSec();
  const uint32_t bytes = ros::serialization::serializationLength(*msg);
  uint32_t newest = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    agg_->arrived(bytes, delay);
    newest = agg_->publishedVersion();
  }
  std::string detail;
  train::ChunkVerdict v =
      checkIncomingChunk(*msg, bytes, chunk_shape_, newest, opt_.training_key.get(), run_, &detail);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (v != train::ChunkVerdict::kQueued) {
      agg_->rejected(v);
    } else {
      const ChunkId id{msg->worker, msg->session, msg->sequence, msg->policy_version};
      // The payload: the message, kept alive by the queue's handle.
      v = agg_->offer(id, int(msg->arenas),
                      std::shared_ptr<const void>(msg.get(), [msg](const void*) {}),
                      ros::WallTime::now().toSec());
    }
  }
  // Stale chunks are expected at lag 0 (finished while the trainer was learning): no warning.
  if (v != train::ChunkVerdict::kQueued && v != train::ChunkVerdict::kStale)
    // the worker id is untrusted (any length): describeChunk clips it
    ROS_WARN_THROTTLE(opt_.warn_period_s, "trainer: rejected a %s chunk %s%s%s", toString(v),
                      describeChunk(*msg).c_str(), detail.empty() ? "" : ": ",
                      clipUntrusted(detail, kMaxUntrustedErrorChars).c_str());
  cv_.notify_all();
}

fcmnet::ExperienceChunk::ConstPtr TrainerNode::collectLocal() {
  // Training thread, between updates: the parameters are not changing.
  if (local_resets_ == 0 || local_->successRadius() != trainer_->successRadius()) {
    const uint64_t seed = counterHash(uint64_t(trainer_->options().run.seed), 0x10CA1ULL,
                                      uint64_t(trainer_->updates()), local_resets_);
    local_->reset(trainer_->successRadius(), seed, seed);
    ++local_resets_;
  }
  train::CollectInfo info;
  local_->collect(trainer_->actorParams(), trainer_->criticParams(), trainer_->valueNormalizer(),
                  local_storage_.get(), &info);
  auto msg = boost::make_shared<fcmnet::ExperienceChunk>();
  const ChunkId id{ros::this_node::getName() + "/local", 0, local_sequence_++,
                   static_cast<uint32_t>(trainer_->updates() + 1)};
  fillExperienceChunk(*local_storage_, info, id, *msg);
  msg->header.stamp = wallStamp();
  return msg;
}

void TrainerNode::aggregateLoop() {
  ExperienceAssembler assembler(trainer_->rolloutShape());
  using Step = train::ExperienceAggregator::Step;
  while (!stop_ && ros::ok() && trainer_->envSteps() < trainer_->options().run.total_steps) {
    assembler.clear();
    const double t0 = ros::WallTime::now().toSec();
    const uint32_t current = static_cast<uint32_t>(trainer_->updates() + 1);
    std::unique_lock<std::mutex> lock(mutex_);
    agg_->beginUpdate(current, t0);
    bool full = false;
    while (!full && !stop_ && ros::ok()) {
      Step step = agg_->next(ros::WallTime::now().toSec());
      switch (step.kind) {
        case Step::kAdd:
          lock.unlock();  // the copy, outside the lock (the callback goes on)
          assembler.add(*static_cast<const fcmnet::ExperienceChunk*>(step.payload.get()));
          step.payload.reset();
          lock.lock();
          break;
        case Step::kCollectLocal: {
          lock.unlock();
          const auto local = collectLocal();
          assembler.add(*local);
          lock.lock();
          agg_->localAdded({local->worker, local->session, local->sequence, local->policy_version},
                           ros::WallTime::now().toSec());
          break;
        }
        case Step::kWait:
          cv_.wait_for(lock, std::chrono::duration<double>(step.wait_s));
          break;
        case Step::kFull:
          full = true;
          break;
      }
    }
    if (!full) break;  // stopping
    agg_->finishUpdate();
    lock.unlock();
    train::CollectInfo info = assembler.info();
    info.seconds = ros::WallTime::now().toSec() - t0;
    publishStatus(fcmnet::TrainerStatus::RUNNING);  // workers: chunks of `current` suffice
    if (!trainer_->stepWith(assembler.storage(), info)) break;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  const train::AggregatorReport r = agg_->report(ros::WallTime::now().toSec());
  ROS_INFO(
      "trainer: aggregate: %llu chunks received, %llu used, %llu stale, %llu duplicate, %llu out "
      "of order, %llu missing, %llu malformed, %llu oversized, %llu unauthenticated, %llu of "
      "other runs, %llu replayed, %llu local; %u worker sessions; %u bytes per chunk; mean delay "
      "(stamp -> arrival) %.2f ms",
      static_cast<unsigned long long>(r.received), static_cast<unsigned long long>(r.used),
      static_cast<unsigned long long>(r.stale), static_cast<unsigned long long>(r.duplicate),
      static_cast<unsigned long long>(r.out_of_order), static_cast<unsigned long long>(r.missing),
      static_cast<unsigned long long>(r.malformed), static_cast<unsigned long long>(r.oversized),
      static_cast<unsigned long long>(r.unauthenticated),
      static_cast<unsigned long long>(r.other_run), static_cast<unsigned long long>(r.replayed),
      static_cast<unsigned long long>(r.local), r.worker_sessions, r.chunk_bytes,
      1e3 * agg_->meanDelay());
}

void TrainerNode::onUpdate(const train::UpdateStats& st) {
  // Trainer thread, between updates: the parameters are not changing.
  {
    std::lock_guard<std::mutex> lock(mutex_);
    agg_->updateLearned();
    if (std::isfinite(st.eval_episode_length)) {
      last_eval_length_ = st.eval_episode_length;
      last_eval_success_ = st.eval_success_rate;
    }
  }
  publishWeights();
  publishStatus(fcmnet::TrainerStatus::RUNNING);
}

void TrainerNode::publishWeights() {
  auto msg = boost::make_shared<fcmnet::Weights>();
  const uint32_t version = static_cast<uint32_t>(trainer_->updates() + 1);
  fillWeightsMessage(version,
                     trainerWeightsBytes(*trainer_, version, opt_.weights_secret_key.get()), *msg);
  if (aggregate_) {
    // What the workers need to collect exactly as the embedded trainer would.
    msg->train_options = train::toYaml(trainer_->options());
    msg->success_radius_m = trainer_->successRadius();
    const auto& critic = trainer_->criticParams();
    msg->critic.assign(critic.data(), critic.data() + critic.size());
    if (trainer_->options().ppo.value_normalization) {
      const std::string vn = trainer_->valueNormalizer().saveState();
      msg->value_norm.assign(vn.begin(), vn.end());
    }
  }
  if (opt_.training_key) tagWorkerWeights(*opt_.training_key, run_, *msg);
  msg->header.stamp = wallStamp();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    agg_->setPublishedVersion(version);
    version_ = version;
    weights_bytes_ = static_cast<uint32_t>(msg->data.size());
  }
  weights_pub_.publish(msg);
}

namespace {
double steadyNow() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
}  // namespace

void TrainerNode::publishStatus(uint8_t state, const std::string& message) {
  // Training thread (and the constructor): the trainer's own fields are not changing.
  auto s = boost::make_shared<fcmnet::TrainerStatus>();
  s->state = state;
  s->message = message;
  const bool any = trainer_->updates() > 0;
  const train::UpdateStats& st = trainer_->lastStats();
  s->updates = static_cast<uint64_t>(trainer_->updates());
  s->env_steps = static_cast<uint64_t>(trainer_->envSteps());
  s->total_steps = static_cast<uint64_t>(trainer_->options().run.total_steps);
  s->episodes = any ? static_cast<uint64_t>(st.episodes) : 0;
  s->steps_per_s = any ? st.steps_per_s : kNaN;
  s->train_episode_length = any ? st.train_episode_length : kNaN;
  s->train_success_rate = any ? st.train_success_rate : kNaN;
  s->wall_time_s = any ? st.wall_time_s : 0.0;
  const double left = double(s->total_steps) - double(s->env_steps);
  s->eta_s = left <= 0 ? 0.0 : (any && st.steps_per_s > 0 ? left / st.steps_per_s : kNaN);
  std::lock_guard<std::mutex> status_lock(status_mutex_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    s->weights_version = version_;
    s->weights_bytes = weights_bytes_;
    const bool have_eval = last_eval_length_ > 0;
    s->eval_episode_length = have_eval ? last_eval_length_ : kNaN;
    s->eval_success_rate = have_eval ? last_eval_success_ : kNaN;
    s->mode = toString(opt_.mode);
    s->max_policy_lag = uint32_t(opt_.max_policy_lag);
    const train::AggregatorReport r = agg_->report(ros::WallTime::now().toSec());
    s->learning_version = r.learning_version;
    s->chunks_used = r.used;
    s->chunks_local = r.local;
    s->update_min_version = r.update_min_version;
    s->update_max_version = r.update_max_version;
    s->update_workers.clear();  // ids from the chunks: untrusted
    for (const std::string& w : r.update_workers) s->update_workers.push_back(clipUntrusted(w));
    s->chunk_delay_s = r.chunk_delay_s;
    fillReceptionLocked(*s);
  }
  sendStatusLocked(s);
}

void TrainerNode::onStatusTimer(const ros::SteadyTimerEvent&) {
  // Spinner thread. The last status again, its chunk reception counters brought up to date (they
  // move without updates: a starved trainer's rejections); its progress fields (updates,
  // versions, chunks used, the last update's workers) stay those of one moment, consistent.
  std::lock_guard<std::mutex> status_lock(status_mutex_);
  if (!last_status_ || !statusDue(last_status_s_, steadyNow(), opt_.status_period_s)) return;
  auto s = boost::make_shared<fcmnet::TrainerStatus>(*last_status_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    fillReceptionLocked(*s);
  }
  sendStatusLocked(s);
}

void TrainerNode::fillReceptionLocked(fcmnet::TrainerStatus& s) const {
  const train::AggregatorReport r = agg_->report(ros::WallTime::now().toSec());
  s.chunks_received = r.received;
  s.chunks_stale = r.stale;
  s.chunks_duplicate = r.duplicate;
  s.chunks_out_of_order = r.out_of_order;
  s.chunks_missing = r.missing;
  s.chunks_malformed = r.malformed;
  s.chunks_oversized = r.oversized;
  s.chunks_unauthenticated = r.unauthenticated;
  s.chunks_other_run = r.other_run;
  s.chunks_replayed = r.replayed;
  s.workers = r.workers;
  s.worker_sessions = r.worker_sessions;
  s.chunk_bytes = r.chunk_bytes;
}

void TrainerNode::sendStatusLocked(const boost::shared_ptr<fcmnet::TrainerStatus>& s) {
  // Under status_mutex_, so that statuses go out in the order they are made: a periodic copy never
  // follows a newer status.
  s->header.stamp = wallStamp();
  s->sequence = status_sequence_++;
  s->authenticated = opt_.training_key != nullptr;
  if (opt_.training_key) tagTrainerStatus(*opt_.training_key, run_, *s);
  last_status_ = s;
  last_status_s_ = steadyNow();
  status_pub_.publish(s);
}

int TrainerNode::spin() {
  ros::AsyncSpinner spinner(1);
  spinner.start();
  std::unique_lock<std::mutex> lock(mutex_);
  while (ros::ok() && !(done_ && (opt_.exit_when_done || failed_)))
    cv_.wait_for(lock, std::chrono::milliseconds(100));
  const bool failed = failed_;
  lock.unlock();
  requestStop();
  if (thread_.joinable()) thread_.join();
  return failed ? 1 : 0;
}

}  // namespace fcmnet::bridge
