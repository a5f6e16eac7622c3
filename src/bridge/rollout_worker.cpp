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
    : nh_(nh), opt_(options) {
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
  if (opt_.pause_while_learning)
    status_sub_ = nh_.subscribe("fcmnet/trainer_status", 4, &RolloutWorker::onTrainerStatus, this,
                                ros::TransportHints().tcpNoDelay());
  ROS_INFO("rollout worker %s: %d arenas, %d thread(s), session %016llx; waiting for weights on %s",
           id_.c_str(), opt_.envs, opt_.threads, static_cast<unsigned long long>(session_),
           weights_sub_.getTopic().c_str());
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
  trainer_learning_ = msg->max_policy_lag == 0 ? msg->learning_version : 0;
  trainer_lag_ = msg->max_policy_lag;
}

bool RolloutWorker::learningFrom(uint32_t version) const {
  return opt_.pause_while_learning && trainer_learning_.load() == version;
}

bool RolloutWorker::installNewest() {
  fcmnet::Weights::ConstPtr msg;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    msg.swap(newest_);
    has_new_ = false;
  }
  if (!msg) return false;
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
      uint64_t arena_seed, key_seed;
      if (opt_.seed >= 0) {
        arena_seed = resets_ == 0 ? uint64_t(opt_.seed) : counterHash(uint64_t(opt_.seed), resets_);
        key_seed = uint64_t(opt_.seed);
      } else {
        arena_seed = key_seed = counterHash(uint64_t(w->options.run.seed),
                                            std::hash<std::string>()(id_), session_, resets_);
      }
      collector_->reset(w->success_radius_m, arena_seed, key_seed);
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
  uint32_t counted_version = 0;
  uint64_t sent_of_version = 0;  // chunks sent of counted_version
  while (!stop_ && ros::ok()) {
    // Any new message, also a lower version (a trainer restarted afresh), replaces the weights.
    if (has_new_) installNewest();
    if (!weights_) {
      ros::WallDuration(0.01).sleep();
      continue;
    }
    const uint32_t version = weights_->version;
    if (version != counted_version) {
      counted_version = version;
      sent_of_version = 0;
    }
    const uint64_t usable =
        uint64_t(trainer_lag_.load() + 1) * uint64_t(weights_->options.ppo.num_arenas / opt_.envs);
    if (opt_.pause_while_learning && sent_of_version >= usable) {
      // The trainer can use no more chunks of this version: wait for the next one.
      ++pauses_;
      while (!stop_ && ros::ok() && !has_new_) ros::WallDuration(0.002).sleep();
      continue;
    }
    if (learningFrom(version)) {
      // Everything collected with this version now would be stale: wait for the next one.
      ++pauses_;
      while (!stop_ && ros::ok() && !has_new_ && learningFrom(version))
        ros::WallDuration(0.002).sleep();
      continue;
    }
    train::CollectInfo info;
    const auto abort = [&] {
      return stop_.load() || !ros::ok() || (opt_.abandon_stale && has_new_.load()) ||
             learningFrom(version);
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
    msg->header.stamp = wallStamp();
    chunk_bytes_ = ros::serialization::serializationLength(*msg);
    const double tp = ros::WallTime::now().toSec();
    chunk_pub_.publish(msg);
    publish_s_ = ros::WallTime::now().toSec() - tp;
    publish_total_s_ += publish_s_;
    collect_total_s_ += info.seconds;
    collected_steps_ += uint64_t(info.steps) * opt_.envs;
    ++sequence;
    ++sent_of_version;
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
