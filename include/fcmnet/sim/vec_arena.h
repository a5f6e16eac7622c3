#pragma once
/// @file vec_arena.h
/// Vectorized arenas (docs/design.md §3): E independent arenas stepped together, arena r seeded
/// `seed + 100·r` (as in the reference), each auto-reset when its episode ends. Observations and
/// states of all arenas are kept in contiguous float buffers laid out for a batched network.
/// Stepping may be split over worker threads; since the arenas are independent, results are
/// bitwise the same for any number of threads.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "fcmnet/sim/arena.h"

namespace fcmnet::sim {

class VecArena {
 public:
  /// @param num_threads worker threads for step() (1 = the calling thread only), [1, 256].
  /// @throw std::invalid_argument for invalid options, num_arenas < 1 or a bad num_threads.
  VecArena(const ArenaOptions& options, int num_arenas, uint64_t seed, int num_threads = 1);
  ~VecArena();
  VecArena(const VecArena&) = delete;
  VecArena& operator=(const VecArena&) = delete;

  /// Steps every arena with its n actions (`actions` is [E][n]); arenas whose episode ended are
  /// reset, and their observations/states are then those of the new episode's start.
  /// @throw std::invalid_argument naming arena, robot and value for an action outside 0..4
  /// (checked before any arena moves).
  void step(const int* actions);
  /// Starts a new episode in every arena (observations refreshed, records cleared).
  void resetAll();

  /// [E][n][obsDim(n)], current (after auto-reset: the new episode's first observation).
  const float* observations() const { return obs_.data(); }
  /// [E][n][stateDim(n)], current.
  const float* states() const { return states_.data(); }
  /// [E][n], rewards of the last step.
  const float* rewards() const { return rewards_.data(); }
  /// [E], 1 when the arena's episode ended at the last step (it has been reset since).
  const uint8_t* dones() const { return dones_.data(); }
  /// [E], 1 when the episode ended at the last step by the time limit (not success).
  const uint8_t* timeouts() const { return timeouts_.data(); }
  /// [E][n][obsDim] / [E][n][stateDim]: the observation/state reached by the last step, before
  /// the auto-reset (for bootstrapping through time-outs). Valid for arenas with dones()[r] = 1;
  /// for the others equal to observations()/states().
  const float* terminalObservations() const { return term_obs_.data(); }
  const float* terminalStates() const { return term_states_.data(); }

  struct EpisodeRecord {
    int arena;           ///< r
    uint64_t episode;    ///< the arena's episode index (Arena::episode())
    int length;          ///< steps
    bool success;        ///< ended with every robot at its goal
    double mean_return;  ///< sum over steps of the mean (over robots) reward
  };
  /// Episodes that ended in the last step, in arena order.
  const std::vector<EpisodeRecord>& finished() const { return finished_; }

  /// Every arena's state (Arena::saveState), concatenated with a small header. restoreState()
  /// into a VecArena of the same size and options continues bit-exactly; observations and states
  /// are refreshed from the restored arenas, the done flags and finished records cleared.
  std::string saveState() const;
  /// @throw std::invalid_argument for bytes of another size, team size or arena count.
  void restoreState(const std::string& bytes);

  /// Globally unique id of arena r's current episode: (uint64(r) << 32) | episode.
  uint64_t episodeId(int r) const { return (uint64_t(r) << 32) | arenas_[r]->episode(); }
  int stepCount(int r) const { return arenas_[r]->stepCount(); }
  Arena& arena(int r) { return *arenas_[r]; }
  const Arena& arena(int r) const { return *arenas_[r]; }
  int size() const { return int(arenas_.size()); }
  int numAgents() const { return n_; }
  int obsDim() const { return obs_dim_; }
  int stateDim() const { return state_dim_; }
  int numThreads() const { return num_threads_; }
  const ArenaOptions& options() const { return arenas_[0]->options(); }

 private:
  void stepRange(const int* actions, int begin, int end);
  void writeObs(int r, float* obs, float* states) const;
  /// Observations and states from the arenas as they are; rewards, flags and records cleared.
  void refreshAll();

  int n_, obs_dim_, state_dim_, num_threads_;
  std::vector<std::unique_ptr<Arena>> arenas_;
  std::vector<float> obs_, states_, rewards_, term_obs_, term_states_;
  std::vector<uint8_t> dones_, timeouts_;
  std::vector<EpisodeRecord> slot_;  // per arena, valid where dones_[r]
  std::vector<EpisodeRecord> finished_;
  struct Pool;
  std::unique_ptr<Pool> pool_;
};

}  // namespace fcmnet::sim
