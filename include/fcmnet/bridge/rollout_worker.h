#pragma once
/// @file rollout_worker.h
/// rollout_worker node (docs/design.md §5, aggregate mode): K vectorized arenas stepped with the
/// newest weights from the trainer's latched `fcmnet/weights`, sending fixed-size experience chunks
/// (T = the trainer's ppo.rollout_steps steps of the K arenas, fcmnet/ExperienceChunk) on
/// `fcmnet/experience` and its state on `fcmnet/worker_status`.
///
/// The collection is fcmnet::train::RolloutCollector, the embedded Trainer's own, with the
/// trainer's effective options, curriculum radius, exact critic and value normaliser (all carried
/// by the weights message of a trainer in aggregate mode): the workers run actor and critic, so a
/// chunk is exactly what the embedded trainer would have collected with those arenas and keys.
/// Every step of a chunk is acted by one weights version; new weights are installed between
/// chunks, or, with ~abandon_stale (default), at once, dropping the chunk in progress (which the
/// trainer would discard as stale anyway). Collection runs in a thread of its own; the weights
/// callback only stores the newest message. When to collect and when to wait is
/// train::WorkerPacing's (ROS-free, fcmnet/train/worker_pacing.h).
///
/// Authenticated training (~training_key_file, docs/security.md): the worker follows the run
/// announced in the trainer's tagged status (TrainerStatusFilter: an untagged, forged or replayed
/// status is ignored and counted), installs only weights whose training tag verifies for that run,
/// and tags its chunks and statuses with it.

#include <ros/ros.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "fcmnet/ExperienceChunk.h"
#include "fcmnet/TrainerStatus.h"
#include "fcmnet/Weights.h"
#include "fcmnet/bridge/params.h"
#include "fcmnet/bridge/training_auth.h"
#include "fcmnet/core/parameters.h"
#include "fcmnet/train/rollout_collector.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/value_norm.h"
#include "fcmnet/train/worker_pacing.h"

namespace fcmnet::bridge {

struct RolloutWorkerOptions {
  std::string worker_id;      ///< "" = the node's name
  int envs = 4;               ///< K arenas (must divide the trainer's ppo.num_arenas)
  int threads = 1;            ///< threads of the batched forwards
  int64_t seed = -1;          ///< arena / key seed; -1 = drawn from (run seed, worker id, session)
  bool abandon_stale = true;  ///< drop the chunk in progress when newer weights arrive
  /// Collect nothing the trainer cannot use: pause while a trainer at ~max_policy_lag 0 learns
  /// from the version this worker acts with (dropping the chunk in progress), and after
  /// (lag + 1) · ppo.num_arenas / envs chunks of one version (no more can ever be used), until
  /// new weights arrive.
  bool pause_while_learning = true;
  int64_t max_chunks = 0;  ///< stop sending after this many chunks (0 = never; benchmarks)
  /// Authenticated training (docs/security.md): the trainer's training key file and the key read
  /// from it at start-up; "" = unauthenticated (as before).
  std::string training_key_file;
  std::shared_ptr<const TeamKey> training_key;

  /// The node's parameters (rollout_worker.cpp; the defaults are the initialisers above).
  static const ParamTable<RolloutWorkerOptions>& paramTable();
  /// Reads the table, checks, then finish().
  /// @throw std::invalid_argument naming the parameter, its value and what is allowed.
  static RolloutWorkerOptions fromParams(ParamReader& params);
};

/// What a worker installs from a weights message of a trainer in aggregate mode.
struct WorkerWeights {
  uint32_t version = 0;
  std::string options_yaml;
  train::TrainOptions options;
  double success_radius_m = 0;
  Parameters<float> actor, critic;
  train::ValueNormalizer vnorm;
};
/// Checks and unpacks a weights message for a worker: CRC and weight file (weightsFromMessage),
/// the training options it carries, the exact critic's layout, the value normaliser's state.
/// @throw std::runtime_error (WeightsError, ConfigError) naming what is wrong.
WorkerWeights workerWeightsFromMessage(const fcmnet::Weights& msg);

class RolloutWorker {
 public:
  RolloutWorker(ros::NodeHandle nh, const RolloutWorkerOptions& options);
  /// Stops the collection thread.
  ~RolloutWorker();
  RolloutWorker(const RolloutWorker&) = delete;
  RolloutWorker& operator=(const RolloutWorker&) = delete;
  /// Runs until shutdown (or ~max_chunks). Returns the exit status.
  int spin();

 private:
  void onWeights(const fcmnet::Weights::ConstPtr& msg);
  void onTrainerStatus(const fcmnet::TrainerStatus::ConstPtr& msg);
  void loop();
  bool installNewest();
  void publishStatus();

  ros::NodeHandle nh_;
  RolloutWorkerOptions opt_;
  std::string id_;
  uint64_t session_ = 0;
  ros::Subscriber weights_sub_, status_sub_;
  ros::Publisher chunk_pub_, status_pub_;

  std::mutex mutex_;                  // guards newest_, held_, filter_, run_
  fcmnet::Weights::ConstPtr newest_;  // not yet installed
  fcmnet::Weights::ConstPtr held_;    // with a key: failed its tag (it may be of a run to adopt)
  std::atomic<bool> has_new_{false};
  train::WorkerPacing pacing_;
  TrainerStatusFilter filter_;
  RunIdentity run_;  // the run followed (with a key; copied from filter_)
  std::atomic<uint32_t> statuses_ignored_{0};
  std::mutex status_mutex_;  // the status's sequence and publication
  uint64_t status_sequence_ = 0;

  // Collection thread only.
  std::unique_ptr<WorkerWeights> weights_;
  std::unique_ptr<train::RolloutCollector> collector_;
  std::unique_ptr<train::RolloutStorage> storage_;
  uint64_t resets_ = 0;

  // Counters and state of the status (written by both threads).
  std::atomic<uint32_t> installed_version_{0}, received_version_{0}, first_received_{0};
  std::atomic<uint32_t> versions_received_{0}, versions_installed_{0}, weights_rejected_{0};
  std::atomic<uint64_t> chunks_sent_{0}, chunks_abandoned_{0}, env_steps_{0}, pauses_{0};
  std::atomic<double> steps_per_s_{0}, radius_m_{0}, publish_s_{0};
  std::atomic<uint32_t> chunk_bytes_{0};
  double publish_total_s_ = 0, collect_total_s_ = 0;  // collection thread: the summary line
  uint64_t collected_steps_ = 0;

  std::atomic<bool> stop_{false}, done_{false};
  std::thread thread_;
};

}  // namespace fcmnet::bridge
