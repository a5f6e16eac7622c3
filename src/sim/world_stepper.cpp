#include "fcmnet/sim/world_stepper.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace fcmnet::sim {

namespace {
WorldStepper::Clock::duration seconds(double s) {
  return std::chrono::duration_cast<WorldStepper::Clock::duration>(
      std::chrono::duration<double>(s));
}

void checkNonNegative(const char* field, double v) {
  if (!(v >= 0.0) || !std::isfinite(v)) {
    std::ostringstream os;
    os << "world stepper: " << field << " = " << v << " must be finite and >= 0";
    throw std::invalid_argument(os.str());
  }
}
}  // namespace

ActionGate::ActionGate(int robots, int num_actions)
    : n_(robots), A_(num_actions), actions_(static_cast<size_t>(std::max(robots, 0)), -1) {
  if (robots < 1)
    throw std::invalid_argument("action gate: a team of " + std::to_string(robots) +
                                " robots (at least 1)");
  if (num_actions < 1)
    throw std::invalid_argument("action gate: " + std::to_string(num_actions) +
                                " actions (at least 1)");
  counters_.missed.assign(actions_.size(), 0);
  counters_.rejected.assign(actions_.size(), 0);
  counters_.unauthenticated.assign(actions_.size(), 0);
  counters_.other_run.assign(actions_.size(), 0);
  counters_.future.assign(actions_.size(), 0);
}

void ActionGate::open(uint64_t episode, uint32_t step) {
  open_ = true;
  episode_ = episode;
  step_ = step;
  deadline_ = TimePoint::max();
  std::fill(actions_.begin(), actions_.end(), -1);
  received_ = 0;
}

uint32_t ActionGate::close(std::vector<int>& actions, int missing) {
  if (!open_) throw std::logic_error("action gate: closed with no step open");
  actions.assign(actions_.size(), missing);
  uint32_t missed = 0;
  for (size_t i = 0; i < actions_.size(); ++i) {
    if (actions_[i] >= 0) {
      actions[i] = actions_[i];
    } else {
      ++counters_.missed[i];
      ++missed;
    }
  }
  open_ = false;
  return missed;
}

WorldStepper::WorldStepper(const WorldStepperOptions& options)
    : opt_(options),
      arena_(options.arena, options.seed),
      returns_(static_cast<size_t>(options.arena.num_agents), 0.0) {
  checkNonNegative("rate_hz", opt_.rate_hz);
  checkNonNegative("max_rate_hz", opt_.max_rate_hz);
  checkNonNegative("deadline_s", opt_.deadline_s);
  period_s_ = opt_.rate_hz > 0 ? 1.0 / opt_.rate_hz : 0.0;
  min_period_s_ = opt_.max_rate_hz > 0 ? 1.0 / opt_.max_rate_hz : 0.0;
}

void WorldStepper::start(TimePoint now) {
  episode_start_ = now;
  next_tick_ = now;
}

WorldStepper::TimePoint WorldStepper::actionDeadline(TimePoint published) const {
  return published + seconds(actionWaitS());
}

EpisodeEnd WorldStepper::endEpisode(bool success, TimePoint now) {
  EpisodeEnd e;
  const int length = arena_.stepCount();
  e.episode = arena_.episode();
  e.length = static_cast<uint32_t>(length);
  e.success = success;
  e.returns = returns_;
  e.missed_actions = episode_missed_;
  e.wall_time_s = std::chrono::duration<double>(now - episode_start_).count();
  e.sim_time_s = simTime();
  ++episodes_done_;
  if (success) ++successes_;
  sum_lengths_ += length;
  sum_sq_lengths_ += static_cast<double>(length) * length;
  std::fill(returns_.begin(), returns_.end(), 0.0);
  episode_missed_ = 0;
  episode_start_ = now;
  return e;
}

StepOutcome WorldStepper::step(const std::vector<int>& actions, uint32_t missed, TimePoint now) {
  if (static_cast<int>(actions.size()) != arena_.numAgents())
    throw std::invalid_argument("world stepper: " + std::to_string(actions.size()) +
                                " actions for " + std::to_string(arena_.numAgents()) + " robots");
  episode_missed_ += missed;
  const StepResult res = arena_.step(actions.data());
  ++total_steps_;
  for (size_t i = 0; i < returns_.size(); ++i) returns_[i] += arena_.rewards()[i];
  StepOutcome out;
  out.episode = arena_.episode();
  out.step = static_cast<uint32_t>(arena_.stepCount());
  out.total_steps = total_steps_;
  out.sim_time_s = simTime();
  if (res.done) {
    out.ended = endEpisode(res.success, now);
    arena_.reset();
  }
  return out;
}

std::optional<EpisodeEnd> WorldStepper::reset(TimePoint now) {
  std::optional<EpisodeEnd> e;
  if (arena_.stepCount() > 0) e = endEpisode(false, now);
  arena_.reset();
  return e;
}

WorldStepper::TimePoint WorldStepper::nextStepAt(TimePoint started, TimePoint now) {
  if (period_s_ > 0) {
    next_tick_ += seconds(period_s_);
    if (next_tick_ <= now) next_tick_ = now;  // behind: the ticks count from now
    return next_tick_;
  }
  if (min_period_s_ > 0) return std::max(now, started + seconds(min_period_s_));
  return now;
}

WorldSnapshot WorldStepper::snapshot() const {
  WorldSnapshot s;
  const int n = arena_.numAgents();
  s.positions.reserve(static_cast<size_t>(n));
  s.goals.reserve(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    s.positions.push_back(arena_.position(i));
    s.goals.push_back(arena_.goal(i));
  }
  s.robot_radius_m = opt_.arena.robot_radius_m;
  s.success_radius_m = opt_.arena.success_radius_m;
  s.episode = arena_.episode();
  s.step = arena_.stepCount();
  s.episodes_done = episodes_done_;
  s.successes = successes_;
  return s;
}

std::string WorldStepper::summaryJson(const ActionGate::Counters& counters) const {
  std::ostringstream os;
  const double n = static_cast<double>(episodes_done_);
  const double mean = n > 0 ? sum_lengths_ / n : 0.0;
  const double var = n > 1 ? (sum_sq_lengths_ - n * mean * mean) / (n - 1) : 0.0;
  // The keys of docs/training.md, "Episode summaries" (as `fcmnet eval` and `fcmnet oracle`).
  std::ostringstream ci95;  // null without two episodes, as theirs
  if (n > 1)
    ci95 << 1.96 * std::sqrt(std::max(var, 0.0) / n);
  else
    ci95 << "null";
  uint64_t missed = 0, rejected = 0, unauthenticated = 0;
  for (auto m : counters.missed) missed += m;
  for (auto m : counters.rejected) rejected += m;
  for (auto m : counters.unauthenticated) unauthenticated += m;
  os << "{\"robots\": " << arena_.numAgents() << ", \"episodes\": " << episodes_done_
     << ", \"mean_episode_length\": " << mean << ", \"episode_length_ci95\": " << ci95.str()
     << ", \"success_rate\": " << (n > 0 ? successes_ / n : 0.0)
     << ", \"total_steps\": " << total_steps_ << ", \"missed_actions\": " << missed
     << ", \"rejected_actions\": " << rejected
     << ", \"unauthenticated_actions\": " << unauthenticated << "}";
  return os.str();
}

}  // namespace fcmnet::sim
