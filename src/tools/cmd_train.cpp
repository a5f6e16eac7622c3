// `fcmnet train`: MAPPO training of FCMNet on in-process vectorized arenas (docs/design.md §4).
#include <csignal>
#include <iostream>
#include <string>
#include <vector>

#include "command.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/train/trainer.h"

namespace fcmnet::tools {
namespace {

// The running trainer, for SIGINT/SIGTERM: stop after the current update, checkpoint, exit 0.
train::Trainer* g_trainer = nullptr;
extern "C" void onSignal(int) {
  if (g_trainer) g_trainer->requestStop();
}

int runTrain(Args& args) {
  const std::string config = args.str("config", "");
  const std::vector<std::string> sets = args.all("set");
  const std::string run_dir = args.requiredStr("run-dir");
  const bool resume = args.flag("resume");
  const std::string init_weights = args.str("init-weights", "");
  args.finish();
  if (!init_weights.empty() && resume)
    throw UsageError(
        "--init-weights starts a fresh run from a weight file; --resume continues "
        "a run from its own checkpoint: pass one of them");
  if (config.empty() && !resume) throw UsageError("missing required option --config");

  train::TrainOptions opts;
  try {
    // With --resume and no --config the run continues with its own options (plus --set).
    opts = (resume && config.empty()) ? train::Trainer::resumeOptions(run_dir, sets)
                                      : train::loadTrainOptions(config, sets);
  } catch (const train::ConfigError& e) {
    throw UsageError(e.what());
  }
  train::Trainer trainer(opts, run_dir, resume, &std::cerr);
  if (!init_weights.empty())
    std::cerr << "fcmnet train: " << trainer.initFrom(loadWeights(init_weights)) << " ("
              << init_weights << ")\n";
  std::cerr << "fcmnet train: " << trainer.modelConfig().describe() << "; run dir " << run_dir
            << "\n";
  g_trainer = &trainer;
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  try {
    trainer.run();
  } catch (...) {
    g_trainer = nullptr;
    throw;
  }
  g_trainer = nullptr;
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  std::cerr << "fcmnet train: done after " << trainer.updates() << " updates, "
            << trainer.envSteps() << " steps; weights in " << run_dir << "/weights.safetensors\n";
  return 0;
}

}  // namespace
}  // namespace fcmnet::tools

FCMNET_COMMAND(
    {"train",
     "train FCMNet with MAPPO (checkpoints, metrics, learning curve)",
     "--config FILE [--set section.key=value]... --run-dir DIR [--resume]\n"
     "  [--init-weights W]\n"
     "  FILE: training options (config/reference.yaml, config/pathfinding.yaml; keys in\n"
     "  include/fcmnet/train/train_options.h); --set overrides one key, e.g.\n"
     "  --set ppo.clip_ratio=0.1 (repeatable). DIR receives options.yaml, metrics.csv,\n"
     "  learning_curve.png, checkpoints/ and weights.safetensors. --resume continues the\n"
     "  run in DIR from its newest valid checkpoint (with its own options unless\n"
     "  --config is given). Ctrl-C stops after the current update and checkpoints.\n"
     "  --init-weights W (fresh runs): warm start, copying every tensor of weight file W\n"
     "  with the same name and shape (e.g. a real-valued model into a binarized one,\n"
     "  whose codecs stay freshly initialised).",
     &fcmnet::tools::runTrain,
     {"resume"}});
