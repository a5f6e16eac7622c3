#pragma once
/// @file episode_summary.h
/// The keys of a JSON summary of episodes, the same for every command and node that reports
/// episodes (`fcmnet eval`, `fcmnet oracle`; world_node's summary uses the same names for what it
/// reports): docs/training.md, "Episode summaries".

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "fcmnet/sim/arena.h"

namespace fcmnet::tools {

/// The normal approximation's 95% half-width of the mean of `x`: 1.96 · the sample standard
/// deviation / sqrt(N); NaN (null in the JSON) for fewer than 2 values.
double ci95(const std::vector<double>& x);

/// Adds the arena's settings: robots, seed, preset, max_steps, success_radius_m,
/// goal_teleport_prob.
void addArenaSettings(nlohmann::ordered_json& j, const sim::ArenaOptions& arena, uint64_t seed);

/// Adds the statistics of episodes with these lengths (a time-out counts its max_steps), outcomes
/// and returns (each episode's summed mean-over-robots reward), one entry per episode:
/// episodes, mean_episode_length, episode_length_ci95, episode_length_std, min_episode_length,
/// max_episode_length, success_rate, success_rate_ci95, timeouts, mean_return, total_steps.
/// @throw std::invalid_argument for no episode or vectors of different sizes.
void addEpisodeStats(nlohmann::ordered_json& j, const std::vector<int>& lengths,
                     const std::vector<bool>& success, const std::vector<double>& returns);

}  // namespace fcmnet::tools
