#include "fcmnet/train/trainer.h"

#include "fcmnet/train/task.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <ostream>
#include <sstream>
#include <stdexcept>

#include "fcmnet/core/random.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/train/ppo_update.h"

namespace fcmnet::train {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

uint64_t evalSeed(const TrainOptions& o) {
  return counterHash(uint64_t(o.run.seed), 0xE7A1ULL);
}

TrainOptions validated(const TrainOptions& o) {
  validate(o);
  return o;
}

PlotOptions plotOptionsOf(const ModelConfig& cfg, const std::string& run_dir) {
  PlotOptions p;
  p.oracle_length = oracleEpisodeLength(cfg.num_agents);
  p.title = "fcmnet " + toString(cfg.variant) + (cfg.randomOrder() ? " (random order)" : "") +
            ", n = " + std::to_string(cfg.num_agents) + ", " + run_dir;
  return p;
}

}  // namespace

Trainer::Trainer(const TrainOptions& opts, const std::string& run_dir, bool resume,
                 std::ostream* log)
    : opts_(validated(opts)),
      cfg_(modelConfigFrom(opts_)),
      // With train_order = random, training sees permuted chains (same layout); evaluate() and
      // the weights keep cfg_.order.
      actor_spec_(trainingActorSpec(opts_)),
      critic_spec_(trainingCriticSpec(opts_)),
      state_(opts_, actor_spec_, critic_spec_) {
  const int E = opts_.ppo.num_arenas, T = opts_.ppo.rollout_steps, threads = opts_.run.threads;
  const int max_batch = (E * T + opts_.ppo.minibatches - 1) / opts_.ppo.minibatches;
  source_ = arenaExperience(opts_, E, threads);
  learner_ = std::make_unique<PpoLearner>(opts_, actor_spec_, critic_spec_, max_batch, threads);
  storage_ = RolloutStorage(rolloutShapeFor(opts_, E));

  dir_ = std::make_unique<RunDirectory>(run_dir, opts_.run.keep_checkpoints, log);
  if (!resume && dir_->hasCheckpoints())
    throw std::runtime_error("run directory '" + run_dir +
                             "' already holds checkpoints: pass --resume to continue that run, "
                             "or choose a new directory");
  std::string source_state;
  if (resume) {
    auto loaded = dir_->loadLatest(log);
    if (!loaded)
      throw CheckpointError("--resume: no loadable checkpoint in '" + run_dir + "/checkpoints'");
    source_state = restoreState(loaded->ckpt, opts_, state_);
    if (log) *log << "resumed from " << loaded->path << " (update " << state_.update << ")\n";
  }
  dir_->writeOptions(opts_);
  log_ =
      std::make_unique<RunLog>(run_dir, resume, state_.update, plotOptionsOf(cfg_, run_dir), log);
  const uint64_t seed = uint64_t(opts_.run.seed);
  source_->restart(state_.curriculum.radius(),
                   state_.update == 0 ? seed : counterHash(seed, 0xA7E4A, uint64_t(state_.update)));
  // The arenas and the acting memory where the checkpoint left them: the resumed run continues
  // exactly as the uninterrupted one. (Checkpoints without them restart the arenas fresh.)
  if (!source_state.empty()) source_->restoreState(source_state);
  start_time_ = now();
}

Trainer::~Trainer() = default;

double Trainer::elapsed() const {
  return state_.wall_offset_s + (now() - start_time_);
}

std::string Trainer::initFrom(const WeightsFile& w) {
  if (state_.update != 0 || state_.env_steps != 0)
    throw std::logic_error(
        "Trainer::initFrom: only before the first update (this run is at update " +
        std::to_string(state_.update) + ")");
  auto shape = [](const std::vector<int>& v) {
    std::string s = "[";
    for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
    return s + "]";
  };
  // A tensor of the file whose name the run has with another shape: another model, refused.
  auto copy = [&](const Parameters<float>& from, Parameters<float>& to, int* copied,
                  std::vector<std::string>* kept) {
    for (const TensorInfo& f : from.tensors()) {
      const TensorInfo* t = to.layout().tryFind(f.name);
      if (t && t->shape != f.shape)
        throw std::invalid_argument("--init-weights: tensor '" + f.name + "' is " + shape(f.shape) +
                                    " in the file and " + shape(t->shape) + " in this run (" +
                                    w.config.describe() + " vs " + cfg_.describe() + ")");
    }
    for (const TensorInfo& t : to.tensors()) {
      const TensorInfo* f = from.layout().tryFind(t.name);
      if (!f) {
        kept->push_back(t.name);
        continue;
      }
      std::copy_n(from.data() + f->offset, t.size, to.data() + t.offset);
      ++*copied;
    }
  };
  int actor_copied = 0, critic_copied = 0;
  std::vector<std::string> actor_kept, critic_kept;
  copy(w.actor, state_.actor.params, &actor_copied, &actor_kept);
  if (actor_copied == 0)
    throw std::invalid_argument("--init-weights: no actor tensor of the file is in this run (" +
                                w.config.describe() + " vs " + cfg_.describe() + ")");
  if (w.has_critic) copy(w.critic, state_.critic.params, &critic_copied, &critic_kept);
  auto list = [](const std::vector<std::string>& v) {
    std::string s;
    for (size_t i = 0; i < v.size() && i < 4; ++i) s += (i ? ", " : "") + v[i];
    if (v.size() > 4) s += ", ... (" + std::to_string(v.size()) + ")";
    return s.empty() ? std::string("none") : s;
  };
  return "init from weights: actor " + std::to_string(actor_copied) + "/" +
         std::to_string(state_.actor.params.tensors().size()) +
         " tensors copied (kept fresh: " + list(actor_kept) + "); critic " +
         (w.has_critic ? std::to_string(critic_copied) + "/" +
                             std::to_string(state_.critic.params.tensors().size()) +
                             " copied (kept fresh: " + list(critic_kept) + ")"
                       : std::string("not in the file (fresh)"));
}

TrainOptions Trainer::resumeOptions(const std::string& run_dir,
                                    const std::vector<std::string>& overrides) {
  if (!std::filesystem::is_directory(run_dir + "/checkpoints"))
    throw CheckpointError("--resume: '" + run_dir + "' has no checkpoints directory");
  CheckpointDir dir(run_dir + "/checkpoints", 1000000);
  auto loaded = dir.loadLatest();
  if (!loaded)
    throw CheckpointError("--resume: no loadable checkpoint in '" + run_dir + "/checkpoints'");
  return parseTrainOptions(loaded->ckpt.get("options.yaml"), loaded->path + ":options.yaml",
                           overrides);
}

EvalResult Trainer::evaluate(int episodes) {
  if (opts_.task != TaskKind::kPathfinding) {  // one copy of the task per episode
    if (episodes <= 0) return EvalResult{};
    auto task = makeTask(opts_, episodes, evalSeed(opts_), opts_.arena.success_radius_m);
    return evaluateGreedyOn(cfg_, state_.actor.params, *task, evalSeed(opts_), opts_.run.threads);
  }
  const auto arena = arenaOptionsFrom(opts_, opts_.arena.success_radius_m);
  if (const int keep = opts_.ppo.bit_dropout_keep; keep > 0) {
    // bit dropout: evaluate the model it trains towards, the first `keep` bits alone
    ModelConfig c = cfg_;
    c.bits = keep;
    return evaluateGreedy(c, keepMessageBits(cfg_, state_.actor.params, keep), arena, episodes,
                          evalSeed(opts_), opts_.run.threads);
  }
  return evaluateGreedy(cfg_, state_.actor.params, arena, episodes, evalSeed(opts_),
                        opts_.run.threads);
}

double Trainer::bitDropProb() const {
  if (opts_.ppo.bit_dropout_keep <= 0) return 0.0;
  const int64_t s = opts_.ppo.bit_dropout_steps;
  return s <= 0 ? 1.0 : std::min(1.0, double(state_.env_steps) / double(s));
}

bool Trainer::step() {
  if (state_.env_steps >= opts_.run.total_steps) return false;
  const double t0 = now();
  source_->setBitDrop(opts_.ppo.bit_dropout_keep, bitDropProb());
  CollectInfo info;
  source_->collect(state_.actor.params, state_.critic.params, state_.vnorm, &storage_, &info);
  return update(info, t0, now() - t0);
}

bool Trainer::stepWith(const RolloutStorage& experience, const CollectInfo& info) {
  const RolloutShape& a = experience.shape();
  const RolloutShape& b = storage_.shape();
  if (a.steps != b.steps || a.arenas != b.arenas || a.agents != b.agents ||
      a.obs_dim != b.obs_dim || a.state_dim != b.state_dim || a.actor_hidden != b.actor_hidden ||
      a.critic_hidden != b.critic_hidden)
    throw std::invalid_argument(
        "Trainer::stepWith: experience of shape T=" + std::to_string(a.steps) +
        ", E=" + std::to_string(a.arenas) + ", n=" + std::to_string(a.agents) +
        "; this run's updates are T=" + std::to_string(b.steps) +
        ", E=" + std::to_string(b.arenas) + ", n=" + std::to_string(b.agents));
  if (opts_.ppo.bit_dropout_keep > 0)
    throw std::invalid_argument(
        "Trainer::stepWith: ppo.bit_dropout_keep = " + std::to_string(opts_.ppo.bit_dropout_keep) +
        " is not supported with rollout workers (they act without bit dropout); train with the "
        "in-process arenas or set it to 0");
  if (state_.env_steps >= opts_.run.total_steps) return false;
  const double t0 = now();
  storage_ = experience;  // member-wise: the buffers keep their capacity
  return update(info, t0 - info.seconds, info.seconds);
}

bool Trainer::update(const CollectInfo& info, double t0, double collect_seconds) {
  UpdateStats st;
  st.eval_episode_length = kNaN;
  st.eval_success_rate = kNaN;
  st.arena_seconds = info.arena_seconds;
  st.mean_sq_dist = info.sq_dist_sum / (double(storage_.numSamples()) * cfg_.num_agents);
  recordEpisodes(info);

  const double t1 = now();
  const UpdateSchedule sched = updateSchedule(opts_, state_.env_steps, bitDropProb());
  sched.writeTo(st);
  learner_->learn(storage_, sched, state_.rng, state_.vnorm, state_.actor, state_.critic,
                  state_.goal_probe, st);
  st.learn_seconds = now() - t1;
  st.collect_seconds = collect_seconds;
  ++state_.update;
  state_.env_steps += storage_.numSamples();
  if (!state_.guard.record(st.skipped_minibatches == 0))
    log_->warn("update " + std::to_string(state_.update) + ": " + state_.guard.describe());

  evaluateWhenDue(st);
  shrinkRadiusWhenDue();
  completeStats(st, t0);
  last_ = st;
  log_->record(st, opts_.run.total_steps,
               state_.last_eval_steps < 0 ? kNaN : state_.last_eval_length);
  saveWhenDue();
  if (on_update) on_update(st);
  if (state_.guard.shouldStop())
    throw std::runtime_error("training stopped: " + state_.guard.describe() +
                             " (see run.max_nonfinite_updates)");
  return state_.env_steps < opts_.run.total_steps;
}

void Trainer::recordEpisodes(const CollectInfo& info) {
  for (const auto& rec : info.finished) {
    state_.recent.record(rec.length, rec.success);
    state_.curriculum.record(rec.success);
  }
}

void Trainer::evaluateWhenDue(UpdateStats& st) {
  const int64_t last = state_.last_eval_steps;
  if (opts_.run.eval_episodes <= 0 ||
      (last >= 0 && state_.env_steps - last < opts_.run.eval_interval_steps))
    return;
  const double te = now();
  const EvalResult ev = evaluate(opts_.run.eval_episodes);
  st.eval_seconds = now() - te;
  st.eval_episode_length = ev.mean_length;
  st.eval_success_rate = ev.success_rate;
  state_.last_eval_steps = state_.env_steps;
  state_.last_eval_length = ev.mean_length;
}

void Trainer::shrinkRadiusWhenDue() {
  if (!state_.curriculum.maybeShrink()) return;
  std::ostringstream line;
  line << "curriculum: success radius now " << state_.curriculum.radius() << " m";
  log_->note(line.str());
  source_->restart(state_.curriculum.radius(),
                   counterHash(uint64_t(opts_.run.seed), 0xC0441, uint64_t(state_.update)));
}

void Trainer::completeStats(UpdateStats& st, double t0) const {
  st.update = state_.update;
  st.env_steps = state_.env_steps;
  st.episodes = state_.recent.total();
  st.success_radius_m = state_.curriculum.radius();
  st.train_episode_length = state_.recent.meanLength();
  st.train_success_rate = state_.recent.successRate();
  st.update_seconds = now() - t0;
  st.steps_per_s = double(storage_.numSamples()) / std::max(st.update_seconds, 1e-9);
  st.wall_time_s = elapsed();
}

void Trainer::saveWhenDue() {
  const int64_t u = state_.update;
  if (u % opts_.run.checkpoint_every_updates == 0) saveCheckpoint();
  const int snap = opts_.run.snapshot_every_updates;
  if (snap > 0 && u % snap == 0) saveSnapshot();
  if (u % opts_.run.plot_every_updates == 0) log_->plot();
}

void Trainer::run() {
  const int64_t at = opts_.run.stop_at_update;
  auto stopHere = [&] { return at > 0 && state_.update >= at; };
  while (!stop_ && !stopHere() && step()) {
  }
  if (stopHere() && state_.env_steps < opts_.run.total_steps)
    log_->note("stopped at update " + std::to_string(state_.update) +
               " (run.stop_at_update); --resume with run.stop_at_update=0 continues");
  finish();
}

void Trainer::finish() {
  saveCheckpoint();
  log_->plot();
}

std::string Trainer::saveCheckpoint() {
  const std::string path = dir_->saveCheckpoint(
      checkpointOf(opts_, state_, elapsed(), source_->saveState()), state_.update);
  if (critic_spec_.in_dim == cfg_.stateDim() && critic_spec_.variant == cfg_.variant) {
    dir_->writeWeights(cfg_, state_.actor.params, &state_.critic.params);
  } else {
    // The weight-file format has no critic with a time input or of another variant: an
    // actor-only file (robots run the actor alone; the checkpoint above keeps the critic for
    // --resume).
    dir_->writeWeights(cfg_, state_.actor.params, nullptr);
  }
  return path;
}

std::string Trainer::saveSnapshot() {
  return dir_->writeSnapshot(cfg_, state_.actor.params, state_.update);
}

}  // namespace fcmnet::train
