#include "fcmnet/train/run_log.h"

#include <ostream>

namespace fcmnet::train {

RunLog::RunLog(const std::string& run_dir, bool resume, int64_t resume_update, PlotOptions plot,
               std::ostream* log)
    : run_dir_(run_dir),
      plot_(std::move(plot)),
      log_(log),
      csv_(std::make_unique<MetricsCsv>(run_dir + "/metrics.csv", metricsColumns(), resume,
                                        "update", double(resume_update))) {}

RunLog::~RunLog() = default;

void RunLog::record(const UpdateStats& st, int64_t total_steps, double eval_length) {
  csv_->write(metricsRow(st));
  if (log_)
    *log_ << formatProgress(st.update, st.env_steps, total_steps, st.steps_per_s,
                            st.train_episode_length, eval_length, st.wall_time_s)
          << "\n"
          << std::flush;
}

void RunLog::plot() {
  std::string w;
  if (!plotLearningCurve(run_dir_ + "/metrics.csv", run_dir_ + "/learning_curve.png", plot_, &w))
    warn(w);
}

void RunLog::note(const std::string& line) {
  if (log_) *log_ << line << "\n";
}

void RunLog::warn(const std::string& line) {
  if (log_) *log_ << "warning: " << line << "\n";
}

}  // namespace fcmnet::train
