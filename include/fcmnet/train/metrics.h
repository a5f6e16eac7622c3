#pragma once
/// @file metrics.h
/// Training metrics: a CSV file (one row per update), the learning-curve PNG drawn from it with
/// gnuplot, and the one-line progress report.

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

namespace fcmnet::train {

/// CSV with a fixed header; every row is flushed as it is written. Missing values (e.g. the
/// evaluation columns of updates without an evaluation) are written as empty cells; NaN too.
class MetricsCsv {
 public:
  /// Opens `path`. A new (or empty) file gets the header. With `resume`, an existing file is
  /// appended to; its header must equal `columns` (else std::runtime_error naming both). When
  /// `resume_column` is given, rows whose value in that column exceeds `resume_max` are dropped
  /// first (they were written after the checkpoint being resumed). Without `resume` an existing
  /// file is replaced.
  MetricsCsv(const std::string& path, std::vector<std::string> columns, bool resume,
             const std::string& resume_column = "", double resume_max = 0);
  ~MetricsCsv();
  MetricsCsv(const MetricsCsv&) = delete;
  MetricsCsv& operator=(const MetricsCsv&) = delete;

  /// One row, values in column order. @throw std::invalid_argument for a wrong count.
  void write(const std::vector<double>& values);
  const std::vector<std::string>& columns() const { return columns_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::vector<std::string> columns_;
  std::FILE* f_ = nullptr;
};

/// A parsed CSV: header and rows (empty cells are NaN).
struct CsvTable {
  std::vector<std::string> header;
  std::vector<std::vector<double>> rows;
  /// Index of a column, or -1.
  int column(const std::string& name) const;
};
/// @throw std::runtime_error when the file cannot be read.
CsvTable readCsv(const std::string& path);

struct PlotOptions {
  std::string steps_column = "env_steps";   ///< x axis of the left panel
  std::string time_column = "wall_time_s";  ///< x axis of the right panel [s]
  std::vector<std::string> series = {"eval_episode_length", "train_episode_length"};
  double oracle_length = 15.0;  ///< scripted-oracle floor line (docs/design.md §4); <= 0: none
  std::string title = "fcmnet learning curve";
  int width_px = 1400, height_px = 560;
};

/// Draws `csv_path` into `png_path`: episode length vs env steps and vs wall time (hours), one
/// line per series (points without a value are skipped), the oracle line dashed. gnuplot writes
/// a temporary file which is then renamed over `png_path`. Never throws: returns false and sets
/// `*warning` when gnuplot is missing, fails, or there is nothing to plot.
bool plotLearningCurve(const std::string& csv_path, const std::string& png_path,
                       const PlotOptions& opts = {}, std::string* warning = nullptr);

/// The scripted oracle's mean episode length for n robots (docs/design.md §4: 11.8, 13.0, 15.0,
/// 17.0 for n = 2, 3, 5, 8), or 0 where it was not measured.
double oracleEpisodeLength(int num_agents);

/// "1.23M"-style counts.
std::string formatCount(double x);
/// "h:mm:ss" (or "--" for a negative or non-finite duration).
std::string formatDuration(double seconds);

/// One progress line, e.g.
/// "update 12 | steps 393.2k/100.0M (0.4%) | 1.52k steps/s | ep len 1024.0 (eval 974.0) |
///  elapsed 0:04:18 | ETA 18:13:02". NaN lengths are shown as "--".
std::string formatProgress(int64_t update, int64_t steps, int64_t total_steps, double steps_per_s,
                           double train_ep_len, double eval_ep_len, double elapsed_s);

}  // namespace fcmnet::train
