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

std::string toString(TrainerMode m) {
  switch (m) {
    case TrainerMode::kEmbedded:
      return "embedded";
    case TrainerMode::kAggregate:
      return "aggregate";
  }
  throw std::invalid_argument("not a TrainerMode value: " + std::to_string(static_cast<int>(m)));
}

TrainerMode parseTrainerMode(std::string_view field, const std::string& s) {
  return parseEnumWord(field, s, {TrainerMode::kEmbedded, TrainerMode::kAggregate});
}

const ParamTable<TrainerNodeOptions>& TrainerNodeOptions::paramTable() {
  static const ParamTable<TrainerNodeOptions> table = [] {
    ParamTable<TrainerNodeOptions> t;
    t.string("config", FCMNET_PARAM_FIELD(config),
             "training options, a YAML file; required unless ~resume");
    t.list("set", FCMNET_PARAM_FIELD(overrides),
           "section.key=value overrides applied after the file, in order");
    t.string("run_dir", FCMNET_PARAM_FIELD(run_dir), "the run directory").required();
    t.boolean("resume", FCMNET_PARAM_FIELD(resume), "continue the run in ~run_dir");
    t.integer("wait_for_subscribers", FCMNET_PARAM_FIELD(wait_for_subscribers), 0, 1000,
              "start updating once this many subscribers are connected to fcmnet/weights");
    t.real("wait_for_subscribers_s", FCMNET_PARAM_FIELD(wait_for_subscribers_s), 0.0, 3600.0,
           "... waiting at most this long [s]");
    t.boolean("exit_when_done", FCMNET_PARAM_FIELD(exit_when_done),
              "exit (status 0) at run.total_steps");
    t.enumChoice("mode", FCMNET_PARAM_FIELD(mode),
                 {TrainerMode::kEmbedded, TrainerMode::kAggregate},
                 "own vectorized arenas, or experience from rollout_worker nodes");
    t.integer("max_policy_lag", FCMNET_PARAM_FIELD(max_policy_lag), 0, 1000,
              "aggregate: use chunks of at most this many versions before the current one");
    t.real("worker_timeout_s", FCMNET_PARAM_FIELD(worker_timeout_s), 0.1, 3600.0,
           "aggregate: a worker session silent this long is not counted [s]");
    t.real("warn_period_s", FCMNET_PARAM_FIELD(warn_period_s), 0.0, 3600.0,
           "aggregate: at most one warning about rejected chunks per period [s]");
    t.integer("experience_queue_size", FCMNET_PARAM_FIELD(experience_queue_size), 1, 10000,
              "aggregate: subscriber queue of fcmnet/experience [chunks]");
    t.integer("local_envs", FCMNET_PARAM_FIELD(local_envs), 0, 1024,
              "aggregate: the trainer also collects chunks of this many arenas (0: none)");
    t.real("local_wait_s", FCMNET_PARAM_FIELD(local_wait_s), 0.0, 3600.0,
           "aggregate with ~local_envs: collect more only after this long without chunks [s]");
    t.string("weights_secret_key_file", FCMNET_PARAM_FIELD(weights_secret_key_file),
             "sign every published weights message with this key (\"\": unsigned)");
    t.real("status_period_s", FCMNET_PARAM_FIELD(status_period_s), 0.0, 3600.0,
           "republish the status when none went out for this long (0: off) [s]");
    return t;
  }();
  return table;
}

namespace {
// The rules across trainer_node's parameters, in the order fromParams checks them.

void checkRunDir(const TrainerNodeOptions& o) {
  if (o.run_dir.empty())
    throw std::invalid_argument("parameter ~run_dir = '' is invalid: give a run directory");
}

void checkConfigOrResume(const TrainerNodeOptions& o) {
  if (o.config.empty() && !o.resume)
    throw std::invalid_argument(
        "parameter ~config is not set: give a training options file (config/pathfinding.yaml, "
        "config/reference.yaml), or ~resume: true to continue the run in ~run_dir");
}

/// Parameters of aggregate mode would be ignored by an embedded trainer: an error, not silence.
void checkAggregateOnly(ParamReader& p, const TrainerNodeOptions& o) {
  if (o.mode == TrainerMode::kAggregate) return;
  for (const char* name : {"max_policy_lag", "worker_timeout_s", "warn_period_s",
                           "experience_queue_size", "local_envs", "local_wait_s"})
    if (p.has(name))
      p.fail(name, TrainerNodeOptions::paramTable().row(name).value(o),
             "applies to aggregate mode only, and ~mode = " + toString(o.mode) +
                 " (set ~mode: aggregate, or remove ~" + name + ")");
}

void readWeightsSecretKey(ParamReader& p, TrainerNodeOptions& o) {
  if (o.weights_secret_key_file.empty()) return;
  try {
    o.weights_secret_key =
        std::make_shared<const WeightsSecretKey>(loadWeightsSecretKey(o.weights_secret_key_file));
  } catch (const WeightsKeyError& e) {
    p.fail("weights_secret_key_file", "'" + o.weights_secret_key_file + "'", e.what());
  }
}

/// A status every few ms floods the topic.
void checkStatusPeriod(ParamReader& p, const TrainerNodeOptions& o) {
  if (o.status_period_s > 0 && o.status_period_s < 0.1)
    p.fail("status_period_s", TrainerNodeOptions::paramTable().row("status_period_s").value(o),
           "0 (off) or [0.1, 3600] s (a status every few ms floods "
           "the topic)");
}
}  // namespace

TrainerNodeOptions TrainerNodeOptions::fromParams(ParamReader& p) {
  TrainerNodeOptions o;
  paramTable().read(p, o);
  checkRunDir(o);
  checkConfigOrResume(o);
  checkAggregateOnly(p, o);
  readWeightsSecretKey(p, o);
  checkStatusPeriod(p, o);
  p.finish();
  return o;
}

bool statusDue(double last_s, double now_s, double period_s) {
  return period_s > 0 && now_s - last_s >= period_s;
}

train::TrainOptions trainOptionsFor(const TrainerNodeOptions& o) {
  return (o.resume && o.config.empty()) ? train::Trainer::resumeOptions(o.run_dir, o.overrides)
                                        : train::loadTrainOptions(o.config, o.overrides);
}

std::string trainerWeightsBytes(const train::Trainer& trainer, uint32_t version,
                                const WeightsSecretKey* key) {
  if (!key) return trainerWeightsBytes(trainer);
  const std::string bytes = trainerWeightsBytes(trainer);
  return signWeights(loadWeightsFromBytes(bytes), version, *key);
}

std::string trainerWeightsBytes(const train::Trainer& trainer) {
  const ModelConfig& cfg = trainer.modelConfig();
  const NetworkSpec cs = criticSpec(cfg);
  if (trainer.criticParams().size() == cs.layout().size())
    return saveWeightsToBytes(cfg, trainer.actorParams(), trainer.criticParams());
  // Critic with a time input (not the weight file's layout): an actor-only file, as
  // Trainer::saveCheckpoint's weights.safetensors (aggregate mode sends the exact critic in the
  // message's own fields).
  return saveWeightsToBytes(cfg, trainer.actorParams());
}

TrainerNode::TrainerNode(ros::NodeHandle nh, const TrainerNodeOptions& options)
    : nh_(nh), opt_(options) {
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
    // The callback moves each chunk to pending_ at once: the queue only fills while the spinner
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
    ++chunks_received_;
    newest = version_;
    chunk_bytes_ = bytes;
    delay_sum_s_ += delay;
    ++delay_count_;
    delay_total_s_ += delay;
    ++delay_total_n_;
  }
  const std::string err = validateExperienceChunk(*msg, chunk_shape_, newest);
  const char* why = nullptr;
  std::string detail;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!err.empty()) {
      ++chunks_malformed_;
      why = "malformed";
      detail = err;
    } else {
      const ChunkId id{msg->worker, msg->session, msg->sequence, msg->policy_version};
      const auto verdict = ledger_.record(id, ros::WallTime::now().toSec());
      if (verdict == ChunkLedger::Verdict::kDuplicate) {
        ++chunks_duplicate_;
        why = "duplicate";
      } else if (verdict == ChunkLedger::Verdict::kOutOfOrder) {
        ++chunks_out_of_order_;
        why = "out of order";
      } else if (!withinLag(msg->policy_version, version_, opt_.max_policy_lag)) {
        ++chunks_stale_;  // expected at lag 0: chunks finished while the trainer was learning
      } else {
        pending_.push_back(msg);
        // Drop what has gone stale meanwhile (a worker faster than the updates).
        while (!pending_.empty() &&
               !withinLag(pending_.front()->policy_version, version_, opt_.max_policy_lag)) {
          pending_.pop_front();
          ++chunks_stale_;
        }
      }
    }
  }
  if (why)  // the worker id is untrusted (any length): describeChunk clips it
    ROS_WARN_THROTTLE(opt_.warn_period_s, "trainer: rejected a %s chunk %s%s%s", why,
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
  std::deque<fcmnet::ExperienceChunk::ConstPtr> carry;  // did not fit the last update
  const int lag = opt_.max_policy_lag;
  while (!stop_ && ros::ok() && trainer_->envSteps() < trainer_->options().run.total_steps) {
    assembler.clear();
    const double t0 = ros::WallTime::now().toSec();
    const uint32_t current = static_cast<uint32_t>(trainer_->updates() + 1);
    std::deque<fcmnet::ExperienceChunk::ConstPtr> candidates;
    candidates.swap(carry);
    uint64_t stale = 0;
    int local_arenas = 0;    // collected here for this update
    double last_added = t0;  // when this update last got a chunk (or began)
    while (!assembler.full() && !stop_ && ros::ok()) {
      fcmnet::ExperienceChunk::ConstPtr c;
      if (!candidates.empty()) {
        c = candidates.front();
        candidates.pop_front();
      } else {
        std::unique_lock<std::mutex> lock(mutex_);
        if (pending_.empty()) {
          const double now = ros::WallTime::now().toSec();
          // No worker chunk waiting: the trainer collects its own share (one chunk of
          // ~local_envs arenas) at once, and more only when the workers have sent nothing for
          // ~local_wait_s (a worker's chunk of this version would otherwise come too late).
          if (local_ && assembler.freeArenas() >= opt_.local_envs &&
              (local_arenas < opt_.local_envs || now - last_added >= opt_.local_wait_s)) {
            lock.unlock();
            assembler.add(*collectLocal());
            local_arenas += opt_.local_envs;
            last_added = ros::WallTime::now().toSec();
            std::lock_guard<std::mutex> relock(mutex_);
            ++chunks_local_;
            continue;
          }
          double wait_s = 0.1;
          if (local_ && assembler.freeArenas() >= opt_.local_envs)
            wait_s = std::clamp(last_added + opt_.local_wait_s - now, 1e-3, 0.1);
          cv_.wait_for(lock, std::chrono::duration<double>(wait_s));
          continue;
        }
        c = pending_.front();
        pending_.pop_front();
      }
      if (!withinLag(c->policy_version, current, lag)) {
        ++stale;
        continue;
      }
      if (int(c->arenas) > assembler.freeArenas()) {
        carry.push_back(c);  // workers of different ~envs: it may fit the next update
        continue;
      }
      assembler.add(*c);
      last_added = ros::WallTime::now().toSec();
    }
    if (!assembler.full()) break;  // stopping
    train::CollectInfo info = assembler.info();
    info.seconds = ros::WallTime::now().toSec() - t0;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      chunks_stale_ += stale;
      chunks_used_ += uint64_t(assembler.chunks());
      update_min_version_ = assembler.minVersion();
      update_max_version_ = assembler.maxVersion();
      update_workers_ = assembler.workers();
      chunk_delay_s_ = delay_count_ > 0 ? delay_sum_s_ / delay_count_ : kNaN;
      delay_sum_s_ = 0;
      delay_count_ = 0;
      learning_version_ = current;
    }
    publishStatus(fcmnet::TrainerStatus::RUNNING);  // workers: chunks of `current` suffice
    if (!trainer_->stepWith(assembler.storage(), info)) break;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  ROS_INFO(
      "trainer: aggregate: %llu chunks received, %llu used, %llu stale, %llu duplicate, %llu out "
      "of order, %llu missing, %llu malformed, %llu local; %d worker sessions; %u bytes per chunk; "
      "mean delay (stamp -> arrival) %.2f ms",
      static_cast<unsigned long long>(chunks_received_),
      static_cast<unsigned long long>(chunks_used_), static_cast<unsigned long long>(chunks_stale_),
      static_cast<unsigned long long>(chunks_duplicate_),
      static_cast<unsigned long long>(chunks_out_of_order_),
      static_cast<unsigned long long>(ledger_.missing()),
      static_cast<unsigned long long>(chunks_malformed_),
      static_cast<unsigned long long>(chunks_local_), ledger_.sessions(), chunk_bytes_,
      delay_total_n_ ? 1e3 * delay_total_s_ / double(delay_total_n_) : kNaN);
}

void TrainerNode::onUpdate(const train::UpdateStats& st) {
  // Trainer thread, between updates: the parameters are not changing.
  {
    std::lock_guard<std::mutex> lock(mutex_);
    learning_version_ = 0;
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
  msg->header.stamp = wallStamp();
  {
    std::lock_guard<std::mutex> lock(mutex_);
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
    s->learning_version = learning_version_;
    s->chunks_used = chunks_used_;
    s->chunks_local = chunks_local_;
    s->update_min_version = update_min_version_;
    s->update_max_version = update_max_version_;
    s->update_workers.clear();  // ids from the chunks: untrusted
    for (const std::string& w : update_workers_) s->update_workers.push_back(clipUntrusted(w));
    s->chunk_delay_s = chunks_used_ > 0 ? chunk_delay_s_ : kNaN;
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
  s.chunks_received = chunks_received_;
  s.chunks_stale = chunks_stale_;
  s.chunks_duplicate = chunks_duplicate_;
  s.chunks_out_of_order = chunks_out_of_order_;
  s.chunks_missing = ledger_.missing();
  s.chunks_malformed = chunks_malformed_;
  s.workers = static_cast<uint32_t>(
      ledger_.activeSessions(ros::WallTime::now().toSec(), opt_.worker_timeout_s));
  s.worker_sessions = static_cast<uint32_t>(ledger_.sessions());
  s.chunk_bytes = chunk_bytes_;
}

void TrainerNode::sendStatusLocked(const boost::shared_ptr<fcmnet::TrainerStatus>& s) {
  // Under status_mutex_, so that statuses go out in the order they are made: a periodic copy never
  // follows a newer status.
  s->header.stamp = wallStamp();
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
