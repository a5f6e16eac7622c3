// `fcmnet average --out OUT W1 W2 ...`: the element-wise mean of weight files of one model
// (weight averaging over snapshots of a run, `run.snapshot_every_updates`), validated and written
// atomically.
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "command.h"
#include "fcmnet/core/weights_file.h"
#include "run_weights.h"

namespace fcmnet::tools {
namespace {

int runAverage(Args& args) {
  const std::string out = args.requiredStr("out");
  const bool actor_only = args.flag("actor-only");
  args.finish();
  const std::vector<std::string>& inputs = args.positional();
  if (inputs.empty())
    throw UsageError("no weight file to average: give one or more files after the options");
  std::vector<WeightsFile> files;
  files.reserve(inputs.size());
  for (const std::string& in : inputs) files.push_back(loadWeightsOrRun(in).weights);
  WeightsFile w;
  try {
    w = averageWeights(files, inputs);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  std::cout << "wrote " << out << ": the mean of " << inputs.size() << " weight file"
            << (inputs.size() == 1 ? "" : "s") << ", " << writeWeightsReport(out, w, actor_only)
            << "\n";
  return 0;
}

FCMNET_COMMAND({"average",
                "the element-wise mean of weight files of one model (weight averaging)",
                "--out OUT [--actor-only] W1 [W2 ...]\n"
                "  Loads every W (a weight file or a run directory's newest checkpoint) with\n"
                "  every check, averages their parameters (summed in double, in the order\n"
                "  given) and writes OUT atomically. All must be the same model (config);\n"
                "  the result has a critic only when every W has one (--actor-only: never).\n"
                "  Typical use: the snapshots a run wrote with run.snapshot_every_updates,\n"
                "  e.g. runs/X/snapshots/update_00{05..10}00.safetensors.",
                &runAverage,
                {"actor-only"}});

}  // namespace
}  // namespace fcmnet::tools
