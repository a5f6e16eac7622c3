#pragma once
/// @file orca.h
/// Collision avoidance of the micromanagement engine: ORCA (optimal reciprocal collision
/// avoidance, van den Berg et al. 2011) as SMAClite runs it. ROS-free.
///
/// The algorithm is RVO2's (`Agent::computeNewVelocity` with `linearProgram1/2/3`, the library
/// that SMAClite's C++ path binds and its numpy path ports: smaclite/env/rvo2/rvo2.py), written
/// anew in double precision. What SMAClite's default (numpy) path chooses on top of RVO2, and we
/// follow:
/// - a unit whose preferred velocity is zero keeps velocity zero (it is never pushed aside);
/// - the neighbours of a unit are the units of its plane whose centres are within
///   max_radius + own radius (max_radius: the largest unit radius of the map), i.e. the units it
///   may touch; each takes half the avoidance if it is moving, all of it if it stands still;
/// - time horizons of 1 s for units and obstacles, and the collision case's cut-off at the tick
///   (1/16 s);
/// - obstacles are the axis-aligned rectangles of non-walkable terrain cells
///   (static_obstacle.py: StaticObstacle.from_terrain), counter-clockwise, all corners convex,
///   for ground units only.
/// Where SMAClite's numpy port departs from RVO2 (it lists every obstacle instead of the edges in
/// range, unsorted, and a few slips such as `np.array(-d[1], d[0])`), we do what RVO2 does: the
/// obstacle edges that face the unit within timeHorizonObst * maxSpeed + radius, nearest first,
/// and the neighbours nearest first.
///
/// Allocation-free after construction: the constraint lines live in buffers sized for every
/// obstacle edge and `max_neighbours` units.

#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

namespace fcmnet::smac {

struct MapSpec;

/// A planar vector (world units, or units/s).
struct Vec2 {
  double x = 0, y = 0;
  Vec2() = default;
  Vec2(double x_, double y_) : x(x_), y(y_) {}
  Vec2 operator+(Vec2 o) const { return {x + o.x, y + o.y}; }
  Vec2 operator-(Vec2 o) const { return {x - o.x, y - o.y}; }
  Vec2 operator-() const { return {-x, -y}; }
  Vec2 operator*(double s) const { return {x * s, y * s}; }
  Vec2 operator/(double s) const { return {x / s, y / s}; }
  Vec2& operator+=(Vec2 o) {
    x += o.x;
    y += o.y;
    return *this;
  }
  bool operator==(Vec2 o) const { return x == o.x && y == o.y; }
  bool isZero() const { return x == 0.0 && y == 0.0; }
};
inline Vec2 operator*(double s, Vec2 v) {
  return v * s;
}
inline double dot(Vec2 a, Vec2 b) {
  return a.x * b.x + a.y * b.y;
}
/// The 2-D cross product a.x b.y - a.y b.x.
inline double det(Vec2 a, Vec2 b) {
  return a.x * b.y - a.y * b.x;
}
inline double absSq(Vec2 v) {
  return dot(v, v);
}
inline double norm(Vec2 v) {
  return std::sqrt(absSq(v));
}

/// An axis-aligned rectangle of terrain cells [x, x+w) x [y, y+h).
struct Rect {
  int x = 0, y = 0, w = 0, h = 0;
};
/// The non-walkable cells of `map` as rectangles, by SMAClite's greedy scan
/// (static_obstacle.py: StaticObstacle.from_terrain): row by row from y = 0, each unvisited
/// blocked cell starts a rectangle that grows east while cells are blocked, then north while the
/// whole row span is blocked. Rectangles may overlap (as in SMAClite).
std::vector<Rect> terrainRectangles(const MapSpec& map);

/// One obstacle vertex (RVO2's Obstacle): the edge from `point` to vertices[next].point has
/// direction `unit_dir`; polygons are counter-clockwise, so their outside is on each edge's right.
struct ObstacleVertex {
  Vec2 point, unit_dir;
  int next = 0, prev = 0;
};
/// Each rectangle as four vertices (x, y), (x+w, y), (x+w, y+h), (x, y+h).
std::vector<ObstacleVertex> obstacleVertices(const std::vector<Rect>& rects);

/// A half-plane of admissible velocities: the side left of `direction` through `point`.
struct OrcaLine {
  Vec2 point, direction;
};

/// The unit whose velocity is computed.
struct OrcaAgent {
  Vec2 pos, vel, pref_vel;
  double radius = 0, max_speed = 0;
  bool avoid_obstacles = true;  ///< ground units
};
/// One neighbour of it.
struct OrcaNeighbour {
  Vec2 pos, vel;
  double radius = 0;
  bool moving = false;  ///< its preferred velocity is non-zero (it then takes half the avoidance)
};

/// ORCA with fixed obstacles and preallocated scratch space.
class Orca {
 public:
  /// `time_step`: the simulation tick [s] (the collision case avoids overlap within it).
  Orca(std::vector<ObstacleVertex> obstacles, int max_neighbours, double time_horizon,
       double time_horizon_obst, double time_step);

  /// The collision-free velocity closest to `self.pref_vel` (at most max_speed), given its
  /// neighbours `nb[0..n)` (nearest first; n <= max_neighbours). Zero pref_vel returns zero.
  Vec2 newVelocity(const OrcaAgent& self, const OrcaNeighbour* nb, int n);

  const std::vector<ObstacleVertex>& obstacles() const { return obstacles_; }

 private:
  void addObstacleLines(const OrcaAgent& self);
  std::vector<ObstacleVertex> obstacles_;
  int max_neighbours_;
  double inv_tau_, inv_tau_obst_, inv_dt_;
  std::vector<OrcaLine> lines_, proj_;
  std::vector<std::pair<double, int>> obst_nb_;  ///< (squared distance, vertex), nearest first
};

}  // namespace fcmnet::smac
