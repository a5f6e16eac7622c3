#pragma once
/// @file worker_pacing.h
/// What a rollout worker decides, without ROS (docs/design.md §5; rollout_worker only converts,
/// schedules and publishes): whether to collect a chunk now or to wait (~pause_while_learning:
/// the trainer can use no more chunks of the version it acts with, or a lag-0 trainer learns from
/// that version), whether a chunk in progress is to be dropped, and the seeds of its arenas.
/// Thread-safe: the trainer's status comes in the ROS spinner thread, the rest in the collection
/// thread.

#include <atomic>
#include <cstdint>

namespace fcmnet::train {

class WorkerPacing {
 public:
  /// `envs`: the worker's arenas (K); `pause_while_learning`: collect nothing the trainer cannot
  /// use (false: always collect).
  WorkerPacing(int envs, bool pause_while_learning) : envs_(envs), pause_(pause_while_learning) {}

  /// The trainer's status (one the worker accepted): its ~max_policy_lag and the version its
  /// update in progress learns from (0: collecting).
  void trainerStatus(uint32_t max_policy_lag, uint32_t learning_version) {
    learning_ = max_policy_lag == 0 ? learning_version : 0;
    lag_ = max_policy_lag;
  }
  /// The worker acts with weights `version` now (counting of its chunks restarts on a change).
  void actingWith(uint32_t version) {
    if (version != version_) {
      version_ = version;
      sent_ = 0;
    }
  }
  /// A chunk of the version acted with was sent.
  void sent() { ++sent_; }

  enum class Decision {
    kCollect,
    kUsedUp,    ///< the trainer can use no more chunks of this version: wait for new weights
    kLearning,  ///< a lag-0 trainer learns from this version: anything collected would be stale
  };
  /// What to do with weights `version` and a trainer whose updates have `update_arenas` arenas:
  /// wait after (lag + 1) · update_arenas / envs chunks of one version, or while a lag-0 trainer
  /// learns from it.
  Decision decide(uint32_t version, int update_arenas) const {
    if (!pause_) return Decision::kCollect;
    const uint64_t usable = uint64_t(lag_.load() + 1) * uint64_t(update_arenas / envs_);
    if (version == version_ && sent_ >= usable) return Decision::kUsedUp;
    if (learningFrom(version)) return Decision::kLearning;
    return Decision::kCollect;
  }
  /// Whether a lag-0 trainer learns from `version` now (a chunk of it in progress is dropped).
  bool learningFrom(uint32_t version) const { return pause_ && learning_.load() == version; }

 private:
  int envs_;
  bool pause_;
  std::atomic<uint32_t> learning_{0};  // the trainer's learning_version at lag 0, else 0
  std::atomic<uint32_t> lag_{0};       // the trainer's ~max_policy_lag
  uint32_t version_ = 0;               // collection thread: the version acted with ...
  uint64_t sent_ = 0;                  // ... and the chunks sent of it
};

/// The seeds of a worker's arenas and step keys for its `resets`-th (re)build: from ~seed when it
/// is >= 0 (the first build exactly ~seed), else drawn from the run's seed, the worker id's hash
/// and its session, so that workers never repeat each other.
struct ArenaSeeds {
  uint64_t arena = 0, key = 0;
};
ArenaSeeds workerArenaSeeds(int64_t seed_param, uint64_t run_seed, uint64_t id_hash,
                            uint64_t session, uint64_t resets);

}  // namespace fcmnet::train
