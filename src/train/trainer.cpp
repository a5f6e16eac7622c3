#include "fcmnet/train/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <limits>
#include <stdexcept>

#include "fcmnet/core/init.h"
#include "fcmnet/core/io.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/core/random.h"
#include "fcmnet/core/step_key.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/sim/vec_arena.h"
#include "fcmnet/train/ppo_loss.h"

namespace fcmnet::train {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr size_t kRecentEpisodes = 100;

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

std::string floatsToBytes(const float* p, size_t n) {
  return std::string(reinterpret_cast<const char*>(p), n * sizeof(float));
}

void bytesToFloats(const std::string& b, float* p, size_t n, const std::string& what) {
  if (b.size() != n * sizeof(float))
    throw CheckpointError("checkpoint blob '" + what + "' holds " + std::to_string(b.size() / 4) +
                          " floats, this model has " + std::to_string(n));
  std::memcpy(p, b.data(), b.size());
}

uint64_t evalSeed(const TrainOptions& o) {
  return counterHash(uint64_t(o.run.seed), 0xE7A1ULL);
}

}  // namespace

ModelConfig modelConfigFrom(const TrainOptions& o) {
  ModelConfig c;
  c.variant = o.model.variant;
  c.num_agents = o.model.num_agents;
  c.hidden = o.model.hidden;
  c.actor_embed = o.model.actor_embed;
  c.critic_embed = o.model.critic_embed;
  c.num_actions = sim::kNumActions;
  c.order = o.model.order;
  c.loss_prob = o.model.loss_prob;
  c.bits = o.model.bits;
  c.commnet_rounds = o.model.commnet_rounds;
  c.binarizer = o.model.binarizer;
  c.input_fourier = o.model.input_fourier;
  c.actor_input = o.model.actor_input;
  c.validate();
  return c;
}

sim::ArenaOptions arenaOptionsFrom(const TrainOptions& o, double success_radius_m) {
  sim::ArenaOptions a;
  a.num_agents = o.model.num_agents;
  a.preset = o.arena.preset;
  a.max_steps = o.arena.max_steps;
  a.success_radius_m = success_radius_m;
  a.validate();
  return a;
}

EvalResult evaluateGreedy(const ModelConfig& config, const Parameters<float>& actor,
                          const sim::ArenaOptions& arena, int episodes, uint64_t seed,
                          int threads) {
  EvalResult res;
  if (episodes <= 0) return res;
  const NetworkSpec spec = actorSpec(config);
  if (actor.size() != spec.layout().size())
    throw std::invalid_argument("evaluateGreedy: actor has " + std::to_string(actor.size()) +
                                " parameters, the config's layout " +
                                std::to_string(spec.layout().size()));
  const int n = config.num_agents, H = config.hidden, A = config.num_actions;
  sim::VecArena vec(arena, episodes, seed, 1);
  BatchRunner<float> net(spec, episodes, std::max(1, std::min(threads, episodes)));
  const size_t rows = size_t(episodes) * n;
  std::vector<float> h(rows * H, 0.0f), c(rows * H, 0.0f), h2(rows * H), c2(rows * H),
      logits(rows * A);
  std::vector<int> actions(rows, 0);
  std::vector<float> input_scratch;
  std::vector<StepKey> keys(episodes);
  std::vector<uint8_t> finished(episodes, 0);
  res.lengths.assign(episodes, 0);
  res.success.assign(episodes, false);
  res.returns.assign(episodes, 0.0);
  res.arrivals.assign(size_t(episodes) * n, -1);
  // The last step at which each robot was outside its success radius (-1: never), tracked for the
  // first episode of every arena: a robot's arrival is the step after it.
  std::vector<int> last_out(size_t(episodes) * n, -1);
  auto markOutside = [&](int e) {
    for (int i = 0; i < n; ++i)
      if (!vec.arena(e).atGoal(i)) last_out[size_t(e) * n + i] = vec.stepCount(e);
  };
  for (int e = 0; e < episodes; ++e) markOutside(e);
  int left = episodes;
  for (int64_t guard = 0; left > 0 && guard <= int64_t(arena.max_steps) + 1; ++guard) {
    for (int e = 0; e < episodes; ++e)
      keys[e] = {seed, vec.episodeId(e), uint64_t(vec.stepCount(e))};
    ForwardArgs<float> fa = deployedActorArgs(config);
    fa.batch = episodes;
    fa.input = config.actorInput(int(rows), vec.observations(), vec.states(), input_scratch);
    fa.mem_h = h.data();
    fa.mem_c = c.data();
    fa.keys = keys.data();
    fa.head = logits.data();
    fa.new_mem_h = h2.data();
    fa.new_mem_c = c2.data();
    net.forward(actor.data(), fa);
    for (size_t r = 0; r < rows; ++r) actions[r] = argmaxAction(logits.data() + r * A, A);
    vec.step(actions.data());
    h.swap(h2);
    c.swap(c2);
    const uint8_t* done = vec.dones();
    for (int e = 0; e < episodes; ++e)
      if (done[e]) {
        std::fill_n(h.begin() + size_t(e) * n * H, size_t(n) * H, 0.0f);
        std::fill_n(c.begin() + size_t(e) * n * H, size_t(n) * H, 0.0f);
      }
    for (const auto& rec : vec.finished()) {
      if (finished[rec.arena]) continue;
      finished[rec.arena] = 1;
      --left;
      res.lengths[rec.arena] = rec.length;
      res.success[rec.arena] = rec.success;
      res.returns[rec.arena] = rec.mean_return;
      if (rec.success)
        for (int i = 0; i < n; ++i) {
          const size_t k = size_t(rec.arena) * n + i;
          res.arrivals[k] = last_out[k] + 1;
        }
    }
    for (int e = 0; e < episodes; ++e)
      if (!finished[e] && !done[e]) markOutside(e);
  }
  double len = 0, succ = 0, ret = 0;
  for (int e = 0; e < episodes; ++e) {
    len += res.lengths[e];
    succ += res.success[e] ? 1.0 : 0.0;
    ret += res.returns[e];
  }
  res.mean_length = len / episodes;
  res.success_rate = succ / episodes;
  res.mean_return = ret / episodes;
  return res;
}

namespace {

/// One metrics.csv column: its name is the UpdateStats member it reads (FCMNET_METRIC), so the
/// header and the values come from this one list.
struct MetricColumn {
  const char* name;
  double (*value)(const UpdateStats&);
};
#define FCMNET_METRIC(member)                                      \
  MetricColumn {                                                   \
#member, [](const UpdateStats& s) { return double(s.member); } \
  }

const std::vector<MetricColumn>& metricColumnTable() {
  static const std::vector<MetricColumn> table = {
      FCMNET_METRIC(update),
      FCMNET_METRIC(env_steps),
      FCMNET_METRIC(wall_time_s),
      FCMNET_METRIC(steps_per_s),
      FCMNET_METRIC(train_episode_length),
      FCMNET_METRIC(train_success_rate),
      FCMNET_METRIC(episodes),
      FCMNET_METRIC(eval_episode_length),
      FCMNET_METRIC(eval_success_rate),
      FCMNET_METRIC(mean_sq_dist),
      FCMNET_METRIC(policy_loss),
      FCMNET_METRIC(value_loss),
      FCMNET_METRIC(entropy),
      FCMNET_METRIC(approx_kl),
      FCMNET_METRIC(clip_fraction),
      FCMNET_METRIC(actor_grad_norm),
      FCMNET_METRIC(critic_grad_norm),
      FCMNET_METRIC(first_ratio_deviation),
      FCMNET_METRIC(actor_lr),
      FCMNET_METRIC(critic_lr),
      FCMNET_METRIC(entropy_coef),
      FCMNET_METRIC(success_radius_m),
      FCMNET_METRIC(skipped_minibatches),
      FCMNET_METRIC(update_seconds),
      FCMNET_METRIC(collect_seconds),
      FCMNET_METRIC(learn_seconds),
      FCMNET_METRIC(eval_seconds),
      FCMNET_METRIC(arena_seconds),
      FCMNET_METRIC(teacher_coef),
      FCMNET_METRIC(teacher_loss),
      FCMNET_METRIC(teacher_agreement),
      FCMNET_METRIC(codec_mse),
      FCMNET_METRIC(bit_drop_prob),
      FCMNET_METRIC(goal_rmse_m),
      FCMNET_METRIC(goal_rmse_worst_m),
      FCMNET_METRIC(bit_noise_coef),
      FCMNET_METRIC(bit_noise),
  };
  return table;
}
#undef FCMNET_METRIC

}  // namespace

std::vector<std::string> metricsColumns() {
  std::vector<std::string> names;
  for (const MetricColumn& c : metricColumnTable()) names.push_back(c.name);
  return names;
}

std::vector<double> metricsRow(const UpdateStats& s) {
  std::vector<double> row;
  for (const MetricColumn& c : metricColumnTable()) row.push_back(c.value(s));
  return row;
}

// -------------------------------------------------------------------------------------------------

Trainer::Trainer(const TrainOptions& opts, const std::string& run_dir, bool resume,
                 std::ostream* log)
    : opts_(opts),
      run_dir_(run_dir),
      log_(log),
      rng_(counterHash(uint64_t(opts.run.seed), 0x5A0FFULL)),
      vnorm_(opts.ppo.value_norm_beta),
      guard_(opts.run.max_nonfinite_updates) {
  validate(opts_);
  cfg_ = modelConfigFrom(opts_);
  // With train_order = random, training sees permuted chains (same layout); evaluate() and the
  // weights keep cfg_.order.
  actor_spec_ = trainingActorSpec(opts_);
  critic_spec_ = trainingCriticSpec(opts_);
  n_ = cfg_.num_agents;
  E_ = opts_.ppo.num_arenas;
  T_ = opts_.ppo.rollout_steps;
  A_ = cfg_.num_actions;
  H_ = cfg_.hidden;
  obs_dim_ = cfg_.actorInDim();
  raw_state_dim_ = cfg_.stateDim();
  state_dim_ = critic_spec_.in_dim;
  const int samples = E_ * T_;
  mb_max_ = (samples + opts_.ppo.minibatches - 1) / opts_.ppo.minibatches;

  actor_ = Parameters<float>(actor_spec_.layout());
  critic_ = Parameters<float>(critic_spec_.layout());
  initParameters(actor_spec_, actor_, counterHash(uint64_t(opts_.run.seed), 0xAC7ULL));
  initParameters(critic_spec_, critic_, counterHash(uint64_t(opts_.run.seed), 0xC217ULL));
  actor_grad_.assign(actor_.size(), 0.0f);
  critic_grad_.assign(critic_.size(), 0.0f);
  AdamOptions ao{opts_.ppo.adam_beta1, opts_.ppo.adam_beta2, opts_.ppo.adam_eps};
  adam_actor_ = Adam(actor_.size(), ao);
  adam_critic_ = Adam(critic_.size(), ao);
  const int th = opts_.run.threads;
  collector_ = std::make_unique<RolloutCollector>(opts_, E_, th);
  train_actor_ = std::make_unique<BatchRunner<float>>(actor_spec_, mb_max_, std::min(th, mb_max_));
  train_critic_ =
      std::make_unique<BatchRunner<float>>(critic_spec_, mb_max_, std::min(th, mb_max_));
  pfor_ = train_actor_->chunkRunner();

  storage_ = RolloutStorage(rolloutShapeFor(opts_, E_));

  const size_t mrows = size_t(mb_max_) * n_;
  t_logits_.assign(mrows * A_, 0.0f);
  t_dlogits_.assign(mrows * A_, 0.0f);
  t_values_.assign(mrows, 0.0f);
  t_dvalues_.assign(mrows, 0.0f);
  t_adv_.assign(mrows, 0.0f);
  t_ret_.assign(mrows, 0.0f);
  t_old_.assign(mrows, 0.0f);
  t_newlogp_.assign(mrows, 0.0f);
  const int F = actor_spec_.headIn();
  goal_probe_.assign(size_t(2) * F + 2, 0.0f);  // zeros: no random draw, and no gradient at first
  goal_probe_grad_.assign(goal_probe_.size(), 0.0f);
  adam_goal_probe_ = Adam(goal_probe_.size(), ao);
  t_feat_.assign(mrows * F, 0.0f);
  t_dfeat_.assign(mrows * F, 0.0f);

  radius_ =
      opts_.curriculum.enabled ? opts_.curriculum.start_radius_m : opts_.arena.success_radius_m;

  std::filesystem::create_directories(run_dir_);
  // A run killed while writing leaves writeFileAtomic's `<name>.tmp.<pid>` (options.yaml, weights,
  // metrics, checkpoints, snapshots): removed before anything else looks at the directory, so
  // that a stale checkpoint temporary is not taken for an earlier run's checkpoint.
  std::vector<std::string> removed;
  for (const char* sub : {"", "/snapshots"})
    for (const std::string& f : removeStaleTemporaries(run_dir_ + sub))
      removed.push_back(run_dir_ + sub + "/" + f);
  ckpt_dir_ =
      std::make_unique<CheckpointDir>(run_dir_ + "/checkpoints", opts_.run.keep_checkpoints);
  for (const std::string& f : ckpt_dir_->removedTemporaries())
    removed.push_back(ckpt_dir_->dir() + "/" + f);
  if (log_)
    for (const std::string& f : removed)
      *log_ << "warning: removed " << f << ", a temporary file left by a killed writer\n";
  if (!resume && !std::filesystem::is_empty(ckpt_dir_->dir()))
    throw std::runtime_error("run directory '" + run_dir_ +
                             "' already holds checkpoints: pass --resume to continue that run, "
                             "or choose a new directory");
  if (resume) {
    std::vector<std::string> warnings;
    auto loaded = ckpt_dir_->loadLatest(&warnings);
    for (const auto& w : warnings)
      if (log_) *log_ << "warning: " << w << "\n";
    if (!loaded)
      throw CheckpointError("--resume: no loadable checkpoint in '" + run_dir_ + "/checkpoints'");
    restore(loaded->ckpt);
    if (log_) *log_ << "resumed from " << loaded->path << " (update " << update_ << ")\n";
  }
  writeFileAtomic(run_dir_ + "/options.yaml", toYaml(opts_));
  csv_ = std::make_unique<MetricsCsv>(run_dir_ + "/metrics.csv", metricsColumns(), resume, "update",
                                      double(update_));
  buildArenas(update_ == 0 ? uint64_t(opts_.run.seed)
                           : counterHash(uint64_t(opts_.run.seed), 0xA7E4A, uint64_t(update_)));
  if (!resume_collector_state_.empty()) {
    // The arenas and the acting memory where the checkpoint left them: the resumed run continues
    // exactly as the uninterrupted one. (Checkpoints without it restart the arenas fresh.)
    collector_->restoreState(resume_collector_state_);
    resume_collector_state_.clear();
  }
  start_time_ = now();
}

Trainer::~Trainer() = default;

PlotOptions Trainer::plotOptions() const {
  PlotOptions p;
  p.oracle_length = oracleEpisodeLength(n_);
  p.title = "fcmnet " + toString(cfg_.variant) + (cfg_.randomOrder() ? " (random order)" : "") +
            ", n = " + std::to_string(n_) + ", " + run_dir_;
  return p;
}

double Trainer::elapsed() const {
  return wall_offset_ + (now() - start_time_);
}

void Trainer::buildArenas(uint64_t seed) {
  collector_->reset(radius_, seed, uint64_t(opts_.run.seed));
}

std::string Trainer::initFrom(const WeightsFile& w) {
  if (update_ != 0 || env_steps_ != 0)
    throw std::logic_error(
        "Trainer::initFrom: only before the first update (this run is at update " +
        std::to_string(update_) + ")");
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
  copy(w.actor, actor_, &actor_copied, &actor_kept);
  if (actor_copied == 0)
    throw std::invalid_argument("--init-weights: no actor tensor of the file is in this run (" +
                                w.config.describe() + " vs " + cfg_.describe() + ")");
  if (w.has_critic) copy(w.critic, critic_, &critic_copied, &critic_kept);
  auto list = [](const std::vector<std::string>& v) {
    std::string s;
    for (size_t i = 0; i < v.size() && i < 4; ++i) s += (i ? ", " : "") + v[i];
    if (v.size() > 4) s += ", ... (" + std::to_string(v.size()) + ")";
    return s.empty() ? std::string("none") : s;
  };
  return "init from weights: actor " + std::to_string(actor_copied) + "/" +
         std::to_string(actor_.tensors().size()) +
         " tensors copied (kept fresh: " + list(actor_kept) + "); critic " +
         (w.has_critic
              ? std::to_string(critic_copied) + "/" + std::to_string(critic_.tensors().size()) +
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

void Trainer::maybeCurriculum() {
  if (!opts_.curriculum.enabled) return;
  const double final_r = opts_.arena.success_radius_m;
  if (radius_ <= final_r) return;
  if (int(curriculum_window_.size()) < opts_.curriculum.window_episodes) return;
  int succ = 0;
  for (bool s : curriculum_window_) succ += s ? 1 : 0;
  if (double(succ) / curriculum_window_.size() < opts_.curriculum.success_threshold) return;
  radius_ = std::max(final_r, radius_ * opts_.curriculum.shrink_factor);
  curriculum_window_.clear();
  if (log_) *log_ << "curriculum: success radius now " << radius_ << " m\n";
  buildArenas(counterHash(uint64_t(opts_.run.seed), 0xC0441, uint64_t(update_)));
}

EvalResult Trainer::evaluate(int episodes) {
  const auto arena = arenaOptionsFrom(opts_, opts_.arena.success_radius_m);
  if (const int keep = opts_.ppo.bit_dropout_keep; keep > 0) {
    // bit dropout: evaluate the model it trains towards, the first `keep` bits alone
    ModelConfig c = cfg_;
    c.bits = keep;
    return evaluateGreedy(c, keepMessageBits(cfg_, actor_, keep), arena, episodes, evalSeed(opts_),
                          opts_.run.threads);
  }
  return evaluateGreedy(cfg_, actor_, arena, episodes, evalSeed(opts_), opts_.run.threads);
}

double Trainer::bitDropProb() const {
  if (opts_.ppo.bit_dropout_keep <= 0) return 0.0;
  const int64_t s = opts_.ppo.bit_dropout_steps;
  return s <= 0 ? 1.0 : std::min(1.0, double(env_steps_) / double(s));
}

bool Trainer::step() {
  if (env_steps_ >= opts_.run.total_steps) return false;
  const double t0 = now();
  collector_->setBitDrop(opts_.ppo.bit_dropout_keep, bitDropProb());
  CollectInfo info;
  collector_->collect(actor_, critic_, vnorm_, &storage_, &info);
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
  if (env_steps_ >= opts_.run.total_steps) return false;
  const double t0 = now();
  storage_ = experience;  // member-wise: the buffers keep their capacity
  return update(info, t0 - info.seconds, info.seconds);
}

bool Trainer::update(const CollectInfo& info, double t0, double collect_seconds) {
  UpdateStats st;
  st.eval_episode_length = kNaN;
  st.eval_success_rate = kNaN;
  st.arena_seconds = info.arena_seconds;
  st.mean_sq_dist = info.sq_dist_sum / (double(T_) * E_ * n_);
  for (const auto& rec : info.finished) {
    recent_.emplace_back(rec.length, rec.success);
    if (recent_.size() > kRecentEpisodes) recent_.pop_front();
    curriculum_window_.push_back(rec.success);
    if (int(curriculum_window_.size()) > opts_.curriculum.window_episodes)
      curriculum_window_.pop_front();
    ++episodes_;
  }
  const double t1 = now();
  learn(st);
  const double t2 = now();
  st.collect_seconds = collect_seconds;
  st.learn_seconds = t2 - t1;
  ++update_;
  env_steps_ += int64_t(E_) * T_;
  const bool bad = st.skipped_minibatches > 0;
  guard_.record(!bad);
  if (bad && log_) *log_ << "warning: update " << update_ << ": " << guard_.describe() << "\n";
  // Evaluate at the first update and then every eval_interval_steps.
  if (opts_.run.eval_episodes > 0 &&
      (last_eval_steps_ < 0 || env_steps_ - last_eval_steps_ >= opts_.run.eval_interval_steps)) {
    const double te = now();
    const EvalResult ev = evaluate(opts_.run.eval_episodes);
    st.eval_seconds = now() - te;
    st.eval_episode_length = ev.mean_length;
    st.eval_success_rate = ev.success_rate;
    last_eval_steps_ = env_steps_;
    last_eval_length_ = ev.mean_length;
  }
  maybeCurriculum();
  st.update = update_;
  st.env_steps = env_steps_;
  st.episodes = episodes_;
  st.success_radius_m = radius_;
  if (!recent_.empty()) {
    double l = 0, s = 0;
    for (const auto& [len, ok] : recent_) l += len, s += ok ? 1 : 0;
    st.train_episode_length = l / recent_.size();
    st.train_success_rate = s / recent_.size();
  } else {
    st.train_episode_length = kNaN;
    st.train_success_rate = kNaN;
  }
  st.update_seconds = now() - t0;
  st.steps_per_s = double(E_) * T_ / std::max(st.update_seconds, 1e-9);
  st.wall_time_s = elapsed();
  last_ = st;
  csv_->write(metricsRow(st));
  if (log_)
    *log_ << formatProgress(update_, env_steps_, opts_.run.total_steps, st.steps_per_s,
                            st.train_episode_length,
                            last_eval_steps_ < 0 ? kNaN : last_eval_length_, st.wall_time_s)
          << "\n"
          << std::flush;
  if (update_ % opts_.run.checkpoint_every_updates == 0) saveCheckpoint();
  const int snap = opts_.run.snapshot_every_updates;
  if (snap > 0 && update_ % snap == 0) saveSnapshot();
  if (update_ % opts_.run.plot_every_updates == 0) {
    std::string w;
    if (!plotLearningCurve(run_dir_ + "/metrics.csv", run_dir_ + "/learning_curve.png",
                           plotOptions(), &w) &&
        log_)
      *log_ << "warning: " << w << "\n";
  }
  if (on_update) on_update(st);
  if (guard_.shouldStop())
    throw std::runtime_error("training stopped: " + guard_.describe() +
                             " (see run.max_nonfinite_updates)");
  return env_steps_ < opts_.run.total_steps;
}

void Trainer::run() {
  const int64_t at = opts_.run.stop_at_update;
  auto stopHere = [&] { return at > 0 && update_ >= at; };
  while (!stop_ && !stopHere() && step()) {
  }
  if (stopHere() && env_steps_ < opts_.run.total_steps && log_)
    *log_ << "stopped at update " << update_ << " (run.stop_at_update); --resume with "
          << "run.stop_at_update=0 continues\n";
  finish();
}

void Trainer::finish() {
  saveCheckpoint();
  std::string w;
  if (!plotLearningCurve(run_dir_ + "/metrics.csv", run_dir_ + "/learning_curve.png", plotOptions(),
                         &w) &&
      log_)
    *log_ << "warning: " << w << "\n";
}

std::string Trainer::saveCheckpoint() {
  Checkpoint c;
  c.put("options.yaml", toYaml(opts_));
  c.put("actor_params", floatsToBytes(actor_.data(), actor_.size()));
  c.put("critic_params", floatsToBytes(critic_.data(), critic_.size()));
  c.put("adam_actor", adam_actor_.saveState());
  c.put("adam_critic", adam_critic_.saveState());
  c.put("goal_probe", floatsToBytes(goal_probe_.data(), goal_probe_.size()));
  c.put("adam_goal_probe", adam_goal_probe_.saveState());
  c.put("rng", std::string(reinterpret_cast<const char*>(rng_.state()), 4 * sizeof(uint64_t)));
  c.put("value_norm", vnorm_.saveState());
  c.putInt("update", update_);
  c.putInt("env_steps", env_steps_);
  c.putInt("episodes", episodes_);
  c.putInt("last_eval_steps", last_eval_steps_);
  c.putInt("nonfinite_consecutive", guard_.consecutive());
  c.putReal("wall_time_s", elapsed());
  c.putReal("success_radius_m", radius_);
  c.putReal("last_eval_length", last_eval_length_);
  std::string recent;
  for (const auto& [len, ok] : recent_) {
    const int32_t v[2] = {len, ok ? 1 : 0};
    recent.append(reinterpret_cast<const char*>(v), sizeof(v));
  }
  c.put("recent_episodes", recent);
  c.put("collector_state", collector_->saveState());
  std::string window;
  for (bool ok : curriculum_window_) window.push_back(ok ? '\1' : '\0');
  c.put("curriculum_window", window);
  const std::string path = ckpt_dir_->save(c, update_);
  if (state_dim_ == raw_state_dim_) {
    saveWeights(run_dir_ + "/weights.safetensors", cfg_, actor_, critic_);
  } else {
    // The weight-file format has no critic with a time input: an actor-only file (robots run the
    // actor alone; the checkpoint above keeps the critic for --resume).
    saveWeights(run_dir_ + "/weights.safetensors", cfg_, actor_);
  }
  return path;
}

std::string Trainer::saveSnapshot() {
  char name[40];
  std::snprintf(name, sizeof(name), "update_%06lld.safetensors", static_cast<long long>(update_));
  const std::string dir = run_dir_ + "/snapshots";
  std::filesystem::create_directories(dir);
  saveWeights(dir + "/" + name, cfg_, actor_);
  return dir + "/" + name;
}

void Trainer::restore(const Checkpoint& c) {
  const TrainOptions saved = parseTrainOptions(c.get("options.yaml"), "checkpoint options.yaml");
  // The binarizer the model acts with changes neither its parameters nor its training: a resumed
  // run may switch it (its evaluations and weight file follow the new one).
  ModelConfig saved_cfg = modelConfigFrom(saved);
  saved_cfg.binarizer = cfg_.binarizer;
  if (saved_cfg != cfg_ || saved.ppo.critic_time_input != opts_.ppo.critic_time_input)
    throw ConfigError("--resume: the checkpoint's model (" + modelConfigFrom(saved).describe() +
                      ") differs from the configured one (" + cfg_.describe() + ")");
  bytesToFloats(c.get("actor_params"), actor_.data(), actor_.size(), "actor_params");
  bytesToFloats(c.get("critic_params"), critic_.data(), critic_.size(), "critic_params");
  adam_actor_.loadState(c.get("adam_actor"));
  adam_critic_.loadState(c.get("adam_critic"));
  if (c.has("goal_probe")) {  // checkpoints before the probe existed: it starts afresh
    bytesToFloats(c.get("goal_probe"), goal_probe_.data(), goal_probe_.size(), "goal_probe");
    adam_goal_probe_.loadState(c.get("adam_goal_probe"));
  }
  const std::string& r = c.get("rng");
  if (r.size() != 4 * sizeof(uint64_t)) throw CheckpointError("checkpoint blob 'rng': bad size");
  uint64_t s[4];
  std::memcpy(s, r.data(), sizeof(s));
  rng_.setState(s);
  vnorm_.loadState(c.get("value_norm"));
  update_ = c.getInt("update");
  env_steps_ = c.getInt("env_steps");
  episodes_ = c.getInt("episodes");
  last_eval_steps_ = c.getInt("last_eval_steps");
  for (int64_t i = 0, k = c.getInt("nonfinite_consecutive"); i < k; ++i) guard_.record(false);
  wall_offset_ = c.getReal("wall_time_s");
  radius_ = c.getReal("success_radius_m");
  last_eval_length_ = c.getReal("last_eval_length");
  const std::string& rec = c.get("recent_episodes");
  if (rec.size() % 8 != 0) throw CheckpointError("checkpoint blob 'recent_episodes': bad size");
  recent_.clear();
  for (size_t off = 0; off < rec.size(); off += 8) {
    int32_t v[2];
    std::memcpy(v, rec.data() + off, sizeof(v));
    recent_.emplace_back(v[0], v[1] != 0);
  }
  if (c.has("collector_state")) resume_collector_state_ = c.get("collector_state");
  curriculum_window_.clear();
  if (c.has("curriculum_window"))
    for (char ok : c.get("curriculum_window")) curriculum_window_.push_back(ok != 0);
}

}  // namespace fcmnet::train
