// Metrics CSV (header once, flushed rows, resume), the gnuplot learning curve and the progress
// line.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <string>

#include "fcmnet/core/io.h"
#include "fcmnet/train/metrics.h"
#include "test_util.h"

using fcmnet::train::MetricsCsv;

TEST(MetricsCsv, HeaderOnceRowsFlushedAndResumeAppends) {
  const std::string dir = fcmnet::test::makeTempDir("metrics_csv");
  const std::string path = dir + "/metrics.csv";
  {
    MetricsCsv m(path, {"update", "env_steps", "eval_episode_length"}, false);
    m.write({1, 32768, std::nan("")});
    // Flushed: visible while the writer is still open.
    EXPECT_EQ(fcmnet::readFile(path), "update,env_steps,eval_episode_length\n1,32768,\n");
    m.write({2, 65536, 974.5});
    EXPECT_THROW(m.write({1, 2}), std::invalid_argument);
  }
  {
    MetricsCsv m(path, {"update", "env_steps", "eval_episode_length"}, true);
    m.write({3, 98304, 900});
  }
  EXPECT_EQ(fcmnet::readFile(path),
            "update,env_steps,eval_episode_length\n1,32768,\n2,65536,974.5\n3,98304,900\n");
  // Resuming from the checkpoint of update 1: later rows are dropped, then appended to.
  {
    MetricsCsv m(path, {"update", "env_steps", "eval_episode_length"}, true, "update", 1);
    m.write({2, 65536, 10});
  }
  EXPECT_EQ(fcmnet::readFile(path), "update,env_steps,eval_episode_length\n1,32768,\n2,65536,10\n");
  // Other columns: refused rather than mixed.
  EXPECT_THROW(MetricsCsv(path, {"update", "loss"}, true), std::runtime_error);
  EXPECT_THROW(MetricsCsv(path, {"update", "env_steps"}, true), std::runtime_error);  // fewer
  {  // a newer version with one more column: the old rows get an empty cell for it
    MetricsCsv m(path, {"update", "env_steps", "eval_episode_length", "codec_mse"}, true);
    m.write({3, 300, 8, 0.25});
  }
  EXPECT_EQ(fcmnet::readFile(path),
            "update,env_steps,eval_episode_length,codec_mse\n1,32768,,\n2,65536,10,\n"
            "3,300,8,0.25\n");
  // Without resume the file starts over.
  { MetricsCsv m(path, {"a"}, false); }
  EXPECT_EQ(fcmnet::readFile(path), "a\n");
  const auto t = fcmnet::train::readCsv(path);
  EXPECT_EQ(t.header, std::vector<std::string>{"a"});
  std::filesystem::remove_all(dir);
}

TEST(MetricsCsv, ReadCsvSkipsTornLinesAndReadsEmptyAsNaN) {
  const std::string dir = fcmnet::test::makeTempDir("metrics_read");
  fcmnet::writeFileAtomic(dir + "/m.csv", std::string("x,y\n1,\n2,3\n4"));
  const auto t = fcmnet::train::readCsv(dir + "/m.csv");
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_TRUE(std::isnan(t.rows[0][1]));
  EXPECT_EQ(t.rows[1][1], 3.0);
  EXPECT_EQ(t.column("y"), 1);
  EXPECT_EQ(t.column("z"), -1);
  std::filesystem::remove_all(dir);
}

TEST(LearningCurve, PlotsPngAtomically) {
  if (std::system("gnuplot --version > /dev/null 2>&1") != 0) GTEST_SKIP() << "no gnuplot";
  const std::string dir = fcmnet::test::makeTempDir("metrics_plot");
  {
    MetricsCsv m(
        dir + "/metrics.csv",
        {"update", "env_steps", "wall_time_s", "train_episode_length", "eval_episode_length"},
        false);
    for (int u = 1; u <= 20; ++u)
      m.write({double(u), u * 32768.0, u * 40.0, 1024.0 - 40 * u,
               u % 4 == 0 ? 1000.0 - 45 * u : std::nan("")});
  }
  std::string warning;
  ASSERT_TRUE(
      fcmnet::train::plotLearningCurve(dir + "/metrics.csv", dir + "/curve.png", {}, &warning))
      << warning;
  const std::string png = fcmnet::readFile(dir + "/curve.png");
  ASSERT_GT(png.size(), 1000u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  // Only the CSV and the PNG remain (no temporary files).
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 2);
  // Without an oracle line (n without a measured floor) it still plots.
  fcmnet::train::PlotOptions no_oracle;
  no_oracle.oracle_length = fcmnet::train::oracleEpisodeLength(4);
  EXPECT_EQ(no_oracle.oracle_length, 0.0);
  EXPECT_EQ(fcmnet::train::oracleEpisodeLength(5), 15.0);
  EXPECT_TRUE(fcmnet::train::plotLearningCurve(dir + "/metrics.csv", dir + "/curve.png", no_oracle,
                                               &warning))
      << warning;
  std::filesystem::remove_all(dir);
}

TEST(LearningCurve, FailureIsAWarningNotACrash) {
  const std::string dir = fcmnet::test::makeTempDir("metrics_plotfail");
  std::string warning;
  EXPECT_FALSE(
      fcmnet::train::plotLearningCurve(dir + "/missing.csv", dir + "/c.png", {}, &warning));
  EXPECT_NE(warning.find("missing.csv"), std::string::npos) << warning;
  // A CSV without any data point yet.
  fcmnet::writeFileAtomic(dir + "/m.csv",
                          std::string("env_steps,wall_time_s,eval_episode_length\n"));
  warning.clear();
  EXPECT_FALSE(fcmnet::train::plotLearningCurve(dir + "/m.csv", dir + "/c.png", {}, &warning));
  EXPECT_FALSE(warning.empty());
  EXPECT_FALSE(std::filesystem::exists(dir + "/c.png"));
  // An unwritable destination.
  fcmnet::writeFileAtomic(dir + "/m.csv", std::string("env_steps,eval_episode_length\n1,2\n"));
  EXPECT_FALSE(
      fcmnet::train::plotLearningCurve(dir + "/m.csv", "/nonexistent/dir/c.png", {}, &warning));
  std::filesystem::remove_all(dir);
}

TEST(Progress, FormatsStepsRateLengthAndEta) {
  using fcmnet::train::formatDuration;
  EXPECT_EQ(formatDuration(3725), "1:02:05");
  EXPECT_EQ(formatDuration(-1), "--");
  EXPECT_EQ(fcmnet::train::formatCount(393216), "393.2k");
  EXPECT_EQ(fcmnet::train::formatCount(1e8), "100.00M");
  // 1e6 of 2e6 steps at 1000 steps/s: 1000 s left.
  const std::string line =
      fcmnet::train::formatProgress(12, 1000000, 2000000, 1000.0, 1024.0, std::nan(""), 1000.0);
  EXPECT_NE(line.find("update 12"), std::string::npos) << line;
  EXPECT_NE(line.find("1.00M/2.00M (50.0%)"), std::string::npos) << line;
  EXPECT_NE(line.find("1.0k steps/s"), std::string::npos) << line;
  EXPECT_NE(line.find("ep len 1024.0 (eval --)"), std::string::npos) << line;
  EXPECT_NE(line.find("elapsed 0:16:40"), std::string::npos) << line;
  EXPECT_NE(line.find("ETA 0:16:40"), std::string::npos) << line;
}
