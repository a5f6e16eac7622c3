#include "fcmnet/train/rollout_collector.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <stdexcept>
#include <string>

#include "fcmnet/core/policy.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/sim/vec_arena.h"
#include "fcmnet/train/masked_policy.h"
#include "fcmnet/train/run_config.h"
#include "fcmnet/train/task.h"

namespace fcmnet::train {

namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

NetworkSpec trainingActorSpec(const TrainOptions& o) {
  NetworkSpec s = actorSpec(modelConfigFrom(o));
  // Training sees permuted chains (same layout); evaluation and the weights keep model.order.
  if (o.model.train_order == TrainOrder::kRandom) s.random_order = true;
  return s;
}

NetworkSpec trainingCriticSpec(const TrainOptions& o) {
  const ModelConfig cfg = modelConfigFrom(o);
  NetworkSpec s = criticSpec(cfg);
  if (o.model.critic_variant == CriticVariant::kNocomm) s.variant = Variant::kNocomm;
  if (o.model.train_order == TrainOrder::kRandom && s.variant == Variant::kFcmnet)
    s.random_order = true;
  s.in_dim = cfg.stateDim() + (o.ppo.critic_time_input ? 1 : 0);
  return s;
}

bool trainingSamplesBits(const TrainOptions& o) {
  return o.model.train_binarizer == Binarizer::kStochastic;
}

ForwardArgs<float> trainingActorArgs(const TrainOptions& o, int bit_drop_from,
                                     double bit_drop_prob) {
  ForwardArgs<float> f;
  f.stochastic = trainingSamplesBits(o);
  f.apply_loss = o.model.loss_prob > 0;
  f.bit_drop_from = bit_drop_from;
  f.bit_drop_prob = bit_drop_prob;
  return f;
}

ForwardArgs<float> deployedActorArgs(const ModelConfig& c) {
  ForwardArgs<float> f;
  f.stochastic = c.stochasticBits();
  f.apply_loss = c.loss_prob > 0;
  return f;
}

RolloutShape rolloutShapeFor(const TrainOptions& o, int arenas) {
  const ModelConfig cfg = modelConfigFrom(o);
  RolloutShape shape;
  shape.steps = o.ppo.rollout_steps;
  shape.arenas = arenas;
  shape.agents = cfg.num_agents;
  shape.obs_dim = cfg.actorInDim();  // the actor's input: an observation or a privileged state
  shape.state_dim = cfg.stateDim() + (o.ppo.critic_time_input ? 1 : 0);
  shape.actor_hidden = cfg.hidden;
  shape.critic_hidden = cfg.hidden;
  if (o.task != TaskKind::kPathfinding && taskSizes(o).masks)
    shape.masked_actions = cfg.num_actions;
  return shape;
}

void CollectInfo::append(const CollectInfo& other) {
  finished.insert(finished.end(), other.finished.begin(), other.finished.end());
  sq_dist_sum += other.sq_dist_sum;
  arena_seconds += other.arena_seconds;
  steps = std::max(steps, other.steps);
  seconds = std::max(seconds, other.seconds);
}

RolloutCollector::RolloutCollector(const TrainOptions& opts, int arenas, int threads)
    : opts_(opts) {
  validate(opts_);
  if (arenas < 1)
    throw std::invalid_argument("RolloutCollector: arenas = " + std::to_string(arenas) +
                                ", need >= 1");
  if (threads < 1)
    throw std::invalid_argument("RolloutCollector: threads = " + std::to_string(threads) +
                                ", need >= 1");
  cfg_ = modelConfigFrom(opts_);
  actor_spec_ = trainingActorSpec(opts_);
  critic_spec_ = trainingCriticSpec(opts_);
  n_ = cfg_.num_agents;
  E_ = arenas;
  A_ = cfg_.num_actions;
  H_ = cfg_.hidden;
  obs_dim_ = cfg_.actorInDim();
  raw_state_dim_ = cfg_.stateDim();
  state_dim_ = critic_spec_.in_dim;
  // Process-wide (the pools are shared by every runner of a thread count): a trainer's, a
  // rollout worker's and an evaluation's runners all poll as run.pool_spin_us says.
  setPoolSpinMicroseconds(opts_.run.pool_spin_us);
  actor_ = std::make_unique<BatchRunner<float>>(actor_spec_, E_, std::min(threads, E_));
  critic_ = std::make_unique<BatchRunner<float>>(critic_spec_, E_, std::min(threads, E_));
  const size_t rows = size_t(E_) * n_;
  actor_h_.assign(rows * H_, 0.0f);
  actor_c_.assign(rows * H_, 0.0f);
  critic_h_.assign(rows * H_, 0.0f);
  critic_c_.assign(rows * H_, 0.0f);
  logits_.assign(rows * A_, 0.0f);
  values_.assign(rows, 0.0f);
  term_states_.assign(rows * state_dim_, 0.0f);
  term_values_.assign(rows, 0.0f);
  actions_.assign(rows, 0);
  keys_.assign(E_, StepKey{});
  next_keys_.assign(E_, StepKey{});
  if (opts_.ppo.teacher == Teacher::kLearned) {
    const std::string& path = opts_.ppo.teacher_weights;
    const WeightsFile w = loadWeights(path);
    if (!w.config.privileged())
      throw std::invalid_argument("ppo.teacher_weights = '" + path +
                                  "': not a privileged actor (its actor_input is '" +
                                  toString(w.config.actor_input) + "'; a teacher reads the state)");
    teacher_cfg_ = w.config;
    // A teacher trained on small teams labels this run's robots when its layout allows it.
    if (teacher_cfg_.actorServesAnyTeamSize()) teacher_cfg_.num_agents = n_;
    if (teacher_cfg_.num_agents != n_ || teacher_cfg_.num_actions != A_)
      throw std::invalid_argument(
          "ppo.teacher_weights = '" + path + "': a model of " +
          std::to_string(w.config.num_agents) + " robots and " +
          std::to_string(w.config.num_actions) + " actions, this run has " + std::to_string(n_) +
          " and " + std::to_string(A_) +
          " (only a nocomm teacher with actor_input = own_state serves another team size)");
    const NetworkSpec ts = actorSpec(teacher_cfg_);
    teacher_ = std::make_unique<BatchRunner<float>>(ts, E_, std::min(threads, E_));
    if (ts.layout().size() != w.actor.size())
      throw std::invalid_argument("ppo.teacher_weights = '" + path +
                                  "': " + std::to_string(w.actor.size()) + " actor parameters, a " +
                                  std::to_string(n_) + "-robot teacher of its config has " +
                                  std::to_string(ts.layout().size()));
    teacher_params_.assign(w.actor.data(), w.actor.data() + w.actor.size());
    teacher_packed_.resize(teacher_params_.size());
    teacher_->network().makePacked(teacher_params_.data(), teacher_packed_.data());
    const size_t tmem = rows * size_t(teacher_cfg_.hidden);
    teacher_h_.assign(tmem, 0.0f);
    teacher_c_.assign(tmem, 0.0f);
    teacher_h2_.assign(tmem, 0.0f);
    teacher_c2_.assign(tmem, 0.0f);
    teacher_logits_.assign(rows * A_, 0.0f);
  }
}

template <class Self>
auto RolloutCollector::memoriesOf(Self& self) {
  std::vector<decltype(&self.actor_h_)> m = {&self.actor_h_, &self.actor_c_, &self.critic_h_,
                                             &self.critic_c_};
  if (self.teacher_) {
    m.push_back(&self.teacher_h_);
    m.push_back(&self.teacher_c_);
  }
  return m;
}

std::vector<std::vector<float>*> RolloutCollector::memories() {
  return memoriesOf(*this);
}

std::vector<const std::vector<float>*> RolloutCollector::memories() const {
  return memoriesOf(*this);
}

ForwardArgs<float> RolloutCollector::teacherArgs() {
  ForwardArgs<float> f = deployedActorArgs(teacher_cfg_);
  f.batch = E_;
  f.input =
      teacher_cfg_.actorInput(E_ * n_, task_->observations(), task_->states(), input_scratch_);
  f.mem_h = teacher_h_.data();
  f.mem_c = teacher_c_.data();
  f.keys = keys_.data();
  f.head = teacher_logits_.data();
  f.new_mem_h = teacher_h2_.data();
  f.new_mem_c = teacher_c2_.data();
  f.packed = teacher_packed_.data();
  f.packed_batch_invariant = true;
  return f;
}

RolloutCollector::~RolloutCollector() = default;

const sim::VecArena& RolloutCollector::vecArena() const {
  if (!task_ || !task_->vecArena())
    throw std::logic_error("RolloutCollector::vecArena: the task is not the path-finding arena");
  return *task_->vecArena();
}

void RolloutCollector::reset(double success_radius_m, uint64_t arena_seed, uint64_t key_seed,
                             int key_arena_offset) {
  radius_ = success_radius_m;
  key_seed_ = key_seed;
  key_offset_ = uint64_t(uint32_t(key_arena_offset)) << 32;
  task_ = makeTask(opts_, E_, arena_seed, radius_);
  std::fill(actor_h_.begin(), actor_h_.end(), 0.0f);
  std::fill(actor_c_.begin(), actor_c_.end(), 0.0f);
  std::fill(critic_h_.begin(), critic_h_.end(), 0.0f);
  std::fill(critic_c_.begin(), critic_c_.end(), 0.0f);
  std::fill(teacher_h_.begin(), teacher_h_.end(), 0.0f);
  std::fill(teacher_c_.begin(), teacher_c_.end(), 0.0f);
}

namespace {
constexpr uint32_t kCollectorMagic = 0x314C4F43;         // "COL1"
constexpr uint32_t kCollectorTeacherMagic = 0x324C4F43;  // "COL2": with the teacher's memory
}  // namespace

std::string RolloutCollector::saveState() const {
  if (!task_) throw std::logic_error("RolloutCollector::saveState before reset()");
  std::string out;
  auto put = [&out](const void* p, size_t n) { out.append(static_cast<const char*>(p), n); };
  const uint32_t head[4] = {teacher_ ? kCollectorTeacherMagic : kCollectorMagic, uint32_t(E_),
                            uint32_t(n_), uint32_t(H_)};
  put(head, sizeof(head));
  put(&radius_, sizeof(radius_));
  put(&key_seed_, sizeof(key_seed_));
  put(&key_offset_, sizeof(key_offset_));
  for (const auto* v : memories()) put(v->data(), v->size() * sizeof(float));
  out += task_->saveState();
  return out;
}

void RolloutCollector::restoreState(const std::string& bytes) {
  const auto mems = memories();
  size_t mem_bytes = 0;
  for (const auto* v : mems) mem_bytes += v->size() * sizeof(float);
  const size_t fixed = 4 * sizeof(uint32_t) + sizeof(double) + 2 * sizeof(uint64_t) + mem_bytes;
  if (bytes.size() <= fixed)
    throw std::invalid_argument("RolloutCollector::restoreState: " + std::to_string(bytes.size()) +
                                " bytes is too short for a collector of " + std::to_string(E_) +
                                " arenas");
  uint32_t head[4];
  std::memcpy(head, bytes.data(), sizeof(head));
  if (head[0] != (teacher_ ? kCollectorTeacherMagic : kCollectorMagic) || int(head[1]) != E_ ||
      int(head[2]) != n_ || int(head[3]) != H_)
    throw std::invalid_argument(
        "RolloutCollector::restoreState: the state is not one of this collector's shape (" +
        std::to_string(E_) + " arenas, " + std::to_string(n_) + " robots, H = " +
        std::to_string(H_) + (teacher_ ? ", a learned teacher" : ", no learned teacher") + ")");
  size_t at = sizeof(head);
  double radius;
  uint64_t key_seed, key_offset;
  std::memcpy(&radius, bytes.data() + at, sizeof(radius));
  at += sizeof(radius);
  std::memcpy(&key_seed, bytes.data() + at, sizeof(key_seed));
  at += sizeof(key_seed);
  std::memcpy(&key_offset, bytes.data() + at, sizeof(key_offset));
  at += sizeof(key_offset);
  // Arenas with the saved radius, then their saved state (validated before the memory is set).
  reset(radius, 0, key_seed, int(key_offset >> 32));
  task_->restoreState(bytes.substr(fixed));
  for (auto* v : mems) {
    std::memcpy(v->data(), bytes.data() + at, v->size() * sizeof(float));
    at += v->size() * sizeof(float);
  }
}

void RolloutCollector::valuesOf(const Parameters<float>& critic, const ValueNormalizer& vnorm,
                                const StepKey* keys, float* out) {
  ForwardArgs<float> f;
  f.batch = E_;
  f.input = term_states_.data();
  f.mem_h = critic_h_.data();
  f.mem_c = critic_c_.data();
  f.keys = keys;
  f.head = out;
  f.packed = critic_packed_.data();
  f.packed_batch_invariant = true;
  critic_->forward(critic.data(), f);
  if (opts_.ppo.value_normalization) vnorm.denormalize(out, size_t(E_) * n_);
}

StepKey RolloutCollector::keyOf(int e) const {
  return {key_seed_, task_->episodeId(e) + key_offset_, uint64_t(task_->stepCount(e))};
}

void RolloutCollector::fillStates(const float* src, float* dst, bool terminal) const {
  if (state_dim_ == raw_state_dim_) {
    std::memcpy(dst, src, sizeof(float) * size_t(E_) * n_ * raw_state_dim_);
    return;
  }
  const double T = task_->episodeLimit();
  for (int e = 0; e < E_; ++e) {
    const float remaining =
        terminal ? 0.0f : static_cast<float>(1.0 - double(task_->stepCount(e)) / T);
    for (int i = 0; i < n_; ++i) {
      const size_t r = size_t(e) * n_ + i;
      std::memcpy(dst + r * state_dim_, src + r * raw_state_dim_, sizeof(float) * raw_state_dim_);
      dst[r * state_dim_ + raw_state_dim_] = remaining;
    }
  }
}

bool RolloutCollector::collect(const Parameters<float>& actor, const Parameters<float>& critic,
                               const ValueNormalizer& vnorm, RolloutStorage* out, CollectInfo* info,
                               const std::function<bool()>& abort) {
  if (!task_) throw std::logic_error("RolloutCollector::collect before reset()");
  const RolloutShape& s = out->shape();
  if (s.arenas != E_ || s.agents != n_ || s.obs_dim != obs_dim_ || s.state_dim != state_dim_ ||
      s.actor_hidden != H_ || s.critic_hidden != H_)
    throw std::invalid_argument(
        "RolloutCollector::collect: storage of another shape (E=" + std::to_string(s.arenas) +
        ", n=" + std::to_string(s.agents) + "; this collector has E=" + std::to_string(E_) +
        ", n=" + std::to_string(n_) + ")");
  if (actor.size() != actor_spec_.layout().size() || critic.size() != critic_spec_.layout().size())
    throw std::invalid_argument("RolloutCollector::collect: actor/critic of another layout (" +
                                std::to_string(actor.size()) + "/" + std::to_string(critic.size()) +
                                " parameters, this model has " +
                                std::to_string(actor_spec_.layout().size()) + "/" +
                                std::to_string(critic_spec_.layout().size()) + ")");
  RolloutStorage& st = *out;
  actor_packed_.resize(actor.size());
  critic_packed_.resize(critic.size());
  actor_->network().makePacked(actor.data(), actor_packed_.data());
  critic_->network().makePacked(critic.data(), critic_packed_.data());
  const int T = s.steps;
  const size_t rows = size_t(E_) * n_;
  const size_t mem = rows * H_;
  const bool vn = opts_.ppo.value_normalization;
  const bool boot = opts_.ppo.bootstrap_timeouts;
  const float scale = static_cast<float>(opts_.ppo.reward_scale);
  *info = CollectInfo{};
  const double t0 = now();
  for (int t = 0; t < T; ++t) {
    if (abort && abort()) return false;
    for (int e = 0; e < E_; ++e) {
      keys_[e] = keyOf(e);
      next_keys_[e] = {keys_[e].seed, keys_[e].episode, keys_[e].step + 1};
    }
    std::copy(keys_.begin(), keys_.end(), st.keysAt(t));
    // The actor's input: the robots' observations or, for a privileged actor, their states.
    std::memcpy(st.obsAt(t),
                cfg_.actorInput(int(rows), task_->observations(), task_->states(), input_scratch_),
                sizeof(float) * rows * obs_dim_);
    fillStates(task_->states(), st.statesAt(t), false);
    // A task with masks: what each agent may do now, and who acts (the loss's weights).
    const uint8_t* avail = task_->availActions();
    if (avail) {
      std::memcpy(st.availAt(t), avail, rows * A_);
      std::memcpy(st.activeAt(t), task_->alive(), rows);
    }
    std::memcpy(st.actorHAt(t), actor_h_.data(), sizeof(float) * mem);
    std::memcpy(st.actorCAt(t), actor_c_.data(), sizeof(float) * mem);
    std::memcpy(st.criticHAt(t), critic_h_.data(), sizeof(float) * mem);
    std::memcpy(st.criticCAt(t), critic_c_.data(), sizeof(float) * mem);

    ForwardArgs<float> fa = trainingActorArgs(opts_, bit_drop_from_, bit_drop_prob_);
    fa.batch = E_;
    fa.input = st.obsAt(t);
    fa.mem_h = st.actorHAt(t);
    fa.mem_c = st.actorCAt(t);
    fa.keys = st.keysAt(t);
    fa.head = logits_.data();
    fa.new_mem_h = actor_h_.data();
    fa.new_mem_c = actor_c_.data();
    fa.packed = actor_packed_.data();
    fa.packed_batch_invariant = true;

    ForwardArgs<float> fc;
    fc.batch = E_;
    fc.input = st.statesAt(t);
    fc.mem_h = st.criticHAt(t);
    fc.mem_c = st.criticCAt(t);
    fc.keys = st.keysAt(t);
    fc.head = values_.data();
    fc.new_mem_h = critic_h_.data();
    fc.new_mem_c = critic_c_.data();
    fc.packed = critic_packed_.data();
    fc.packed_batch_invariant = true;

    // The teacher's labels for this state (ppo.teacher), recorded whatever teacher_coef is: the
    // agreement with the teacher is a metric. The scripted oracle (a 3-step look-ahead per
    // robot) only with ppo.teacher = oracle; `none` labels nothing (-1).
    ForwardArgs<float> ft;
    if (teacher_) ft = teacherArgs();
    const bool oracle = !teacher_ && opts_.ppo.teacher == Teacher::kOracle;
    int32_t* act = st.actionsAt(t);
    float* lp = st.logpAt(t);
    int32_t* teach = st.teacherActionsAt(t);
    // One hand-off per step: chunk c does the actor's, the critic's and the teacher's forward of
    // its arenas (the split each runner's forward() would use, so the values are the same),
    // then their actions, log-probabilities and labels. Every arena's result depends on that
    // arena alone (packed_batch_invariant), so the rollout does not depend on the thread count.
    const int chunks = actor_->threads();
    actor_->runChunks(chunks, [&](int c) {
      const int e0 = int(int64_t(E_) * c / chunks), e1 = int(int64_t(E_) * (c + 1) / chunks);
      actor_->forwardSlice(actor.data(), fa, e0, e1 - e0, c);
      critic_->forwardSlice(critic.data(), fc, e0, e1 - e0, c);
      if (teacher_) teacher_->forwardSlice(teacher_params_.data(), ft, e0, e1 - e0, c);
      for (int e = e0; e < e1; ++e) {
        for (int i = 0; i < n_; ++i) {
          const size_t r = size_t(e) * n_ + i;
          const float* z = logits_.data() + r * A_;
          const double u = actionUniform(keys_[e], i);
          const uint8_t* av = avail ? avail + r * A_ : nullptr;
          const int a = maskedSampleAction(z, av, A_, u);
          actions_[r] = a;
          act[r] = a;
          lp[r] = av ? maskedLogProb(z, av, A_, a) : logProb(z, A_, a);
          if (teacher_) teach[r] = argmaxAction(teacher_logits_.data() + r * A_, A_);
        }
        if (oracle && !task_->expertActions(e, teach + size_t(e) * n_))
          std::fill_n(teach + size_t(e) * n_, n_, -1);
      }
    });
    if (vn) vnorm.denormalize(values_.data(), rows);
    std::memcpy(st.valuesAt(t), values_.data(), sizeof(float) * rows);
    if (teacher_) {
      teacher_h_.swap(teacher_h2_);
      teacher_c_.swap(teacher_c2_);
    } else if (!oracle) {
      std::fill_n(teach, rows, -1);
    }

    const double ta = now();
    task_->step(actions_.data());
    info->arena_seconds += now() - ta;

    const float* rw = task_->rewards();
    float* rs = st.rewardsAt(t);
    for (size_t r = 0; r < rows; ++r) rs[r] = rw[r] * scale;
    std::memcpy(st.donesAt(t), task_->dones(), E_);
    std::memcpy(st.timeoutsAt(t), task_->timeouts(), E_);
    std::fill_n(st.terminalValuesAt(t), rows, 0.0f);  // read only at time-outs
    bool any_timeout = false;
    for (int e = 0; e < E_; ++e) any_timeout |= task_->timeouts()[e] != 0;
    if (boot && any_timeout) {
      // V of the state the time limit cut off, with the critic memory it would have had.
      fillStates(task_->terminalStates(), term_states_.data(), true);
      valuesOf(critic, vnorm, next_keys_.data(), term_values_.data());
      float* tv = st.terminalValuesAt(t);
      for (int e = 0; e < E_; ++e)
        if (task_->timeouts()[e])
          for (int i = 0; i < n_; ++i) tv[size_t(e) * n_ + i] = term_values_[size_t(e) * n_ + i];
    }
    for (int e = 0; e < E_; ++e) {
      if (!task_->dones()[e]) continue;
      const size_t off = size_t(e) * n_ * H_;
      std::fill_n(actor_h_.begin() + off, size_t(n_) * H_, 0.0f);
      std::fill_n(actor_c_.begin() + off, size_t(n_) * H_, 0.0f);
      std::fill_n(critic_h_.begin() + off, size_t(n_) * H_, 0.0f);
      std::fill_n(critic_c_.begin() + off, size_t(n_) * H_, 0.0f);
      if (teacher_) {
        const size_t toff = size_t(e) * n_ * teacher_cfg_.hidden;
        std::fill_n(teacher_h_.begin() + toff, size_t(n_) * teacher_cfg_.hidden, 0.0f);
        std::fill_n(teacher_c_.begin() + toff, size_t(n_) * teacher_cfg_.hidden, 0.0f);
      }
    }
    for (const auto& rec : task_->finished()) info->finished.push_back({rec.length, rec.success});
    for (int e = 0; e < E_; ++e)
      for (int i = 0; i < n_; ++i) info->sq_dist_sum += task_->squaredGoalDistance(e, i);
    info->steps = t + 1;
  }

  // V(s_T) for the last step's successors.
  for (int e = 0; e < E_; ++e) keys_[e] = keyOf(e);
  fillStates(task_->states(), term_states_.data(), false);
  valuesOf(critic, vnorm, keys_.data(), st.last_values.data());
  info->seconds = now() - t0;
  return true;
}

}  // namespace fcmnet::train
