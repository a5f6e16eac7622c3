// trainer_node's parameters, their rules and the weights it publishes (see trainer_node.h).
#include <stdexcept>

#include "fcmnet/bridge/trainer_node.h"
#include "fcmnet/bridge/training_auth.h"
#include "fcmnet/core/weights_file.h"

namespace fcmnet::bridge {

std::string toString(TrainerMode m) {
  switch (m) {
    case TrainerMode::kEmbedded:
      return "embedded";
    case TrainerMode::kAggregate:
      return "aggregate";
  }
  throw std::invalid_argument("not a TrainerMode value: " + std::to_string(static_cast<int>(m)));
}

TrainerMode parseTrainerMode(std::string_view field, const std::string& s) {
  return parseEnumWord(field, s, {TrainerMode::kEmbedded, TrainerMode::kAggregate});
}

const ParamTable<TrainerNodeOptions>& TrainerNodeOptions::paramTable() {
  static const ParamTable<TrainerNodeOptions> table = [] {
    ParamTable<TrainerNodeOptions> t;
    t.string("config", FCMNET_PARAM_FIELD(config),
             "training options, a YAML file; required unless ~resume");
    t.list("set", FCMNET_PARAM_FIELD(overrides),
           "section.key=value overrides applied after the file, in order");
    t.string("run_dir", FCMNET_PARAM_FIELD(run_dir), "the run directory").required();
    t.boolean("resume", FCMNET_PARAM_FIELD(resume), "continue the run in ~run_dir");
    t.integer("wait_for_subscribers", FCMNET_PARAM_FIELD(wait_for_subscribers), 0, 1000,
              "start updating once this many subscribers are connected to fcmnet/weights");
    t.real("wait_for_subscribers_s", FCMNET_PARAM_FIELD(wait_for_subscribers_s), 0.0, 3600.0,
           "... waiting at most this long [s]");
    t.boolean("exit_when_done", FCMNET_PARAM_FIELD(exit_when_done),
              "exit (status 0) at run.total_steps");
    t.enumChoice("mode", FCMNET_PARAM_FIELD(mode),
                 {TrainerMode::kEmbedded, TrainerMode::kAggregate},
                 "own vectorized arenas, or experience from rollout_worker nodes");
    t.integer("max_policy_lag", FCMNET_PARAM_FIELD(max_policy_lag), 0, 1000,
              "aggregate: use chunks of at most this many versions before the current one");
    t.real("worker_timeout_s", FCMNET_PARAM_FIELD(worker_timeout_s), 0.1, 3600.0,
           "aggregate: a worker session silent this long is not counted [s]");
    t.real("warn_period_s", FCMNET_PARAM_FIELD(warn_period_s), 0.0, 3600.0,
           "aggregate: at most one warning about rejected chunks per period [s]");
    t.integer("experience_queue_size", FCMNET_PARAM_FIELD(experience_queue_size), 1, 10000,
              "aggregate: subscriber queue of fcmnet/experience [chunks]");
    t.integer("local_envs", FCMNET_PARAM_FIELD(local_envs), 0, 1024,
              "aggregate: the trainer also collects chunks of this many arenas (0: none)");
    t.real("local_wait_s", FCMNET_PARAM_FIELD(local_wait_s), 0.0, 3600.0,
           "aggregate with ~local_envs: collect more only after this long without chunks [s]");
    t.string("weights_secret_key_file", FCMNET_PARAM_FIELD(weights_secret_key_file),
             "sign every published weights message with this key (\"\": unsigned)");
    t.real("status_period_s", FCMNET_PARAM_FIELD(status_period_s), 0.0, 3600.0,
           "republish the status when none went out for this long (0: off) [s]");
    t.string("training_key_file", FCMNET_PARAM_FIELD(training_key_file),
             "tag and check chunks, statuses and the workers' weights (\"\": off)");
    return t;
  }();
  return table;
}

namespace {
// The rules across trainer_node's parameters, in the order fromParams checks them.

void checkRunDir(const TrainerNodeOptions& o) {
  if (o.run_dir.empty())
    throw std::invalid_argument("parameter ~run_dir = '' is invalid: give a run directory");
}

void checkConfigOrResume(const TrainerNodeOptions& o) {
  if (o.config.empty() && !o.resume)
    throw std::invalid_argument(
        "parameter ~config is not set: give a training options file (config/pathfinding.yaml, "
        "config/reference.yaml), or ~resume: true to continue the run in ~run_dir");
}

/// Parameters of aggregate mode would be ignored by an embedded trainer: an error, not silence.
void checkAggregateOnly(ParamReader& p, const TrainerNodeOptions& o) {
  if (o.mode == TrainerMode::kAggregate) return;
  for (const char* name : {"max_policy_lag", "worker_timeout_s", "warn_period_s",
                           "experience_queue_size", "local_envs", "local_wait_s"})
    if (p.has(name))
      p.fail(name, TrainerNodeOptions::paramTable().row(name).value(o),
             "applies to aggregate mode only, and ~mode = " + toString(o.mode) +
                 " (set ~mode: aggregate, or remove ~" + name + ")");
}

void readWeightsSecretKey(ParamReader& p, TrainerNodeOptions& o) {
  if (o.weights_secret_key_file.empty()) return;
  try {
    o.weights_secret_key =
        std::make_shared<const WeightsSecretKey>(loadWeightsSecretKey(o.weights_secret_key_file));
  } catch (const WeightsKeyError& e) {
    p.fail("weights_secret_key_file", "'" + o.weights_secret_key_file + "'", e.what());
  }
}

void readTrainingKey(ParamReader& p, TrainerNodeOptions& o) {
  try {
    o.training_key = loadTrainingKey(o.training_key_file);
  } catch (const TeamAuthError& e) {
    p.fail("training_key_file", "'" + o.training_key_file + "'", e.what());
  }
}

/// A status every few ms floods the topic.
void checkStatusPeriod(ParamReader& p, const TrainerNodeOptions& o) {
  if (o.status_period_s > 0 && o.status_period_s < 0.1)
    p.fail("status_period_s", TrainerNodeOptions::paramTable().row("status_period_s").value(o),
           "0 (off) or [0.1, 3600] s (a status every few ms floods "
           "the topic)");
}
}  // namespace

TrainerNodeOptions TrainerNodeOptions::fromParams(ParamReader& p) {
  TrainerNodeOptions o;
  paramTable().read(p, o);
  checkRunDir(o);
  checkConfigOrResume(o);
  checkAggregateOnly(p, o);
  readWeightsSecretKey(p, o);
  checkStatusPeriod(p, o);
  readTrainingKey(p, o);
  p.finish();
  return o;
}

bool statusDue(double last_s, double now_s, double period_s) {
  return period_s > 0 && now_s - last_s >= period_s;
}

train::TrainOptions trainOptionsFor(const TrainerNodeOptions& o) {
  return (o.resume && o.config.empty()) ? train::Trainer::resumeOptions(o.run_dir, o.overrides)
                                        : train::loadTrainOptions(o.config, o.overrides);
}

std::string trainerWeightsBytes(const train::Trainer& trainer, uint32_t version,
                                const WeightsSecretKey* key) {
  if (!key) return trainerWeightsBytes(trainer);
  const std::string bytes = trainerWeightsBytes(trainer);
  return signWeights(loadWeightsFromBytes(bytes), version, *key);
}

std::string trainerWeightsBytes(const train::Trainer& trainer) {
  const ModelConfig& cfg = trainer.modelConfig();
  const NetworkSpec cs = criticSpec(cfg);
  if (trainer.criticParams().size() == cs.layout().size())
    return saveWeightsToBytes(cfg, trainer.actorParams(), trainer.criticParams());
  // Critic with a time input (not the weight file's layout): an actor-only file, as
  // Trainer::saveCheckpoint's weights.safetensors (aggregate mode sends the exact critic in the
  // message's own fields).
  return saveWeightsToBytes(cfg, trainer.actorParams());
}

}  // namespace fcmnet::bridge
