#include "fcmnet/bridge/smac_markers.h"

#include <algorithm>
#include <sstream>

namespace fcmnet::bridge {
namespace {
visualization_msgs::Marker base(const std::string& frame, const ros::Time& stamp, const char* ns,
                                int id, int type) {
  visualization_msgs::Marker m;
  m.header.frame_id = frame;
  m.header.stamp = stamp;
  m.ns = ns;
  m.id = id;
  m.type = type;
  m.action = visualization_msgs::Marker::ADD;
  m.pose.orientation.w = 1.0;
  return m;
}

std_msgs::ColorRGBA rgba(float r, float g, float b, float a) {
  std_msgs::ColorRGBA c;
  c.r = r;
  c.g = g;
  c.b = b;
  c.a = a;
  return c;
}

geometry_msgs::Point at(const smac::Vec2& v, double z) {
  geometry_msgs::Point p;
  p.x = v.x;
  p.y = v.y;
  p.z = z;
  return p;
}

/// A horizontal bar above unit `u` at height z: `fraction` of its width `w`, left-aligned.
visualization_msgs::Marker bar(const std::string& frame, const ros::Time& stamp, const char* ns,
                               int u, const smac::Vec2& pos, double w, double z, double fraction,
                               const std_msgs::ColorRGBA& color) {
  visualization_msgs::Marker m = base(frame, stamp, ns, u, visualization_msgs::Marker::CUBE);
  const double f = std::clamp(fraction, 0.0, 1.0);
  m.pose.position = at(smac::Vec2(pos.x - w / 2 + f * w / 2, pos.y), z);
  m.scale.x = std::max(f * w, 1e-3);
  m.scale.y = 0.08;
  m.scale.z = 0.08;
  m.color = color;
  return m;
}
}  // namespace

visualization_msgs::MarkerArray smacMarkers(const smac::Env& env, uint64_t episodes_done,
                                            uint64_t wins, const std::string& frame,
                                            const ros::Time& stamp) {
  visualization_msgs::MarkerArray arr;
  visualization_msgs::Marker attacks =
      base(frame, stamp, "attacks", 0, visualization_msgs::Marker::LINE_LIST);
  attacks.scale.x = 0.05;
  for (int u = 0; u < env.numUnits(); ++u) {
    const smac::Unit& unit = env.unit(u);
    const smac::UnitType& type = env.typeOf(u);
    const double d = std::max(type.size, 0.1);
    const bool alive = unit.alive();
    visualization_msgs::Marker body =
        base(frame, stamp, alive ? "units" : "dead", u, visualization_msgs::Marker::CYLINDER);
    body.pose.position = at(unit.pos, alive ? 0.25 : 0.01);
    body.scale.x = d;
    body.scale.y = d;
    body.scale.z = alive ? 0.5 : 0.02;
    body.color = !alive      ? rgba(0.4f, 0.4f, 0.4f, 0.6f)
                 : unit.ally ? rgba(0.2f, 0.45f, 1.0f, 0.9f)
                             : rgba(1.0f, 0.25f, 0.2f, 0.9f);
    // A unit is drawn in one namespace at a time: delete it from the other.
    visualization_msgs::Marker other =
        base(frame, stamp, alive ? "dead" : "units", u, visualization_msgs::Marker::CYLINDER);
    other.action = visualization_msgs::Marker::DELETE;
    arr.markers.push_back(body);
    arr.markers.push_back(other);
    visualization_msgs::Marker health = bar(frame, stamp, "health", u, unit.pos, d, 0.65,
                                            unit.hp / type.hp, rgba(0.2f, 0.9f, 0.2f, 1.0f));
    visualization_msgs::Marker shield =
        bar(frame, stamp, "shield", u, unit.pos, d, 0.78,
            type.shield > 0 ? unit.shield / type.shield : 0.0, rgba(0.2f, 0.9f, 0.95f, 1.0f));
    if (!alive) health.action = visualization_msgs::Marker::DELETE;
    if (!alive || type.shield <= 0) shield.action = visualization_msgs::Marker::DELETE;
    arr.markers.push_back(health);
    arr.markers.push_back(shield);
    if (alive && unit.attacking && unit.target >= 0 && unit.target < env.numUnits()) {
      const std_msgs::ColorRGBA c =
          unit.ally ? rgba(0.5f, 0.7f, 1.0f, 0.9f) : rgba(1.0f, 0.6f, 0.3f, 0.9f);
      attacks.points.push_back(at(unit.pos, 0.4));
      attacks.points.push_back(at(env.unit(unit.target).pos, 0.4));
      attacks.colors.push_back(c);
      attacks.colors.push_back(c);
    }
  }
  // An empty LINE_LIST is not drawn by rviz but is valid: it clears the last step's lines.
  arr.markers.push_back(attacks);
  visualization_msgs::Marker text =
      base(frame, stamp, "status", 0, visualization_msgs::Marker::TEXT_VIEW_FACING);
  text.pose.position = at(smac::Vec2(env.map().width / 2.0, env.map().height + 1.0), 0.0);
  text.scale.z = 0.8;
  text.color = rgba(1.0f, 1.0f, 1.0f, 1.0f);
  std::ostringstream os;
  os << env.map().name << "  episode " << env.episode() << "  step " << env.episodeStep()
     << "  allies " << env.aliveAllies() << " vs " << env.aliveEnemies() << "  won " << wins << "/"
     << episodes_done;
  text.text = os.str();
  arr.markers.push_back(text);
  return arr;
}

}  // namespace fcmnet::bridge
