#include "fcmnet/train/metrics.h"

#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>
#include <stdexcept>

#include "fcmnet/core/io.h"

namespace fcmnet::train {

namespace {

std::vector<std::string> splitLines(const std::string& text) {
  std::vector<std::string> lines;
  std::string cur;
  for (char ch : text) {
    if (ch == '\n') {
      if (!cur.empty() && cur.back() == '\r') cur.pop_back();
      lines.push_back(cur);
      cur.clear();
    } else {
      cur += ch;
    }
  }
  if (!cur.empty()) lines.push_back(cur);  // a last line without newline (cut by a crash)
  return lines;
}

std::vector<std::string> splitCells(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  for (char ch : line) {
    if (ch == ',') {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += ch;
    }
  }
  out.push_back(cur);
  return out;
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + v[i];
  return s;
}

double parseCell(const std::string& s) {
  if (s.empty()) return std::nan("");
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  return *end == '\0' ? v : std::nan("");
}

std::string shellQuote(const std::string& s) {
  std::string q = "'";
  for (char ch : s) q += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
  return q + "'";
}

std::string gpQuote(const std::string& s) {  // gnuplot single-quoted string
  std::string q = "'";
  for (char ch : s) q += ch == '\'' ? std::string("''") : std::string(1, ch);
  return q + "'";
}

}  // namespace

MetricsCsv::MetricsCsv(const std::string& path, std::vector<std::string> columns, bool resume,
                       const std::string& resume_column, double resume_max)
    : path_(path), columns_(std::move(columns)) {
  if (columns_.empty()) throw std::invalid_argument("MetricsCsv: no columns");
  const std::string header = join(columns_);
  bool need_header = true;
  if (resume && std::filesystem::exists(path_)) {
    std::vector<std::string> lines = splitLines(readFile(path_));
    bool extended = false;
    if (!lines.empty() && lines[0] != header) {
      // A file of an earlier version whose columns are the first ones of this run's (columns
      // are only ever appended): its rows get empty cells for the new columns.
      const auto old_cols = splitCells(lines[0]);
      const bool prefix = old_cols.size() < columns_.size() &&
                          std::equal(old_cols.begin(), old_cols.end(), columns_.begin());
      if (!prefix)
        throw std::runtime_error("metrics file '" + path_ + "' has columns '" + lines[0] +
                                 "', this run writes '" + header + "'");
      lines[0] = header;
      for (size_t i = 1; i < lines.size(); ++i)
        if (splitCells(lines[i]).size() == old_cols.size())
          lines[i] += std::string(columns_.size() - old_cols.size(), ',');
      extended = true;
    }
    if (!lines.empty()) {
      need_header = false;
      int col = -1;
      for (size_t i = 0; i < columns_.size(); ++i)
        if (columns_[i] == resume_column) col = static_cast<int>(i);
      if (!resume_column.empty() && col < 0)
        throw std::invalid_argument("MetricsCsv: resume column '" + resume_column +
                                    "' is not a column");
      // Keep complete rows up to the resumed point; rewrite when anything is dropped or extended.
      std::string kept = lines[0] + "\n";
      bool rewrite = extended;
      for (size_t i = 1; i < lines.size(); ++i) {
        const auto cells = splitCells(lines[i]);
        bool keep = cells.size() == columns_.size();
        if (keep && col >= 0) {
          const double v = parseCell(cells[col]);
          keep = !(v > resume_max);
        }
        if (keep)
          kept += lines[i] + "\n";
        else
          rewrite = true;
      }
      if (rewrite) writeFileAtomic(path_, kept);
    }
  }
  f_ = std::fopen(path_.c_str(), need_header ? "w" : "a");
  if (!f_) throw std::runtime_error("cannot open metrics file '" + path_ + "'");
  if (need_header) {
    std::fprintf(f_, "%s\n", header.c_str());
    std::fflush(f_);
  }
}

MetricsCsv::~MetricsCsv() {
  if (f_) std::fclose(f_);
}

void MetricsCsv::write(const std::vector<double>& values) {
  if (values.size() != columns_.size())
    throw std::invalid_argument("MetricsCsv::write: " + std::to_string(values.size()) +
                                " values for " + std::to_string(columns_.size()) + " columns");
  std::string line;
  char buf[40];
  for (size_t i = 0; i < values.size(); ++i) {
    if (i) line += ',';
    if (std::isfinite(values[i])) {
      std::snprintf(buf, sizeof(buf), "%.10g", values[i]);
      line += buf;
    }
  }
  line += '\n';
  if (std::fputs(line.c_str(), f_) < 0 || std::fflush(f_) != 0)
    throw std::runtime_error("cannot write metrics file '" + path_ + "'");
}

int CsvTable::column(const std::string& name) const {
  for (size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<int>(i);
  return -1;
}

CsvTable readCsv(const std::string& path) {
  CsvTable t;
  const std::vector<std::string> lines = splitLines(readFile(path));
  if (lines.empty()) return t;
  t.header = splitCells(lines[0]);
  for (size_t i = 1; i < lines.size(); ++i) {
    const auto cells = splitCells(lines[i]);
    if (cells.size() != t.header.size()) continue;  // a torn last line
    std::vector<double> row;
    for (const auto& c : cells) row.push_back(parseCell(c));
    t.rows.push_back(std::move(row));
  }
  return t;
}

bool plotLearningCurve(const std::string& csv_path, const std::string& png_path,
                       const PlotOptions& opts, std::string* warning) {
  auto fail = [&](const std::string& w) {
    if (warning) *warning = "learning-curve plot: " + w;
    return false;
  };
  try {
    const CsvTable t = readCsv(csv_path);
    const int cx = t.column(opts.steps_column), ct = t.column(opts.time_column);
    if (cx < 0) return fail("'" + csv_path + "' has no column '" + opts.steps_column + "'");
    std::ostringstream data;
    std::vector<std::string> names;
    for (const auto& s : opts.series) {
      const int cy = t.column(s);
      if (cy < 0) continue;
      std::ostringstream block;
      int points = 0;
      for (const auto& r : t.rows) {
        if (!std::isfinite(r[cy]) || !std::isfinite(r[cx])) continue;
        const double hours = ct >= 0 ? r[ct] / 3600.0 : std::nan("");
        block << r[cx] << " " << r[cy] << " " << (std::isfinite(hours) ? hours : -1.0) << "\n";
        ++points;
      }
      if (points == 0) continue;
      data << "$d" << names.size() << " << EOD\n" << block.str() << "EOD\n";
      names.push_back(s);
    }
    if (names.empty()) return fail("no data points in '" + csv_path + "' yet");
    const std::string tmp_png = png_path + ".tmp." + std::to_string(::getpid()) + ".png";
    const std::string script_path = png_path + ".tmp." + std::to_string(::getpid()) + ".gp";
    const std::string err_path = script_path + ".err";
    auto plotCmd = [&](int xcol) {
      std::ostringstream p;
      p << "plot ";
      for (size_t i = 0; i < names.size(); ++i)
        p << "$d" << i << " using " << (xcol == 1 ? "($1/1e6)" : "3")
          << ":2 with linespoints pt 7 ps 0.4 title " << gpQuote(names[i]) << ", ";
      if (opts.oracle_length > 0) {
        char label[48];
        std::snprintf(label, sizeof(label), "oracle %.1f", opts.oracle_length);
        p << opts.oracle_length << " with lines dt 2 lc rgb 'black' title " << gpQuote(label);
      } else {
        p << "NaN notitle";
      }
      p << "\n";
      return p.str();
    };
    for (const char* term : {"pngcairo", "png"}) {
      std::ostringstream gp;
      gp << "set terminal " << term << " size " << opts.width_px << "," << opts.height_px
         << " noenhanced\n"
         << "set output " << gpQuote(tmp_png) << "\n"
         << data.str() << "set multiplot layout 1,2 title " << gpQuote(opts.title) << "\n"
         << "set grid\nset logscale y\nset ylabel 'episode length [steps]'\n"
         << "set key top right\nset xlabel 'env steps [millions]'\nset format x '%g'\n"
         << plotCmd(1);
      if (ct >= 0) gp << "set xlabel 'wall time [h]'\nset xrange [0:*]\n" << plotCmd(3);
      gp << "unset multiplot\nset output\n";
      writeFileAtomic(script_path, gp.str());
      const std::string cmd =
          "gnuplot " + shellQuote(script_path) + " > " + shellQuote(err_path) + " 2>&1";
      const int rc = std::system(cmd.c_str());
      std::error_code ec;
      const bool ok = rc == 0 && std::filesystem::exists(tmp_png, ec) &&
                      std::filesystem::file_size(tmp_png, ec) > 0;
      std::string err;
      try {
        err = readFile(err_path, 1 << 16);
      } catch (const std::exception&) {
      }
      std::filesystem::remove(script_path, ec);
      std::filesystem::remove(err_path, ec);
      if (ok) {
        std::filesystem::rename(tmp_png, png_path, ec);
        if (ec) {
          std::filesystem::remove(tmp_png, ec);
          return fail("cannot rename into '" + png_path + "': " + ec.message());
        }
        return true;
      }
      std::filesystem::remove(tmp_png, ec);
      if (std::string(term) == "png")
        return fail("gnuplot failed (exit status " + std::to_string(rc) + "): " + err);
    }
    return fail("unreachable");
  } catch (const std::exception& e) {
    return fail(e.what());
  }
}

double oracleEpisodeLength(int num_agents) {
  switch (num_agents) {
    case 2:
      return 11.8;
    case 3:
      return 13.0;
    case 5:
      return 15.0;
    case 8:
      return 17.0;
    default:
      return 0.0;
  }
}

std::string formatCount(double x) {
  char buf[32];
  const double a = std::fabs(x);
  if (!std::isfinite(x)) return "--";
  if (a >= 1e9)
    std::snprintf(buf, sizeof(buf), "%.2fG", x / 1e9);
  else if (a >= 1e6)
    std::snprintf(buf, sizeof(buf), "%.2fM", x / 1e6);
  else if (a >= 1e3)
    std::snprintf(buf, sizeof(buf), "%.1fk", x / 1e3);
  else
    std::snprintf(buf, sizeof(buf), "%.0f", x);
  return buf;
}

std::string formatDuration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--";
  const long long s = static_cast<long long>(seconds + 0.5);
  char buf[40];
  std::snprintf(buf, sizeof(buf), "%lld:%02lld:%02lld", s / 3600, (s / 60) % 60, s % 60);
  return buf;
}

std::string formatProgress(int64_t update, int64_t steps, int64_t total_steps, double steps_per_s,
                           double train_ep_len, double eval_ep_len, double elapsed_s) {
  char buf[256];
  auto len = [](double x) {
    if (!std::isfinite(x)) return std::string("--");
    char b[32];
    std::snprintf(b, sizeof(b), "%.1f", x);
    return std::string(b);
  };
  const double pct = total_steps > 0 ? 100.0 * double(steps) / double(total_steps) : 0.0;
  const double eta = steps_per_s > 0 ? double(total_steps - steps) / steps_per_s : -1.0;
  std::snprintf(buf, sizeof(buf),
                "update %lld | steps %s/%s (%.1f%%) | %s steps/s | ep len %s (eval %s) | "
                "elapsed %s | ETA %s",
                static_cast<long long>(update), formatCount(double(steps)).c_str(),
                formatCount(double(total_steps)).c_str(), pct, formatCount(steps_per_s).c_str(),
                len(train_ep_len).c_str(), len(eval_ep_len).c_str(),
                formatDuration(elapsed_s).c_str(), formatDuration(eta).c_str());
  return buf;
}

}  // namespace fcmnet::train
