// The SMAC world's rviz markers (smac_markers.h) and the observation check for a task's sizes
// (conversions.h validateObservation with obs_dim and num_actions).
#include <gtest/gtest.h>

#include <map>
#include <string>

#include "fcmnet/bridge/conversions.h"
#include "fcmnet/bridge/smac_markers.h"
#include "fcmnet/smac/data.h"

namespace fcmnet::bridge {
namespace {

const visualization_msgs::Marker* find(const visualization_msgs::MarkerArray& a,
                                       const std::string& ns, int id) {
  for (const auto& m : a.markers)
    if (m.ns == ns && m.id == id) return &m;
  return nullptr;
}

TEST(SmacMarkers, UnitsHealthShieldsDeathsAndStatus) {
  const smac::UnitCatalog units = smac::loadUnits("config/smac/units.json");
  const smac::MapSpec map = smac::loadMap(smac::mapPath("config/smac", "3s_vs_3z"), units);
  smac::Env env(map, units, 0);
  const int n = env.numUnits();  // 3 stalkers, 3 zealots: every unit has shields
  const smac::UnitType& stalker = env.typeOf(0);
  env.setHealth(0, stalker.hp / 2, stalker.shield / 4);
  env.setHealth(4, 0, 0);  // enemy 1 dead
  const auto arr = smacMarkers(env, 5, 2, "world", ros::Time(3));
  const auto* body0 = find(arr, "units", 0);
  ASSERT_NE(body0, nullptr);
  EXPECT_EQ(body0->action, visualization_msgs::Marker::ADD);
  EXPECT_EQ(body0->header.frame_id, "world");
  EXPECT_DOUBLE_EQ(body0->pose.position.x, env.unit(0).pos.x);
  EXPECT_DOUBLE_EQ(body0->scale.x, stalker.size);
  EXPECT_GT(body0->color.b, body0->color.r);  // an ally: blue
  const auto* enemy = find(arr, "units", 3);
  ASSERT_NE(enemy, nullptr);
  EXPECT_GT(enemy->color.r, enemy->color.b);  // an enemy: red
  // Bars: the fraction left of the unit's width (its size).
  EXPECT_NEAR(find(arr, "health", 0)->scale.x, stalker.size / 2, 1e-9);
  EXPECT_NEAR(find(arr, "shield", 0)->scale.x, stalker.size / 4, 1e-9);
  EXPECT_NEAR(find(arr, "health", 1)->scale.x, stalker.size, 1e-9);
  // The dead enemy: a disc in "dead", deleted from "units", no bars.
  ASSERT_NE(find(arr, "dead", 4), nullptr);
  EXPECT_EQ(find(arr, "dead", 4)->action, visualization_msgs::Marker::ADD);
  EXPECT_EQ(find(arr, "units", 4)->action, visualization_msgs::Marker::DELETE);
  EXPECT_EQ(find(arr, "health", 4)->action, visualization_msgs::Marker::DELETE);
  EXPECT_EQ(find(arr, "dead", 0)->action, visualization_msgs::Marker::DELETE);
  // No one attacks at the start: the attack lines are empty.
  ASSERT_NE(find(arr, "attacks", 0), nullptr);
  EXPECT_TRUE(find(arr, "attacks", 0)->points.empty());
  const auto* text = find(arr, "status", 0);
  ASSERT_NE(text, nullptr);
  EXPECT_NE(text->text.find("won 2/5"), std::string::npos) << text->text;
  EXPECT_NE(text->text.find("allies 3 vs 2"), std::string::npos) << text->text;
  EXPECT_EQ(arr.markers.size(), size_t(4 * n + 2));
}

TEST(SmacMarkers, MarinesHaveNoShieldBar) {
  const smac::UnitCatalog units = smac::loadUnits("config/smac/units.json");
  smac::Env env(smac::loadMap(smac::mapPath("config/smac", "3m"), units), units, 0);
  const auto arr = smacMarkers(env, 0, 0, "world", ros::Time(0));
  EXPECT_EQ(find(arr, "shield", 0)->action, visualization_msgs::Marker::DELETE);
}

TEST(SmacObservationCheck, SizesAndMaskOfTheTask) {
  fcmnet::Observation m;
  m.robot = 1;
  m.robots = 3;
  m.data.assign(30, 0.f);
  EXPECT_EQ(validateObservation(m, 3, 1, 30, 9), "");  // no mask: every action
  m.avail_actions = {0, 1, 1, 1, 1, 1, 0, 0, 1};
  EXPECT_EQ(validateObservation(m, 3, 1, 30, 9), "");
  m.avail_actions.resize(8);
  EXPECT_NE(validateObservation(m, 3, 1, 30, 9).find("avail_actions has 8"), std::string::npos);
  m.avail_actions.assign(9, 0);
  EXPECT_NE(validateObservation(m, 3, 1, 30, 9).find("no action"), std::string::npos);
  m.avail_actions[2] = 2;
  EXPECT_NE(validateObservation(m, 3, 1, 30, 9).find("not 0 or 1"), std::string::npos);
  m.avail_actions.clear();
  m.data.resize(29);
  EXPECT_NE(validateObservation(m, 3, 1, 30, 9).find("29 floats"), std::string::npos);
}

}  // namespace
}  // namespace fcmnet::bridge
