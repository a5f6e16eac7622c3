#pragma once
/// @file trainer_node.h
/// MAPPO training over ROS (docs/design.md §5), embedded mode: the ROS-free fcmnet::train::Trainer
/// runs its vectorized arenas in this process, in a worker thread (never in a callback), exactly as
/// `fcmnet train` does for the same options (same run directory layout, checkpoints, resume,
/// metrics, learning curve). After every update the node publishes the new weights, versioned, on
/// the latched topic `fcmnet/weights` and its progress on the latched topic
/// `fcmnet/trainer_status` (also every ~status_period_s without an update: the last status with
/// its chunk reception counters brought up to date). On shutdown it asks the trainer to stop after
/// the current update, which then writes its final checkpoint.
///
/// Weights versions: 1 = the run's initial weights (published before the first update), k + 1
/// after update k; a resumed run continues from its checkpoint's update count.
///
/// Aggregate mode (~mode: aggregate): the experience comes from rollout_worker nodes instead, as
/// fcmnet/ExperienceChunk messages on `fcmnet/experience`; the weights message then also carries
/// what the workers need to collect exactly as the embedded trainer would (options, curriculum
/// radius, exact critic, value normaliser). A chunk is checked in the subscriber callback
/// (validateExperienceChunk, per-worker sequence numbers, version lag) and queued; the training
/// thread fills an update of ppo.num_arenas arenas from chunks whose version is within
/// ~max_policy_lag of the weights being trained (0: only the current one), then runs
/// Trainer::stepWith. Rejected chunks are counted in the status and warned about (throttled).
/// Workers may come and go at any time: that changes how fast updates fill, not what they hold.
/// What is decided about chunks (accepted or why not, the queue, an update's fill, the counters)
/// is train::ExperienceAggregator's (ROS-free, fcmnet/train/experience_aggregator.h); the node
/// converts, checks (checkIncomingChunk), schedules and publishes.
///
/// Authenticated training (~training_key_file, docs/security.md): the node draws a run identity
/// at start (a random nonce and its namespace), announces it in its tagged, latched status, tags
/// every status and the workers' part of every weights message, and drops (and counts) chunks
/// that are untagged or forged, of another run, replayed or oversized.

#include <ros/ros.h>

#include <atomic>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "fcmnet/ExperienceChunk.h"
#include "fcmnet/TrainerStatus.h"
#include "fcmnet/bridge/experience.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/core/run_auth.h"
#include "fcmnet/core/team_auth.h"
#include "fcmnet/core/weights_signing.h"
#include "fcmnet/train/experience_aggregator.h"
#include "fcmnet/train/trainer.h"

namespace fcmnet::bridge {

/// Where a trainer node's experience comes from (~mode): embedded (its own arenas) | aggregate
/// (rollout workers).
enum class TrainerMode { kEmbedded, kAggregate };
std::string toString(TrainerMode m);
/// The mode spelled `s`; else std::invalid_argument naming `field`, `s` and the words allowed.
TrainerMode parseTrainerMode(std::string_view field, const std::string& s);

struct TrainerNodeOptions {
  std::string config;                  ///< training options YAML; "" only with resume
  std::vector<std::string> overrides;  ///< `section.key=value`, applied in order after the file
  std::string run_dir;                 ///< run directory (options, metrics, checkpoints, weights)
  bool resume = false;                 ///< continue the run in run_dir from its newest checkpoint
  /// Start updating once this many subscribers are connected to the weights topic (0: at once),
  /// waiting at most wait_for_subscribers_s; the initial weights are published before.
  int wait_for_subscribers = 0;
  double wait_for_subscribers_s = 30.0;  ///< [s]
  bool exit_when_done = false;  ///< exit (status 0) when total_steps is reached; else keep the
                                ///< latched weights available until shutdown
  TrainerMode mode = TrainerMode::kEmbedded;
  int max_policy_lag = 0;          ///< aggregate: oldest usable chunk = current version - this
  double worker_timeout_s = 10.0;  ///< aggregate: a worker silent this long is not counted [s]
  double warn_period_s = 10.0;     ///< aggregate: at most one rejected-chunk warning per period
  int experience_queue_size = 16;  ///< aggregate: subscriber queue of fcmnet/experience [chunks]
  /// aggregate: the trainer also collects chunks of this many arenas itself, in its training
  /// thread (0: workers only). Must divide ppo.num_arenas. One such chunk goes into every update
  /// (when no worker chunk is waiting); more only after the workers sent nothing usable for
  /// local_wait_s.
  int local_envs = 0;
  double local_wait_s = 1.0;  ///< aggregate with local_envs: see local_envs [s]
  /// Republish fcmnet/trainer_status when none was published for this long (a trainer starved
  /// of chunks, a long update), so that its counters stay visible; 0: only at start, after
  /// updates and at the end [s].
  double status_period_s = 5.0;
  /// Signed weights (docs/security.md): the secret key file (fcmnet signkey) every published
  /// weights message is signed with, and the key read from it at start-up; "" = unsigned.
  std::string weights_secret_key_file;
  std::shared_ptr<const WeightsSecretKey> weights_secret_key;
  /// Authenticated training (docs/security.md): the key file (the team key or a training key of
  /// its own, 32 raw bytes, mode 0600) that chunks, statuses and the workers' weights are tagged
  /// with, and the key read from it at start-up; "" = unauthenticated (as before).
  std::string training_key_file;
  std::shared_ptr<const TeamKey> training_key;

  /// The node's parameters (trainer_node.cpp; the defaults are the initialisers above).
  static const ParamTable<TrainerNodeOptions>& paramTable();
  /// Reads the table, checks the rules across parameters, loads the key, then finish().
  /// @throw std::invalid_argument naming the parameter, its value and what is allowed.
  static TrainerNodeOptions fromParams(ParamReader& params);
};

/// The training options the node runs with, loaded as `fcmnet train` loads them: the config file
/// plus overrides, or with resume and no config the run's own (checkpointed) options plus
/// overrides. @throw fcmnet::train::ConfigError / CheckpointError.
train::TrainOptions trainOptionsFor(const TrainerNodeOptions& options);

/// The weight-file bytes of a trainer's current weights (as in its weights.safetensors: with a
/// critic time input, whose layout the weight format does not have, the critic is a fixed fresh
/// one; robots run the actor only).
std::string trainerWeightsBytes(const train::Trainer& trainer);
/// The same, signed under `key` with weights version `version` (signWeights); unsigned when `key`
/// is null.
std::string trainerWeightsBytes(const train::Trainer& trainer, uint32_t version,
                                const WeightsSecretKey* key);

/// Whether a periodic trainer_status is due at `now_s`: `period_s` > 0 and at least `period_s`
/// since the last status of any kind, published at `last_s` (seconds of one steady clock).
bool statusDue(double last_s, double now_s, double period_s);

class TrainerNode {
 public:
  /// Builds the trainer (a bad config or run directory throws here, before anything is
  /// published), advertises the topics and publishes the initial weights.
  TrainerNode(ros::NodeHandle nh, const TrainerNodeOptions& options);
  /// Stops the trainer after its current update (final checkpoint) and joins its thread.
  ~TrainerNode();
  TrainerNode(const TrainerNode&) = delete;
  TrainerNode& operator=(const TrainerNode&) = delete;

  /// Trains until shutdown (or, with exit_when_done, until total_steps). Returns the exit status:
  /// 0, or 1 when training failed.
  int spin();

 private:
  void trainLoop();
  void aggregateLoop();
  void onChunk(const fcmnet::ExperienceChunk::ConstPtr& msg);
  void requestStop();
  void onUpdate(const train::UpdateStats& st);
  void publishWeights();
  void publishStatus(uint8_t state, const std::string& message = "");
  void onStatusTimer(const ros::SteadyTimerEvent& event);
  void fillReceptionLocked(fcmnet::TrainerStatus& status) const;                  // under mutex_
  void sendStatusLocked(const boost::shared_ptr<fcmnet::TrainerStatus>& status);  // status_mutex_

  ros::NodeHandle nh_;
  TrainerNodeOptions opt_;
  RunIdentity run_;  // nonce 0 without a training key
  std::unique_ptr<std::streambuf> log_buf_;
  std::unique_ptr<std::ostream> log_;
  std::unique_ptr<train::Trainer> trainer_;
  ros::Publisher weights_pub_, status_pub_;
  ros::Subscriber experience_sub_;
  // Aggregate with ~local_envs: the trainer's own collection (training thread only).
  std::unique_ptr<train::RolloutCollector> local_;
  std::unique_ptr<train::RolloutStorage> local_storage_;
  uint64_t local_sequence_ = 0, local_resets_ = 0;
  fcmnet::ExperienceChunk::ConstPtr collectLocal();
  bool aggregate_ = false;
  ChunkShape chunk_shape_;
  std::atomic<bool> stop_{false};
  // The last status published (its counters refreshed by the timer) and when (steady clock, s).
  std::mutex status_mutex_;  // taken before mutex_
  boost::shared_ptr<fcmnet::TrainerStatus> last_status_;
  double last_status_s_ = 0;
  uint64_t status_sequence_ = 0;
  ros::SteadyTimer status_timer_;

  std::mutex mutex_;  // guards the fields below
  std::condition_variable cv_;
  bool done_ = false;
  bool failed_ = false;
  uint32_t version_ = 0;
  uint32_t weights_bytes_ = 0;
  double last_eval_length_ = 0, last_eval_success_ = 0;
  std::unique_ptr<train::ExperienceAggregator> agg_;  // aggregate mode: the chunks' decisions
  std::thread thread_;
};

}  // namespace fcmnet::bridge
