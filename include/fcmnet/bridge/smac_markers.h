#pragma once
/// @file smac_markers.h
/// The world node's rviz markers of a SMAC world (~task smac): a cylinder per live unit (allies
/// blue, enemies red; its size the unit's), a health bar (green) and, for units with shields, a
/// shield bar (cyan) above it, each the fraction left of its maximum; a line from each unit that
/// attacks this tick to its target; a grey disc where a unit died; a status text (map, episode,
/// step, wins). Built from the engine's state alone: needs no node; tested in
/// test/unit/test_bridge_smac_markers.cpp.

#include <ros/time.h>
#include <visualization_msgs/MarkerArray.h>

#include <cstdint>
#include <string>

#include "fcmnet/smac/env.h"

namespace fcmnet::bridge {

/// Marker namespaces: "units", "health", "shield", "attacks", "dead", "status". Ids: the unit
/// index (allies first, then enemies; attacks: one LINE_LIST, id 0).
visualization_msgs::MarkerArray smacMarkers(const smac::Env& env, uint64_t episodes_done,
                                            uint64_t wins, const std::string& frame,
                                            const ros::Time& stamp);

}  // namespace fcmnet::bridge
