#include "fcmnet/bridge/rollout_worker.h"

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <functional>
#include <random>
#include <stdexcept>

#include "fcmnet/WorkerStatus.h"
#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/experience.h"
#include "fcmnet/bridge/untrusted_text.h"
#include "fcmnet/core/random.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/train/trainer.h"

namespace fcmnet::bridge {

namespace {

ros::Time wallStamp() {
  return ros::Time(ros::WallTime::now().toSec());
}

/// Differs between processes (and restarts of one): pid, time and the OS's entropy.
uint64_t drawSession() {
  std::random_device rd;
  const uint64_t t = uint64_t(std::chrono::steady_clock::now().time_since_epoch().count());
  return counterHash((uint64_t(rd()) << 32) ^ rd(), uint64_t(::getpid()), t) | 1;
}

}  // namespace

const ParamTable<RolloutWorkerOptions>& RolloutWorkerOptions::paramTable() {
  static const ParamTable<RolloutWorkerOptions> table = [] {
    ParamTable<RolloutWorkerOptions> t;
    t.string("worker_id", FCMNET_PARAM_FIELD(worker_id),
             "id in the chunks, at most 256 bytes (\"\": the node's name)");
    t.integer("envs", FCMNET_PARAM_FIELD(envs), 1, 1024,
              "K arenas; must divide the trainer's ppo.num_arenas");
    t.integer("threads", FCMNET_PARAM_FIELD(threads), 1, 64, "threads of the batched forwards");
    t.integer("seed", FCMNET_PARAM_FIELD(seed), -1, INT32_MAX,
              "arena and step-key seed (-1: drawn from run seed, worker id, session)");
    t.boolean("abandon_stale", FCMNET_PARAM_FIELD(abandon_stale),
              "drop the chunk in progress when newer weights arrive");
    t.boolean("pause_while_learning", FCMNET_PARAM_FIELD(pause_while_learning),
              "collect nothing the trainer cannot use");
    t.integer("max_chunks", FCMNET_PARAM_FIELD(max_chunks), 0, INT32_MAX,
              "exit after sending this many chunks (0: never)");
    t.string("training_key_file", FCMNET_PARAM_FIELD(training_key_file),
             "the trainer's training key: tag chunks, check its status and weights (\"\": off)");
    return t;
  }();
  return table;
}

namespace {
/// The trainer refuses longer ids: say so at start-up.
void checkWorkerId(ParamReader& p, const RolloutWorkerOptions& o) {
  if (o.worker_id.size() > kMaxWorkerIdBytes)
    p.fail(
        "worker_id", "'" + clipUntrusted(o.worker_id) + "'",
        "at most " + std::to_string(kMaxWorkerIdBytes) + " bytes (the trainer refuses longer ids)");
}
}  // namespace

RolloutWorkerOptions RolloutWorkerOptions::fromParams(ParamReader& p) {
  RolloutWorkerOptions o;
  paramTable().read(p, o);
  checkWorkerId(p, o);
  try {
    o.training_key = loadTrainingKey(o.training_key_file);
  } catch (const TeamAuthError& e) {
    p.fail("training_key_file", "'" + o.training_key_file + "'", e.what());
  }
  p.finish();
  return o;
}

WorkerWeights workerWeightsFromMessage(const fcmnet::Weights& msg) {
  WeightsFile w = weightsFromMessage(msg);
  if (msg.train_options.empty())
    throw std::runtime_error(
        "weights message without training options: the trainer is not in aggregate mode "
        "(trainer_node ~mode: aggregate)");
  WorkerWeights ww;
  ww.version = msg.version;
  ww.options_yaml = msg.train_options;
  ww.options = train::parseTrainOptions(msg.train_options, "the weights message's train_options");
  if (train::modelConfigFrom(ww.options) != w.config)
    throw std::runtime_error(
        "the weights message's options describe another model than its weights");
  if (!std::isfinite(msg.success_radius_m) || msg.success_radius_m <= 0)
    throw std::runtime_error("the weights message's success_radius_m " +
                             std::to_string(msg.success_radius_m) + " is not > 0");
  ww.success_radius_m = msg.success_radius_m;
  ww.actor = std::move(w.actor);
  if (ww.actor.size() != train::trainingActorSpec(ww.options).layout().size())
    throw std::runtime_error("the weights message's actor has another layout");
  ww.critic = Parameters<float>(train::trainingCriticSpec(ww.options).layout());
  if (msg.critic.size() != ww.critic.size())
    throw std::runtime_error(
        "the weights message's critic has " + std::to_string(msg.critic.size()) +
        " parameters, the trainer's layout " + std::to_string(ww.critic.size()));
  for (float x : msg.critic)
    if (!std::isfinite(x)) throw std::runtime_error("the weights message's critic holds NaN/Inf");
  std::copy(msg.critic.begin(), msg.critic.end(), ww.critic.data());
  if (ww.options.ppo.value_normalization) {
    if (msg.value_norm.empty())
      throw std::runtime_error("the weights message has no value normaliser state");
    ww.vnorm.loadState(std::string(msg.value_norm.begin(), msg.value_norm.end()));
  }
  return ww;
}

RolloutWorker::RolloutWorker(ros::NodeHandle nh, const RolloutWorkerOptions& options)
    : nh_(nh),
      opt_(options),
      pacing_(options.envs, options.pause_while_learning),
      filter_(options.training_key, nh.getNamespace()) {
  id_ = opt_.worker_id.empty() ? ros::this_node::getName() : opt_.worker_id;
  if (id_.size() > kMaxWorkerIdBytes)
    throw std::invalid_argument("worker id (the node name) '" + clipUntrusted(id_) + "' is over " +
                                std::to_string(kMaxWorkerIdBytes) +
                                " bytes, which the trainer refuses: set a shorter ~worker_id");
  session_ = drawSession();
  chunk_pub_ = nh_.advertise<fcmnet::ExperienceChunk>("fcmnet/experience", 4);
  // Statuses come at every weights message and chunk (hundreds per second with a tiny model).
  status_pub_ = nh_.advertise<fcmnet::WorkerStatus>("fcmnet/worker_status", 100, true);
  // The callback only stores the newest message; a few in the queue cover a busy spinner.
  weights_sub_ = nh_.subscribe("fcmnet/weights", 8, &RolloutWorker::onWeights, this,
                               ros::TransportHints().tcpNoDelay());
  if (opt_.pause_while_learning || opt_.training_key)  // the key: the run is in the status
    status_sub_ = nh_.subscribe("fcmnet/trainer_status", 4, &RolloutWorker::onTrainerStatus, this,
                                ros::TransportHints().tcpNoDelay());
  ROS_INFO("rollout worker %s: %d arenas, %d thread(s), session %016llx; waiting for weights on %s",
           id_.c_str(), opt_.envs, opt_.threads, static_cast<unsigned long long>(session_),
           weights_sub_.getTopic().c_str());
  if (opt_.training_key)
    ROS_INFO("rollout worker %s: training authenticated with %s; waiting for the trainer's run",
             id_.c_str(), opt_.training_key_file.c_str());
  publishStatus();
  thread_ = std::thread([this] { loop(); });
}

RolloutWorker::~RolloutWorker() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void RolloutWorker::onWeights(const fcmnet::Weights::ConstPtr& msg) {
  // Spinner thread: store only; checking and unpacking happen in the collection thread.
  {
    std::lock_guard<std::mutex> lock(mutex_);
    newest_ = msg;
    has_new_ = true;
  }
  if (versions_received_ == 0) first_received_ = msg->version;
  received_version_ = msg->version;
  ++versions_received_;
  publishStatus();
}

void RolloutWorker::onTrainerStatus(const fcmnet::TrainerStatus::ConstPtr& msg) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto v = filter_.offer(*msg);
    statuses_ignored_ = uint32_t(filter_.ignored());
    if (v == TrainerStatusFilter::Verdict::kIgnored) {
      ROS_WARN_THROTTLE(10.0,
                        "rollout worker %s: ignored a trainer status that is untagged, "
                        "forged or replayed (%u so far)",
                        id_.c_str(), statuses_ignored_.load());
      return;
    }
    if (v == TrainerStatusFilter::Verdict::kAdopted) {
      run_ = filter_.run();
      ROS_INFO("rollout worker %s: following the trainer's run %016llx", id_.c_str(),
               static_cast<unsigned long long>(run_.nonce));
      // Weights that came before the status of their run can be checked now.
      if (!newest_ && held_) newest_.swap(held_);
      has_new_ = newest_ != nullptr;
    }
  }
  pacing_.trainerStatus(msg->max_policy_lag, msg->learning_version);
}

bool RolloutWorker::installNewest() {
  fcmnet::Weights::ConstPtr msg;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    msg.swap(newest_);
    has_new_ = false;
  }
  if (!msg) return false;
  if (opt_.training_key) {
    RunIdentity run;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      run = run_;
    }
    if (!verifyWorkerWeights(*opt_.training_key, run, *msg)) {
      std::lock_guard<std::mutex> lock(mutex_);
      held_ = msg;                     // perhaps of a run whose status has not come yet
      if (!run.known()) return false;  // no run yet: not a rejection
      ++weights_rejected_;
      ROS_WARN_THROTTLE(10.0,
                        "rollout worker %s: weights version %u rejected: no valid training "
                        "tag for run %016llx",
                        id_.c_str(), msg->version, static_cast<unsigned long long>(run.nonce));
      return false;
    }
  }
  try {
    auto w = std::make_unique<WorkerWeights>(workerWeightsFromMessage(*msg));
    const int E = w->options.ppo.num_arenas;
    if (E % opt_.envs != 0)
      throw std::runtime_error(
          "~envs = " + std::to_string(opt_.envs) +
          " does not divide the trainer's ppo.num_arenas = " + std::to_string(E));
    const bool new_options = !weights_ || weights_->options_yaml != w->options_yaml;
    if (new_options) {
      collector_ = std::make_unique<train::RolloutCollector>(w->options, opt_.envs, opt_.threads);
      storage_ =
          std::make_unique<train::RolloutStorage>(train::rolloutShapeFor(w->options, opt_.envs));
    }
    if (new_options || collector_->successRadius() != w->success_radius_m) {
      // New arenas (a new run, or the curriculum moved): fresh seeds for every rebuild.
      const train::ArenaSeeds seeds =
          train::workerArenaSeeds(opt_.seed, uint64_t(w->options.run.seed),
                                  std::hash<std::string>()(id_), session_, resets_);
      collector_->reset(w->success_radius_m, seeds.arena, seeds.key);
      ++resets_;
    }
    weights_ = std::move(w);
    installed_version_ = weights_->version;
    radius_m_ = collector_->successRadius();
    ++versions_installed_;
    publishStatus();
    return true;
  } catch (const std::exception& e) {
    ++weights_rejected_;
    // The error may quote the message's options text or weight-file metadata: clipped.
    ROS_WARN_THROTTLE(10.0, "rollout worker %s: weights version %u rejected: %s", id_.c_str(),
                      msg->version, clipUntrusted(e.what(), kMaxUntrustedErrorChars).c_str());
    publishStatus();
    return false;
  }
}

void RolloutWorker::loop() {
  uint64_t sequence = 0;
  using Decision = train::WorkerPacing::Decision;
  while (!stop_ && ros::ok()) {
    // Any new message, also a lower version (a trainer restarted afresh), replaces the weights.
    if (has_new_) installNewest();
    if (!weights_) {
      ros::WallDuration(0.01).sleep();
      continue;
    }
    const uint32_t version = weights_->version;
    pacing_.actingWith(version);
    const Decision d = pacing_.decide(version, weights_->options.ppo.num_arenas);
    if (d != Decision::kCollect) {
      // Used up: the trainer can use no more chunks of this version; learning: everything
      // collected with it now would be stale. Either way: wait for the next one.
      ++pauses_;
      while (!stop_ && ros::ok() && !has_new_ &&
             (d == Decision::kUsedUp || pacing_.learningFrom(version)))
        ros::WallDuration(0.002).sleep();
      continue;
    }
    train::CollectInfo info;
    const auto abort = [&] {
      return stop_.load() || !ros::ok() || (opt_.abandon_stale && has_new_.load()) ||
             pacing_.learningFrom(version);
    };
    bool complete = false;
    try {
      complete = collector_->collect(weights_->actor, weights_->critic, weights_->vnorm,
                                     storage_.get(), &info, abort);
    } catch (const std::exception& e) {
      ROS_ERROR("rollout worker %s: collection failed: %s", id_.c_str(), e.what());
      break;
    }
    env_steps_ += uint64_t(info.steps) * opt_.envs;
    if (!complete) {
      if (!stop_ && ros::ok()) ++chunks_abandoned_;
      continue;
    }
    steps_per_s_ = double(info.steps) * opt_.envs / std::max(info.seconds, 1e-9);
    auto msg = boost::make_shared<fcmnet::ExperienceChunk>();
    fillExperienceChunk(*storage_, info, ChunkId{id_, session_, sequence, version}, *msg);
    if (opt_.training_key) {
      RunIdentity run;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        run = run_;
      }
      tagExperienceChunk(*opt_.training_key, run, *msg);
    }
    // Nobody connected (a trainer that has not yet connected to this worker): TCPROS would drop
    // the chunk, and a paced worker would then wait for weights that never come. Hold it.
    while (!stop_ && ros::ok() && chunk_pub_.getNumSubscribers() == 0 &&
           !(opt_.abandon_stale && has_new_.load()))
      ros::WallDuration(0.01).sleep();
    if (chunk_pub_.getNumSubscribers() == 0) {
      if (!stop_ && ros::ok()) ++chunks_abandoned_;
      continue;
    }
    msg->header.stamp = wallStamp();
    chunk_bytes_ = ros::serialization::serializationLength(*msg);
    const double tp = ros::WallTime::now().toSec();
    chunk_pub_.publish(msg);
    publish_s_ = ros::WallTime::now().toSec() - tp;
    publish_total_s_ += publish_s_;
    collect_total_s_ += info.seconds;
    collected_steps_ += uint64_t(info.steps) * opt_.envs;
    ++sequence;
    pacing_.sent();
    ++chunks_sent_;
    publishStatus();
    if (opt_.max_chunks > 0 && int64_t(chunks_sent_.load()) >= opt_.max_chunks) break;
  }
  const uint64_t sent = chunks_sent_;
  ROS_INFO(
      "rollout worker %s: %llu chunks sent (%llu abandoned), %u bytes each, publish %.3f ms mean; "
      "collection %.0f env steps/s (sent chunks)",
      id_.c_str(), static_cast<unsigned long long>(sent),
      static_cast<unsigned long long>(chunks_abandoned_.load()), chunk_bytes_.load(),
      sent ? 1e3 * publish_total_s_ / double(sent) : 0.0,
      collect_total_s_ > 0 ? double(collected_steps_) / collect_total_s_ : 0.0);
  done_ = true;
}

void RolloutWorker::publishStatus() {
  auto s = boost::make_shared<fcmnet::WorkerStatus>();
  s->header.stamp = wallStamp();
  s->worker = id_;
  s->session = session_;
  s->policy_version = installed_version_;
  s->received_version = received_version_;
  s->first_received_version = first_received_;
  s->versions_received = versions_received_;
  s->versions_installed = versions_installed_;
  s->weights_rejected = weights_rejected_;
  s->chunks_sent = chunks_sent_;
  s->chunks_abandoned = chunks_abandoned_;
  s->pauses = pauses_;
  s->env_steps = env_steps_;
  s->steps_per_s = steps_per_s_;
  s->success_radius_m = radius_m_;
  s->publish_seconds = publish_s_;
  s->chunk_bytes = chunk_bytes_;
  s->trainer_status_ignored = statuses_ignored_;
  std::lock_guard<std::mutex> status_lock(status_mutex_);  // sequence numbers in publication order
  s->sequence = status_sequence_++;
  if (opt_.training_key) {
    RunIdentity run;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      run = run_;
    }
    tagWorkerStatus(*opt_.training_key, run, *s);
  }
  status_pub_.publish(s);
}

int RolloutWorker::spin() {
  ros::AsyncSpinner spinner(1);
  spinner.start();
  while (ros::ok() && !done_) ros::WallDuration(0.05).sleep();
  stop_ = true;
  if (thread_.joinable()) thread_.join();
  // Let the last chunk's connection drain before the process goes.
  ros::WallDuration(0.2).sleep();
  return 0;
}

}  // namespace fcmnet::bridge
