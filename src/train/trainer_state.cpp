#include "fcmnet/train/trainer_state.h"

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <ostream>
#include <stdexcept>
#include <vector>

#include "fcmnet/core/io.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/train/run_config.h"

namespace fcmnet::train {

namespace {

std::string floatsToBytes(const float* p, size_t n) {
  return std::string(reinterpret_cast<const char*>(p), n * sizeof(float));
}

void bytesToFloats(const std::string& b, float* p, size_t n, const std::string& what) {
  if (b.size() != n * sizeof(float))
    throw CheckpointError("checkpoint blob '" + what + "' holds " + std::to_string(b.size() / 4) +
                          " floats, this model has " + std::to_string(n));
  std::memcpy(p, b.data(), b.size());
}

}  // namespace

TrainerState::TrainerState(const TrainOptions& opts, const NetworkSpec& actor_spec,
                           const NetworkSpec& critic_spec)
    : rng(counterHash(uint64_t(opts.run.seed), 0x5A0FFULL)),
      vnorm(opts.ppo.value_norm_beta),
      guard(opts.run.max_nonfinite_updates),
      curriculum(opts.curriculum, opts.arena.success_radius_m) {
  const AdamOptions ao{opts.ppo.adam_beta1, opts.ppo.adam_beta2, opts.ppo.adam_eps};
  actor = TrainedNetwork(actor_spec, ao, counterHash(uint64_t(opts.run.seed), 0xAC7ULL));
  critic = TrainedNetwork(critic_spec, ao, counterHash(uint64_t(opts.run.seed), 0xC217ULL));
  goal_probe = GoalProbe(actor_spec.headIn(), ao);
}

Checkpoint checkpointOf(const TrainOptions& opts, const TrainerState& s, double elapsed_s,
                        const std::string& source_state) {
  Checkpoint c;
  c.put("options.yaml", toYaml(opts));
  c.put("actor_params", floatsToBytes(s.actor.params.data(), s.actor.params.size()));
  c.put("critic_params", floatsToBytes(s.critic.params.data(), s.critic.params.size()));
  c.put("adam_actor", s.actor.adam.saveState());
  c.put("adam_critic", s.critic.adam.saveState());
  c.put("goal_probe", floatsToBytes(s.goal_probe.params.data(), s.goal_probe.params.size()));
  c.put("adam_goal_probe", s.goal_probe.adam.saveState());
  c.put("rng", std::string(reinterpret_cast<const char*>(s.rng.state()), 4 * sizeof(uint64_t)));
  c.put("value_norm", s.vnorm.saveState());
  c.putInt("update", s.update);
  c.putInt("env_steps", s.env_steps);
  c.putInt("episodes", s.recent.total());
  c.putInt("last_eval_steps", s.last_eval_steps);
  c.putInt("nonfinite_consecutive", s.guard.consecutive());
  c.putReal("wall_time_s", elapsed_s);
  c.putReal("success_radius_m", s.curriculum.radius());
  c.putReal("last_eval_length", s.last_eval_length);
  c.put("recent_episodes", s.recent.saveWindow());
  c.put("collector_state", source_state);
  c.put("curriculum_window", s.curriculum.saveWindow());
  return c;
}

std::string restoreState(const Checkpoint& c, const TrainOptions& opts, TrainerState& s) {
  const TrainOptions saved = parseTrainOptions(c.get("options.yaml"), "checkpoint options.yaml");
  // The binarizer the model acts with changes neither its parameters nor its training: a resumed
  // run may switch it (its evaluations and weight file follow the new one).
  const ModelConfig cfg = modelConfigFrom(opts);
  ModelConfig saved_cfg = modelConfigFrom(saved);
  saved_cfg.binarizer = cfg.binarizer;
  if (saved_cfg != cfg || saved.ppo.critic_time_input != opts.ppo.critic_time_input ||
      saved.model.critic_variant != opts.model.critic_variant)
    throw ConfigError("--resume: the checkpoint's model (" + modelConfigFrom(saved).describe() +
                      ", critic " + toString(saved.model.critic_variant) +
                      ") differs from the configured one (" + cfg.describe() + ", critic " +
                      toString(opts.model.critic_variant) + ")");
  bytesToFloats(c.get("actor_params"), s.actor.params.data(), s.actor.params.size(),
                "actor_params");
  bytesToFloats(c.get("critic_params"), s.critic.params.data(), s.critic.params.size(),
                "critic_params");
  s.actor.adam.loadState(c.get("adam_actor"));
  s.critic.adam.loadState(c.get("adam_critic"));
  if (c.has("goal_probe")) {  // checkpoints before the probe existed: it starts afresh
    bytesToFloats(c.get("goal_probe"), s.goal_probe.params.data(), s.goal_probe.params.size(),
                  "goal_probe");
    s.goal_probe.adam.loadState(c.get("adam_goal_probe"));
  }
  const std::string& r = c.get("rng");
  if (r.size() != 4 * sizeof(uint64_t)) throw CheckpointError("checkpoint blob 'rng': bad size");
  uint64_t rs[4];
  std::memcpy(rs, r.data(), sizeof(rs));
  s.rng.setState(rs);
  s.vnorm.loadState(c.get("value_norm"));
  s.update = c.getInt("update");
  s.env_steps = c.getInt("env_steps");
  s.last_eval_steps = c.getInt("last_eval_steps");
  for (int64_t i = 0, k = c.getInt("nonfinite_consecutive"); i < k; ++i) s.guard.record(false);
  s.wall_offset_s = c.getReal("wall_time_s");
  s.last_eval_length = c.getReal("last_eval_length");
  try {
    s.recent.restore(c.get("recent_episodes"), c.getInt("episodes"));
  } catch (const std::invalid_argument& e) {
    throw CheckpointError(std::string("checkpoint blob 'recent_episodes': ") + e.what());
  }
  s.curriculum.restore(c.getReal("success_radius_m"),
                       c.has("curriculum_window") ? c.get("curriculum_window") : std::string());
  return c.has("collector_state") ? c.get("collector_state") : std::string();
}

RunDirectory::RunDirectory(const std::string& dir, int keep_checkpoints, std::ostream* log)
    : dir_((std::filesystem::create_directories(dir), dir)),
      // A run killed while writing leaves writeFileAtomic's `<name>.tmp.<pid>` (options.yaml,
      // weights, metrics, checkpoints, snapshots): removed before anything else looks at the
      // directory, so that a stale checkpoint temporary is not taken for an earlier run's
      // checkpoint (CheckpointDir removes its own).
      checkpoints_([&] {
        std::vector<std::string> removed;
        for (const char* sub : {"", "/snapshots"})
          for (const std::string& f : removeStaleTemporaries(dir + sub))
            removed.push_back(dir + sub + "/" + f);
        if (log)
          for (const std::string& f : removed)
            *log << "warning: removed " << f << ", a temporary file left by a killed writer\n";
        return CheckpointDir(dir + "/checkpoints", keep_checkpoints);
      }()) {
  if (log)
    for (const std::string& f : checkpoints_.removedTemporaries())
      *log << "warning: removed " << checkpoints_.dir() << "/" << f
           << ", a temporary file left by a killed writer\n";
}

bool RunDirectory::hasCheckpoints() const {
  return !std::filesystem::is_empty(checkpoints_.dir());
}

std::optional<CheckpointDir::Loaded> RunDirectory::loadLatest(std::ostream* log) const {
  std::vector<std::string> warnings;
  auto loaded = checkpoints_.loadLatest(&warnings);
  if (log)
    for (const auto& w : warnings) *log << "warning: " << w << "\n";
  return loaded;
}

std::string RunDirectory::saveCheckpoint(const Checkpoint& c, int64_t update) {
  return checkpoints_.save(c, update);
}

void RunDirectory::writeOptions(const TrainOptions& opts) {
  writeFileAtomic(dir_ + "/options.yaml", toYaml(opts));
}

void RunDirectory::writeWeights(const ModelConfig& cfg, const Parameters<float>& actor,
                                const Parameters<float>* critic) {
  saveWeights(dir_ + "/weights.safetensors", cfg, actor, critic);
}

std::string RunDirectory::writeSnapshot(const ModelConfig& cfg, const Parameters<float>& actor,
                                        int64_t update) {
  char name[40];
  std::snprintf(name, sizeof(name), "update_%06lld.safetensors", static_cast<long long>(update));
  const std::string dir = dir_ + "/snapshots";
  std::filesystem::create_directories(dir);
  saveWeights(dir + "/" + name, cfg, actor);
  return dir + "/" + name;
}

}  // namespace fcmnet::train
