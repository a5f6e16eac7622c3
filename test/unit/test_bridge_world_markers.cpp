// The world's rviz markers (bridge::worldMarkers) from a plain snapshot, without a node: a sphere,
// a goal disc and a line to the goal per robot, the last reported step's messages (green when
// received, red when lost, none where a robot is first), and the status text.
#include <gtest/gtest.h>

#include <boost/make_shared.hpp>

#include <cmath>
#include <string>
#include <vector>

#include "fcmnet/bridge/world_markers.h"

namespace fcmnet::bridge {
namespace {

using visualization_msgs::Marker;
using visualization_msgs::MarkerArray;

sim::WorldSnapshot twoRobots() {
  sim::WorldSnapshot w;
  w.positions = {sim::Vec2(0.0, 0.0), sim::Vec2(1.0, 0.0)};
  w.goals = {sim::Vec2(0.5, 0.5), sim::Vec2(-0.25, 0.75)};
  w.robot_radius_m = 0.08;
  w.success_radius_m = 0.2;
  w.episode = 7;
  w.step = 3;
  w.episodes_done = 2;
  w.successes = 1;
  return w;
}

const Marker* find(const MarkerArray& a, const std::string& ns, int id) {
  for (const Marker& m : a.markers)
    if (m.ns == ns && m.id == id) return &m;
  return nullptr;
}

fcmnet::PolicyStep::ConstPtr report(int robot, std::vector<int16_t> pred,
                                    std::vector<uint8_t> status) {
  auto s = boost::make_shared<fcmnet::PolicyStep>();
  s->robot = static_cast<uint16_t>(robot);
  s->predecessor = std::move(pred);
  s->status = std::move(status);
  return s;
}

TEST(BridgeWorldMarkers, RobotsGoalsAndLinesToTheGoals) {
  const ros::Time stamp(12.5);
  const MarkerArray a = worldMarkers(twoRobots(), {}, "map", stamp);
  ASSERT_EQ(a.markers.size(), 3u * 2 + 2);  // per robot three, then the messages and the text
  for (const Marker& m : a.markers) {
    EXPECT_EQ(m.header.frame_id, "map");
    EXPECT_EQ(m.header.stamp, stamp);
  }
  const Marker* r1 = find(a, "robots", 1);
  ASSERT_NE(r1, nullptr);
  EXPECT_EQ(r1->type, Marker::SPHERE);
  EXPECT_EQ(r1->pose.position.x, 1.0);
  EXPECT_EQ(r1->scale.x, 0.16);  // the robot's diameter
  const Marker* g1 = find(a, "goals", 1);
  ASSERT_NE(g1, nullptr);
  EXPECT_EQ(g1->type, Marker::CYLINDER);
  EXPECT_EQ(g1->pose.position.x, -0.25);
  EXPECT_EQ(g1->pose.position.y, 0.75);
  EXPECT_EQ(g1->scale.x, 0.4);          // the success radius's diameter
  EXPECT_EQ(g1->color.r, r1->color.r);  // the robot's colour, half transparent
  EXPECT_EQ(g1->color.a, 0.5f);
  EXPECT_NE(
      find(a, "robots", 0)->color.r + find(a, "robots", 0)->color.g + find(a, "robots", 0)->color.b,
      r1->color.r + r1->color.g + r1->color.b);
  const Marker* line = find(a, "to_goal", 0);
  ASSERT_NE(line, nullptr);
  ASSERT_EQ(line->points.size(), 2u);
  EXPECT_EQ(line->points[0].x, 0.0);
  EXPECT_EQ(line->points[1].x, 0.5);
  EXPECT_EQ(line->points[1].y, 0.5);
  // A robot smaller than 5 cm is drawn 10 cm wide.
  sim::WorldSnapshot tiny = twoRobots();
  tiny.robot_radius_m = 0.01;
  EXPECT_EQ(find(worldMarkers(tiny, {}, "map", stamp), "robots", 0)->scale.x, 0.1);
}

TEST(BridgeWorldMarkers, TheStatusText) {
  const MarkerArray a = worldMarkers(twoRobots(), {}, "world", ros::Time(1.0));
  const Marker* text = find(a, "status", 0);
  ASSERT_NE(text, nullptr);
  EXPECT_EQ(text->type, Marker::TEXT_VIEW_FACING);
  EXPECT_EQ(text->text, "episode 7  step 3  done 2 (1 solved)");
}

TEST(BridgeWorldMarkers, MessagesOfTheLastReportedStep) {
  // Robot 1 received channel 1's message from robot 0 and was first on channel 0; robot 0 lost
  // channel 0's message from robot 1 at its deadline.
  const std::vector<fcmnet::PolicyStep::ConstPtr> reports{
      report(0, {1, -1}, {fcmnet::PolicyStep::LOST_DEADLINE, fcmnet::PolicyStep::FIRST}),
      report(1, {-1, 0}, {fcmnet::PolicyStep::FIRST, fcmnet::PolicyStep::RECEIVED})};
  const MarkerArray a = worldMarkers(twoRobots(), reports, "world", ros::Time(1.0));
  const Marker* links = find(a, "messages", 0);
  ASSERT_NE(links, nullptr);
  EXPECT_EQ(links->action, Marker::ADD);
  ASSERT_EQ(links->points.size(), 4u);
  ASSERT_EQ(links->colors.size(), 4u);
  // Robot 0's lost input: from robot 1 (x = 1) to robot 0 (x = 0), red.
  EXPECT_NEAR(links->points[0].x, 1.0, 1e-12);
  EXPECT_NEAR(links->points[1].x, 0.0, 1e-12);
  EXPECT_GT(links->colors[0].r, 0.9f);
  EXPECT_LT(links->colors[0].g, 0.5f);
  // Robot 1's received input: from robot 0 to robot 1, green.
  EXPECT_NEAR(links->points[2].x, 0.0, 1e-12);
  EXPECT_NEAR(links->points[3].x, 1.0, 1e-12);
  EXPECT_GT(links->colors[2].g, 0.8f);
  EXPECT_LT(links->colors[2].r, 0.5f);
  // Channel 0 a little beside the robots' line (each channel has its own offset).
  EXPECT_NE(links->points[0].y, 0.0);
  EXPECT_LT(std::fabs(links->points[0].y), 0.05);
  EXPECT_EQ(links->points[0].y, links->points[1].y);
}

TEST(BridgeWorldMarkers, NoMessagesDeletesTheLinks) {
  // No reports, a report of mismatched sizes, a predecessor outside the team: nothing to draw.
  const std::vector<fcmnet::PolicyStep::ConstPtr> reports{
      report(0, {1}, {fcmnet::PolicyStep::RECEIVED, fcmnet::PolicyStep::RECEIVED}),
      report(1, {5, -1}, {fcmnet::PolicyStep::RECEIVED, fcmnet::PolicyStep::RECEIVED})};
  for (const auto& r : {std::vector<fcmnet::PolicyStep::ConstPtr>{}, reports}) {
    const MarkerArray a = worldMarkers(twoRobots(), r, "world", ros::Time(1.0));
    const Marker* links = find(a, "messages", 0);
    ASSERT_NE(links, nullptr);
    EXPECT_TRUE(links->points.empty());
    EXPECT_EQ(links->action, Marker::DELETE);
  }
}

}  // namespace
}  // namespace fcmnet::bridge
