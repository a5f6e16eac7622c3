#include "fcmnet/bridge/world_markers.h"

#include <algorithm>
#include <sstream>

#include "fcmnet/bridge/conversions.h"

namespace fcmnet::bridge {

namespace {
geometry_msgs::Point point(const Eigen::Vector2d& v) {
  geometry_msgs::Point p;
  p.x = v.x();
  p.y = v.y();
  return p;
}

/// Robot i's messages of its last reported step, appended to `links`.
void addLinks(const sim::WorldSnapshot& world, int i, const fcmnet::PolicyStep& s,
              visualization_msgs::Marker& links) {
  const int n = static_cast<int>(world.positions.size());
  if (s.status.size() != s.predecessor.size()) return;
  for (size_t k = 0; k < s.status.size(); ++k) {
    const int from = s.predecessor[k];
    if (from < 0 || from >= n || s.status[k] == fcmnet::PolicyStep::FIRST) continue;
    const Eigen::Vector2d a = world.positions[from], b = world.positions[i];
    const Eigen::Vector2d d = b - a;
    const double len = d.norm();
    if (len < 1e-9) continue;
    // Offset a little per channel so the chains can be told apart.
    const Eigen::Vector2d off =
        Eigen::Vector2d(-d.y(), d.x()) / len * 0.008 * (static_cast<double>(k) - 0.5 * n);
    std_msgs::ColorRGBA c;
    const bool ok = s.status[k] == fcmnet::PolicyStep::RECEIVED;
    c.r = ok ? 0.2f : 1.0f;
    c.g = ok ? 0.9f : 0.15f;
    c.b = 0.2f;
    c.a = ok ? 0.45f : 0.9f;
    links.points.push_back(point(a + off));
    links.points.push_back(point(b + off));
    links.colors.push_back(c);
    links.colors.push_back(c);
  }
}
}  // namespace

visualization_msgs::MarkerArray worldMarkers(
    const sim::WorldSnapshot& world, const std::vector<fcmnet::PolicyStep::ConstPtr>& reports,
    const std::string& frame, const ros::Time& stamp) {
  visualization_msgs::MarkerArray arr;
  const int n = static_cast<int>(world.positions.size());
  for (int i = 0; i < n; ++i) {
    visualization_msgs::Marker robot;
    robot.header.frame_id = frame;
    robot.header.stamp = stamp;
    robot.ns = "robots";
    robot.id = i;
    robot.type = visualization_msgs::Marker::SPHERE;
    robot.action = visualization_msgs::Marker::ADD;
    robot.pose.position.x = world.positions[i].x();
    robot.pose.position.y = world.positions[i].y();
    robot.pose.orientation.w = 1.0;
    const double d = 2.0 * std::max(world.robot_radius_m, 0.05);
    robot.scale.x = robot.scale.y = robot.scale.z = d;
    robot.color = robotColor(i, n);
    arr.markers.push_back(robot);

    visualization_msgs::Marker goal = robot;
    goal.ns = "goals";
    goal.type = visualization_msgs::Marker::CYLINDER;
    goal.pose.position.x = world.goals[i].x();
    goal.pose.position.y = world.goals[i].y();
    goal.scale.x = goal.scale.y = 2.0 * world.success_radius_m;
    goal.scale.z = 0.01;
    goal.color.a = 0.5;
    arr.markers.push_back(goal);

    visualization_msgs::Marker line = robot;
    line.ns = "to_goal";
    line.type = visualization_msgs::Marker::LINE_LIST;
    line.pose = geometry_msgs::Pose();
    line.pose.orientation.w = 1.0;
    line.scale.x = 0.005;
    line.scale.y = line.scale.z = 0.0;
    line.color.a = 0.35;
    line.points = {point(world.positions[i]), point(world.goals[i])};
    arr.markers.push_back(line);
  }
  visualization_msgs::Marker links;
  links.header.frame_id = frame;
  links.header.stamp = stamp;
  links.ns = "messages";
  links.id = 0;
  links.type = visualization_msgs::Marker::LINE_LIST;
  links.pose.orientation.w = 1.0;
  links.scale.x = 0.006;
  for (int i = 0; i < n && i < static_cast<int>(reports.size()); ++i)
    if (reports[i]) addLinks(world, i, *reports[i], links);
  if (links.points.empty()) links.action = visualization_msgs::Marker::DELETE;
  arr.markers.push_back(links);

  visualization_msgs::Marker text;
  text.header.frame_id = frame;
  text.header.stamp = stamp;
  text.ns = "status";
  text.id = 0;
  text.type = visualization_msgs::Marker::TEXT_VIEW_FACING;
  text.pose.position.x = 0.0;
  text.pose.position.y = 1.25;
  text.pose.orientation.w = 1.0;
  text.scale.z = 0.1;
  text.color.r = text.color.g = text.color.b = text.color.a = 1.0;
  std::ostringstream os;
  os << "episode " << world.episode << "  step " << world.step << "  done " << world.episodes_done
     << " (" << world.successes << " solved)";
  text.text = os.str();
  arr.markers.push_back(text);
  return arr;
}

}  // namespace fcmnet::bridge
