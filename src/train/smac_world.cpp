#include "fcmnet/train/smac_world.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "fcmnet/smac/data.h"

namespace fcmnet::train {
namespace {
sim::SteppedWorld::Clock::duration seconds(double s) {
  return std::chrono::duration_cast<sim::SteppedWorld::Clock::duration>(
      std::chrono::duration<double>(s));
}
void checkNonNegative(const char* field, double v) {
  if (!(v >= 0.0) || !std::isfinite(v)) {
    std::ostringstream os;
    os << "smac world: " << field << " = " << v << " must be finite and >= 0";
    throw std::invalid_argument(os.str());
  }
}
}  // namespace

SmacMapData loadSmacMap(const std::string& data_dir, const std::string& map) {
  const std::string path = smac::mapPath(data_dir, map);
  std::string known;
  for (const auto& m : smac::paperMaps()) known += (known.empty() ? "" : " | ") + m;
  if (!std::ifstream(path))
    throw std::invalid_argument("map '" + map + "': no map file " + path + " (data dir '" +
                                data_dir + "'); the paper's maps: " + known);
  try {
    SmacMapData d;
    d.units = smac::loadUnits(data_dir + "/units.json");
    d.map = smac::loadMap(path, d.units);
    return d;
  } catch (const smac::DataError& e) {
    throw std::invalid_argument("map '" + map + "': " + e.what());
  }
}

SmacWorldStepper::SmacWorldStepper(const SmacMapData& data, const SmacWorldOptions& options)
    : opt_(options), env_(data.map, data.units, options.seed) {
  checkNonNegative("rate_hz", opt_.rate_hz);
  checkNonNegative("max_rate_hz", opt_.max_rate_hz);
  checkNonNegative("deadline_s", opt_.deadline_s);
  period_s_ = opt_.rate_hz > 0 ? 1.0 / opt_.rate_hz : 0.0;
  min_period_s_ = opt_.max_rate_hz > 0 ? 1.0 / opt_.max_rate_hz : 0.0;
  step_s_ = static_cast<double>(env_.rules().step_mul) / env_.rules().ticks_per_second;
  unavailable_.assign(static_cast<size_t>(env_.numAgents()), 0);
  applied_.assign(static_cast<size_t>(env_.numAgents()), 0);
}

int SmacWorldStepper::defaultAction(int agent) const {
  return env_.ally(agent).alive() ? smac::kStop : smac::kNoop;
}

double SmacWorldStepper::simTime() const {
  return static_cast<double>(total_steps_) * step_s_;
}

void SmacWorldStepper::start(TimePoint now) {
  episode_start_ = now;
  next_tick_ = now;
}

double SmacWorldStepper::actionWaitS() const {
  return period_s_ > 0 ? std::min(opt_.deadline_s, period_s_) : opt_.deadline_s;
}

sim::SteppedWorld::TimePoint SmacWorldStepper::actionDeadline(TimePoint published) const {
  return published + seconds(actionWaitS());
}

sim::EpisodeEnd SmacWorldStepper::endEpisode(bool won, TimePoint now) {
  sim::EpisodeEnd e;
  const int length = env_.episodeStep();
  e.episode = env_.episode();
  e.length = static_cast<uint32_t>(length);
  e.success = won;
  e.returns.assign(static_cast<size_t>(env_.numAgents()), env_.episodeReturn());
  e.missed_actions = episode_missed_;
  e.wall_time_s = std::chrono::duration<double>(now - episode_start_).count();
  e.sim_time_s = simTime();
  ++episodes_done_;
  if (won) ++wins_;
  sum_lengths_ += length;
  sum_sq_lengths_ += static_cast<double>(length) * length;
  episode_missed_ = 0;
  episode_start_ = now;
  return e;
}

sim::StepOutcome SmacWorldStepper::step(const std::vector<int>& actions, uint32_t missed,
                                        TimePoint now) {
  const int n = env_.numAgents();
  if (static_cast<int>(actions.size()) != n)
    throw std::invalid_argument("smac world: " + std::to_string(actions.size()) + " actions for " +
                                std::to_string(n) + " agents");
  for (int i = 0; i < n; ++i) {
    int a = actions[static_cast<size_t>(i)];
    if (a >= 0 && !(a < env_.numActions() && env_.availAction(i, a))) {
      ++unavailable_[static_cast<size_t>(i)];
      a = -1;
    }
    applied_[static_cast<size_t>(i)] = a < 0 ? defaultAction(i) : a;
  }
  episode_missed_ += missed;
  const smac::StepResult res = env_.step(applied_.data());
  ++total_steps_;
  sim::StepOutcome out;
  out.episode = env_.episode();
  out.step = static_cast<uint32_t>(env_.episodeStep());
  out.total_steps = total_steps_;
  out.sim_time_s = simTime();
  if (res.terminated || res.truncated) {
    out.ended = endEpisode(res.won, now);
    env_.reset();
  }
  return out;
}

std::optional<sim::EpisodeEnd> SmacWorldStepper::reset(TimePoint now) {
  std::optional<sim::EpisodeEnd> e;
  if (env_.episodeStep() > 0) e = endEpisode(false, now);
  env_.reset();
  return e;
}

sim::SteppedWorld::TimePoint SmacWorldStepper::nextStepAt(TimePoint started, TimePoint now) {
  if (period_s_ > 0) {
    next_tick_ += seconds(period_s_);
    if (next_tick_ <= now) next_tick_ = now;
    return next_tick_;
  }
  if (min_period_s_ > 0) return std::max(now, started + seconds(min_period_s_));
  return now;
}

std::string SmacWorldStepper::summaryJson(const sim::ActionGate::Counters& counters) const {
  const double n = static_cast<double>(episodes_done_);
  const double mean = n > 0 ? sum_lengths_ / n : 0.0;
  const double var = n > 1 ? (sum_sq_lengths_ - n * mean * mean) / (n - 1) : 0.0;
  std::ostringstream ci95;
  if (n > 1)
    ci95 << 1.96 * std::sqrt(std::max(var, 0.0) / n);
  else
    ci95 << "null";
  uint64_t missed = 0, rejected = 0, unauthenticated = 0, unavailable = 0;
  for (auto m : counters.missed) missed += m;
  for (auto m : counters.rejected) rejected += m;
  for (auto m : counters.unauthenticated) unauthenticated += m;
  for (auto m : unavailable_) unavailable += m;
  std::ostringstream os;
  os << "{\"task\": \"smac:" << env_.map().name << "\", \"robots\": " << env_.numAgents()
     << ", \"episodes\": " << episodes_done_ << ", \"mean_episode_length\": " << mean
     << ", \"episode_length_ci95\": " << ci95.str()
     << ", \"success_rate\": " << (n > 0 ? wins_ / n : 0.0) << ", \"total_steps\": " << total_steps_
     << ", \"missed_actions\": " << missed << ", \"rejected_actions\": " << rejected
     << ", \"unauthenticated_actions\": " << unauthenticated
     << ", \"unavailable_actions\": " << unavailable << "}";
  return os.str();
}

}  // namespace fcmnet::train
