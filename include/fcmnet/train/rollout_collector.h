#pragma once
/// @file rollout_collector.h
/// Rollout collection (docs/design.md §4): E vectorized arenas stepped T times with the batched
/// actor and critic, into a RolloutStorage. The one implementation behind both the embedded Trainer
/// (Trainer::step) and the rollout_worker node (aggregate mode), so the experience a worker sends
/// is what the embedded trainer would have collected with the same arenas, keys and weights.
///
/// Per step t: the StepKey of arena e is (key_seed, episode id, step) with episode id
/// `VecArena::episodeId(e) + (key_arena_offset << 32)`; actions are sampled with the key's uniform;
/// observations, critic states (with ppo.critic_time_input the time remaining appended), the
/// self-memory (h, c) fed in, log-probs, raw (denormalised) values, scaled rewards, dones and
/// time-outs and the scripted oracle's action for every robot (the teacher's label) are stored; at
/// time-outs with ppo.bootstrap_timeouts V(cut-off state) is stored; after the last step V(s_T).
/// Self-memory is zeroed when an arena's episode ends. The arenas and the memory carry over from
/// one collect() to the next.

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "fcmnet/core/batch_runner.h"
#include "fcmnet/core/model_config.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/parameters.h"
#include "fcmnet/train/rollout.h"
#include "fcmnet/train/train_options.h"
#include "fcmnet/train/value_norm.h"

namespace fcmnet::sim {
class VecArena;
}
namespace fcmnet::train {
class Task;
}

namespace fcmnet::train {

/// The actor / critic network specs a run trains (model.train_order = random permutes the chains;
/// the critic's input gains the time input with ppo.critic_time_input; model.critic_variant =
/// nocomm makes the critic one LSTM per robot).
NetworkSpec trainingActorSpec(const TrainOptions& o);
NetworkSpec trainingCriticSpec(const TrainOptions& o);
/// Whether a run's rollouts and its PPO updates sample the binarizer (model.train_binarizer =
/// stochastic) instead of taking the sign: both sides ask here, so a fresh sample's ratio is 1.
bool trainingSamplesBits(const TrainOptions& o);
/// The settings of a training actor forward that acting (RolloutCollector::collect) and the PPO
/// update (PpoLearner) must share for a fresh sample's PPO ratio to be exactly 1: the
/// binarizer samples or takes the sign (trainingSamplesBits), message loss is drawn from the
/// keys (model.loss_prob), bits `bit_drop_from`.. are dropped with `bit_drop_prob`. The caller
/// adds the batch, the inputs, the memory, the keys and the outputs.
ForwardArgs<float> trainingActorArgs(const TrainOptions& o, int bit_drop_from,
                                     double bit_drop_prob);
/// The settings of an actor forward that acts as the model `c` is deployed (greedy evaluation, a
/// learned teacher's labels): its own binarizer (ModelConfig::stochasticBits) and its own message
/// loss, drawn from the keys. The caller adds the batch, the inputs and the outputs.
ForwardArgs<float> deployedActorArgs(const ModelConfig& c);
/// The rollout shape of a run with `arenas` arenas (T = ppo.rollout_steps).
RolloutShape rolloutShapeFor(const TrainOptions& o, int arenas);

/// What a collection measured besides the stored experience.
struct CollectInfo {
  struct Episode {
    int length = 0;  ///< [steps]
    bool success = false;
  };
  std::vector<Episode> finished;  ///< episodes that ended, in step then arena order
  double sq_dist_sum = 0;         ///< Σ over steps, arenas and robots of |p_i - g_i|² [m²]
  double arena_seconds = 0;       ///< time spent stepping the arenas (physics) [s]
  int steps = 0;                  ///< team steps per arena collected (T when complete)
  double seconds = 0;             ///< wall time of the collection [s]

  /// Appends `other` (another chunk of the same update).
  void append(const CollectInfo& other);
};

class RolloutCollector {
 public:
  /// `arenas` arenas; `threads` threads for the batched forwards (at most `arenas` are used).
  /// Call reset() before the first collect(). @throw ConfigError / std::invalid_argument.
  RolloutCollector(const TrainOptions& opts, int arenas, int threads);
  ~RolloutCollector();
  RolloutCollector(const RolloutCollector&) = delete;
  RolloutCollector& operator=(const RolloutCollector&) = delete;

  /// Bit dropout of the actor's messages while acting (ForwardArgs::bit_drop_from / _prob;
  /// ppo.bit_dropout_keep): bits `from`.. dropped with probability `prob`. Off (prob 0) unless set.
  void setBitDrop(int from, double prob) {
    bit_drop_from_ = from;
    bit_drop_prob_ = prob;
  }
  /// (Re)builds the arenas with success radius `success_radius_m` [m], seeded `arena_seed` (arena
  /// r: arena_seed + 100·r, VecArena), keys seeded `key_seed` with episode ids offset by
  /// `key_arena_offset` arenas; zeroes the self-memory.
  void reset(double success_radius_m, uint64_t arena_seed, uint64_t key_seed,
             int key_arena_offset = 0);

  /// Collects out->shape().steps steps of every arena with `actor` and `critic` (their layouts must
  /// be trainingActorSpec / trainingCriticSpec's); with ppo.value_normalization `vnorm` turns the
  /// critic's output into raw values. `out` must have rolloutShapeFor(opts, arenas())'s shape
  /// (any T). `abort`, when given, is asked before every step: true stops the collection there
  /// (returns false; `out` is then incomplete, the arenas and memory keep where they are).
  /// @throw std::invalid_argument for a storage of another shape or parameters of another layout.
  bool collect(const Parameters<float>& actor, const Parameters<float>& critic,
               const ValueNormalizer& vnorm, RolloutStorage* out, CollectInfo* info,
               const std::function<bool()>& abort = {});

  /// The collection's complete state: the arenas (VecArena::saveState), the actor's and critic's
  /// self-memory, the success radius and the key seeding. restoreState() into a collector of the
  /// same options and arena count continues bit-exactly (a resumed training run then equals the
  /// uninterrupted one). @throw std::invalid_argument for bytes of another shape.
  std::string saveState() const;
  void restoreState(const std::string& bytes);

  int arenas() const { return E_; }
  double successRadius() const { return radius_; }
  /// The path-finding arenas (task pathfinding). @throw std::logic_error for another task.
  const sim::VecArena& vecArena() const;
  /// The task the collector steps (train/task.h).
  const Task& task() const { return *task_; }

 private:
  int bit_drop_from_ = 0;
  double bit_drop_prob_ = 0.0;
  void fillStates(const float* src, float* dst, bool terminal) const;
  StepKey keyOf(int e) const;
  /// Raw values V(term_states_) with the current critic memory (not advanced), into out [E][n].
  void valuesOf(const Parameters<float>& critic, const ValueNormalizer& vnorm, const StepKey* keys,
                float* out);

  TrainOptions opts_;
  ModelConfig cfg_;
  NetworkSpec actor_spec_, critic_spec_;
  int n_ = 0, E_ = 0, A_ = 0, H_ = 0, obs_dim_ = 0, state_dim_ = 0, raw_state_dim_ = 0;
  uint64_t key_seed_ = 0;
  uint64_t key_offset_ = 0;
  double radius_ = 0;
  std::unique_ptr<BatchRunner<float>> actor_, critic_;
  /// The weights of the current collect() packed for the small-batch kernel (Network::makePacked):
  /// a rollout step's forward is only E x n rows, where Eigen's GEMM would re-pack every weight
  /// matrix on every call (~20 % of the rollout inference).
  std::vector<float> actor_packed_, critic_packed_;
  std::unique_ptr<Task> task_;
  // Acting state [E][n][H] and scratch.
  std::vector<float> actor_h_, actor_c_, critic_h_, critic_c_;
  std::vector<float> logits_, values_, term_states_, term_values_;
  std::vector<float> input_scratch_;  // ModelConfig::actorInput's (own_state)
  std::vector<int> actions_;
  std::vector<StepKey> keys_, next_keys_;
  /// The learned teacher (ppo.teacher = learned): a privileged actor of its own weight file, run
  /// greedily on the centralized states with its own memory [E][n][H]; null otherwise.
  /// The learned teacher's forward of the current state (its input in input_scratch_).
  ForwardArgs<float> teacherArgs();
  std::unique_ptr<BatchRunner<float>> teacher_;
  ModelConfig teacher_cfg_;
  std::vector<float> teacher_params_, teacher_packed_;
  std::vector<float> teacher_h_, teacher_c_, teacher_h2_, teacher_c2_, teacher_logits_;
  /// The vectors of acting memory a saved state holds: the actor's and critic's (h, c), then the
  /// teacher's when there is one.
  std::vector<std::vector<float>*> memories();
  std::vector<const std::vector<float>*> memories() const;
  template <class Self>
  static auto memoriesOf(Self& self);  ///< the one list behind both memories()
};

}  // namespace fcmnet::train
