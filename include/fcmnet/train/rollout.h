#pragma once
/// @file rollout.h
/// Rollout storage for one MAPPO update and its minibatches.
///
/// Buffers are contiguous, row-major: [T][E][n][dim] for per-robot data, [T][E] for per-arena data
/// (episodes end per arena). A training sample is one team step (t, e) with all n robots, because
/// the robots' channels couple them; samples are shuffled over the T·E team steps (no BPTT: the
/// self-memory (h, c) used when acting is stored and fed back as the initial state).

#include <cstdint>
#include <vector>

#include "fcmnet/core/parallel_for.h"
#include "fcmnet/core/random.h"
#include "fcmnet/core/step_key.h"
#include "fcmnet/train/gae.h"

namespace fcmnet::train {

struct RolloutShape {
  int steps = 0;          ///< T
  int arenas = 0;         ///< E
  int agents = 0;         ///< n
  int obs_dim = 0;        ///< actor input per robot (12 for n = 5)
  int state_dim = 0;      ///< critic input per robot (36 for n = 5, +1 with critic_time_input)
  int actor_hidden = 0;   ///< actor self-memory size H
  int critic_hidden = 0;  ///< critic self-memory size H
  /// A task with action masks (train/task.h: SMAC): its A, and the storage holds `avail` and
  /// `active`; 0 (path-finding): every action always available, every robot always acting, and
  /// both vectors stay empty.
  int masked_actions = 0;
};

/// What keys everything random inside the actor at one team step (docs/design.md §4): (run seed,
/// episode id, step). With the counter-based RNG the training forward of a sample re-derives the
/// draws made when acting. The model's own type, so a gathered minibatch feeds ForwardArgs::keys.
using StepKey = fcmnet::StepKey;

/// Buffers of one rollout. Fields are public vectors sized by the constructor; the `*At(t)`
/// accessors point at step t's [E][n][dim] slab.
class RolloutStorage {
 public:
  RolloutStorage() = default;
  /// @throw std::invalid_argument for a non-positive T, E, n or negative dimension.
  explicit RolloutStorage(const RolloutShape& shape);

  const RolloutShape& shape() const { return shape_; }
  /// T·E team steps.
  int numSamples() const { return shape_.steps * shape_.arenas; }

  std::vector<float> obs;                ///< [T][E][n][obs_dim]
  std::vector<float> states;             ///< [T][E][n][state_dim]
  std::vector<int32_t> actions;          ///< [T][E][n]
  std::vector<int32_t> teacher_actions;  ///< [T][E][n] the teacher's action (ppo.teacher; -1: none)
  std::vector<float> logp;               ///< [T][E][n] log π_old(a)
  std::vector<float> values;             ///< [T][E][n] V_old(s) (normalised if value norm. is on)
  std::vector<float> rewards;            ///< [T][E][n]
  std::vector<uint8_t> dones;            ///< [T][E] the step ended the episode
  std::vector<uint8_t> timeouts;         ///< [T][E] ... by the time limit
  std::vector<float> terminal_values;    ///< [T][E][n] V(last state) at time-outs (bootstrapping)
  std::vector<float> actor_h, actor_c;   ///< [T][E][n][actor_hidden] self-memory fed in at t
  std::vector<float> critic_h, critic_c;  ///< [T][E][n][critic_hidden]
  std::vector<StepKey> keys;              ///< [T][E]
  std::vector<float> last_values;         ///< [E][n] V(s_T)
  std::vector<float> advantages;          ///< [T][E][n], filled by computeAdvantages
  std::vector<float> returns;             ///< [T][E][n], filled by computeAdvantages
  /// With shape().masked_actions = A > 0 only (else empty): the actions available at t
  /// [T][E][n][A] (1 = available) and whether the agent acted (was alive) at t [T][E][n]; a
  /// step with active 0 carries no loss.
  std::vector<uint8_t> avail;
  std::vector<uint8_t> active;

  float* obsAt(int t) { return obs.data() + rowOffset(t) * shape_.obs_dim; }
  float* statesAt(int t) { return states.data() + rowOffset(t) * shape_.state_dim; }
  int32_t* actionsAt(int t) { return actions.data() + rowOffset(t); }
  int32_t* teacherActionsAt(int t) { return teacher_actions.data() + rowOffset(t); }
  float* logpAt(int t) { return logp.data() + rowOffset(t); }
  float* valuesAt(int t) { return values.data() + rowOffset(t); }
  float* rewardsAt(int t) { return rewards.data() + rowOffset(t); }
  uint8_t* donesAt(int t) { return dones.data() + size_t(t) * shape_.arenas; }
  uint8_t* timeoutsAt(int t) { return timeouts.data() + size_t(t) * shape_.arenas; }
  float* terminalValuesAt(int t) { return terminal_values.data() + rowOffset(t); }
  float* actorHAt(int t) { return actor_h.data() + rowOffset(t) * shape_.actor_hidden; }
  float* actorCAt(int t) { return actor_c.data() + rowOffset(t) * shape_.actor_hidden; }
  float* criticHAt(int t) { return critic_h.data() + rowOffset(t) * shape_.critic_hidden; }
  float* criticCAt(int t) { return critic_c.data() + rowOffset(t) * shape_.critic_hidden; }
  StepKey* keysAt(int t) { return keys.data() + size_t(t) * shape_.arenas; }
  uint8_t* availAt(int t) { return avail.data() + rowOffset(t) * shape_.masked_actions; }
  uint8_t* activeAt(int t) { return active.data() + rowOffset(t); }

  /// GAE over the stored rewards/values/dones (values and last_values must be raw, i.e.
  /// denormalised, values here). Fills `advantages` and `returns`.
  void computeAdvantages(const GaeParams& p);

 private:
  size_t rowOffset(int t) const { return size_t(t) * shape_.arenas * shape_.agents; }
  RolloutShape shape_;
};

/// A permutation of [0, num_samples) drawn with `rng` (Fisher-Yates; deterministic given the RNG
/// state), cut into `num_minibatches` contiguous parts whose sizes differ by at most one.
/// @throw std::invalid_argument when num_minibatches is < 1 or > num_samples.
std::vector<std::vector<int32_t>> shuffledMinibatches(int num_samples, int num_minibatches,
                                                      Rng& rng);

/// A minibatch gathered into contiguous arrays: the same fields as RolloutStorage with the
/// [T][E] sample axes replaced by one axis of B samples ([B][n][dim], [B][n], [B]).
struct Minibatch {
  int size = 0;                 ///< B
  int agents = 0;               ///< n
  std::vector<int32_t> sample;  ///< [B] t·E + e of each sample
  std::vector<int32_t> arena;   ///< [B] e
  std::vector<float> obs, states;
  std::vector<int32_t> actions;
  std::vector<int32_t> teacher_actions;
  std::vector<float> logp, values, advantages, returns;
  std::vector<float> actor_h, actor_c, critic_h, critic_c;
  std::vector<StepKey> keys;           ///< [B]
  std::vector<uint8_t> avail, active;  ///< [B][n][A], [B][n]; empty without masks
};

/// Copies samples `indices[0..count)` of `r` into `out`, resizing its vectors (capacity is kept,
/// so a reused Minibatch does not allocate again). @throw std::out_of_range for a bad index.
/// With `pf`, the rows are copied in ranges over its threads (the same bytes as without).
void gatherMinibatch(const RolloutStorage& r, const int32_t* indices, int count, Minibatch* out,
                     const ParallelFor& pf = {});

}  // namespace fcmnet::train
