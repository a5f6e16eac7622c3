#pragma once
/// @file run_log.h
/// What a training run reports as it goes: metrics.csv (one row per update), the progress line and
/// warnings on the log stream, and learning_curve.png drawn from the CSV.

#include <cstdint>
#include <iosfwd>
#include <memory>
#include <string>

#include "fcmnet/train/metrics.h"
#include "fcmnet/train/update_stats.h"

namespace fcmnet::train {

class RunLog {
 public:
  /// metrics.csv in `run_dir` (with `resume`, appended to after dropping the rows past
  /// `resume_update`); progress and warnings to `log` (none when null); the plot drawn with `plot`.
  RunLog(const std::string& run_dir, bool resume, int64_t resume_update, PlotOptions plot,
         std::ostream* log);
  ~RunLog();

  /// One update: its metrics.csv row and its progress line (`eval_length`: the newest
  /// evaluation's mean episode length, NaN before the first).
  void record(const UpdateStats& st, int64_t total_steps, double eval_length);
  /// Draws learning_curve.png (a warning when gnuplot cannot).
  void plot();
  /// A line on the log stream, and "warning: " + a line.
  void note(const std::string& line);
  void warn(const std::string& line);

 private:
  std::string run_dir_;
  PlotOptions plot_;
  std::ostream* log_;
  std::unique_ptr<MetricsCsv> csv_;
};

}  // namespace fcmnet::train
