#include "episode_summary.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace fcmnet::tools {

double ci95(const std::vector<double>& x) {
  if (x.size() < 2) return std::numeric_limits<double>::quiet_NaN();
  double m = 0;
  for (double v : x) m += v;
  m /= double(x.size());
  double s = 0;
  for (double v : x) s += (v - m) * (v - m);
  return 1.96 * std::sqrt(s / double(x.size() - 1) / double(x.size()));
}

void addArenaSettings(nlohmann::ordered_json& j, const sim::ArenaOptions& arena, uint64_t seed) {
  j["robots"] = arena.num_agents;
  j["seed"] = seed;
  j["preset"] = arena.preset;
  j["max_steps"] = arena.max_steps;
  j["success_radius_m"] = arena.success_radius_m;
  j["goal_teleport_prob"] = arena.goal_teleport_prob;
}

void addEpisodeStats(nlohmann::ordered_json& j, const std::vector<int>& lengths,
                     const std::vector<bool>& success, const std::vector<double>& returns) {
  if (lengths.empty() || success.size() != lengths.size() || returns.size() != lengths.size())
    throw std::invalid_argument("episode summary: " + std::to_string(lengths.size()) +
                                " lengths, " + std::to_string(success.size()) + " outcomes and " +
                                std::to_string(returns.size()) + " returns");
  const double N = double(lengths.size());
  std::vector<double> len(lengths.begin(), lengths.end()), solved;
  double sum = 0, successes = 0, ret = 0;
  int64_t steps = 0;
  for (size_t e = 0; e < lengths.size(); ++e) {
    sum += len[e];
    steps += lengths[e];
    successes += success[e] ? 1.0 : 0.0;
    solved.push_back(success[e] ? 1.0 : 0.0);
    ret += returns[e];
  }
  const double mean = sum / N;
  double var = 0;
  for (double v : len) var += (v - mean) * (v - mean);
  j["episodes"] = lengths.size();
  j["mean_episode_length"] = mean;
  j["episode_length_ci95"] = ci95(len);
  j["episode_length_std"] =
      lengths.size() > 1 ? std::sqrt(var / (N - 1)) : std::numeric_limits<double>::quiet_NaN();
  j["min_episode_length"] = *std::min_element(lengths.begin(), lengths.end());
  j["max_episode_length"] = *std::max_element(lengths.begin(), lengths.end());
  j["success_rate"] = successes / N;
  j["success_rate_ci95"] = ci95(solved);
  j["timeouts"] = lengths.size() - size_t(successes);
  j["mean_return"] = ret / N;
  j["total_steps"] = steps;
}

}  // namespace fcmnet::tools
