#include "fcmnet/smac/orca.h"

#include <algorithm>
#include <limits>

#include "fcmnet/smac/data.h"

namespace fcmnet::smac {

namespace {

constexpr double kEpsilon = 1e-5;  // RVO2's RVO_EPSILON
constexpr double kInf = std::numeric_limits<double>::infinity();

Vec2 normalize(Vec2 v) {
  const double n = norm(v);
  return n > 0 ? v / n : Vec2(1, 0);
}

/// > 0 when c lies left of the line through a and b (RVO2 leftOf).
double leftOf(Vec2 a, Vec2 b, Vec2 c) {
  return det(a - c, b - a);
}

double distSqPointSegment(Vec2 a, Vec2 b, Vec2 c) {
  const double r = dot(c - a, b - a) / absSq(b - a);
  if (r < 0) return absSq(c - a);
  if (r > 1) return absSq(c - b);
  return absSq(c - (a + r * (b - a)));
}

/// The best point on line `no` subject to lines [0, no) and the speed circle (RVO2
/// linearProgram1). False when infeasible.
bool linearProgram1(const OrcaLine* lines, int no, double radius, Vec2 opt, bool direction_opt,
                    Vec2& result) {
  const OrcaLine& line = lines[no];
  const double dp = dot(line.point, line.direction);
  const double discriminant = dp * dp + radius * radius - absSq(line.point);
  if (discriminant < 0) return false;  // the speed circle misses the line
  const double sq = std::sqrt(discriminant);
  double t_left = -dp - sq, t_right = -dp + sq;
  for (int i = 0; i < no; ++i) {
    const double denominator = det(line.direction, lines[i].direction);
    const double numerator = det(lines[i].direction, line.point - lines[i].point);
    if (std::fabs(denominator) <= kEpsilon) {  // (almost) parallel
      if (numerator < 0) return false;
      continue;
    }
    const double t = numerator / denominator;
    if (denominator >= 0)
      t_right = std::min(t_right, t);
    else
      t_left = std::max(t_left, t);
    if (t_left > t_right) return false;
  }
  if (direction_opt) {
    result = line.point + (dot(opt, line.direction) > 0 ? t_right : t_left) * line.direction;
  } else {
    const double t = dot(line.direction, opt - line.point);
    result = line.point + std::clamp(t, t_left, t_right) * line.direction;
  }
  return true;
}

/// The velocity closest to `opt` (or furthest along it when direction_opt) within the speed
/// circle and every half-plane (RVO2 linearProgram2). Returns the number of lines satisfied
/// before the first infeasible one (n when all are).
int linearProgram2(const OrcaLine* lines, int n, double radius, Vec2 opt, bool direction_opt,
                   Vec2& result) {
  if (direction_opt)
    result = opt * radius;
  else if (absSq(opt) > radius * radius)
    result = normalize(opt) * radius;
  else
    result = opt;
  for (int i = 0; i < n; ++i) {
    if (det(lines[i].direction, lines[i].point - result) > 0) {
      const Vec2 kept = result;
      if (!linearProgram1(lines, i, radius, opt, direction_opt, result)) {
        result = kept;
        return i;
      }
    }
  }
  return n;
}

/// When the constraints cannot all hold: the velocity that violates the unit lines the least,
/// keeping the obstacle lines hard (RVO2 linearProgram3). `proj` is scratch.
void linearProgram3(const std::vector<OrcaLine>& lines, int num_obst, int begin, double radius,
                    std::vector<OrcaLine>& proj, Vec2& result) {
  double distance = 0;
  const int n = int(lines.size());
  for (int i = begin; i < n; ++i) {
    if (det(lines[i].direction, lines[i].point - result) <= distance) continue;
    proj.assign(lines.begin(), lines.begin() + num_obst);
    for (int j = num_obst; j < i; ++j) {
      OrcaLine line;
      const double determinant = det(lines[i].direction, lines[j].direction);
      if (std::fabs(determinant) <= kEpsilon) {
        if (dot(lines[i].direction, lines[j].direction) > 0) continue;  // same direction
        line.point = 0.5 * (lines[i].point + lines[j].point);
      } else {
        line.point = lines[i].point +
                     (det(lines[j].direction, lines[i].point - lines[j].point) / determinant) *
                         lines[i].direction;
      }
      line.direction = normalize(lines[j].direction - lines[i].direction);
      proj.push_back(line);
    }
    const Vec2 kept = result;
    const Vec2 opt(-lines[i].direction.y, lines[i].direction.x);
    if (linearProgram2(proj.data(), int(proj.size()), radius, opt, true, result) < int(proj.size()))
      result = kept;  // only by rounding: keep the previous result
    distance = det(lines[i].direction, lines[i].point - result);
  }
}

}  // namespace

std::vector<Rect> terrainRectangles(const MapSpec& map) {
  const int w = map.width, h = map.height;
  std::vector<uint8_t> visited(size_t(w) * h, 0);
  std::vector<Rect> rects;
  auto blocked = [&](int x, int y) { return !map.walkable[size_t(y) * w + x]; };
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (visited[size_t(y) * w + x]) continue;
      visited[size_t(y) * w + x] = 1;
      if (!blocked(x, y)) continue;
      int x_end = x + 1;
      for (int x2 = x + 1; x2 < w && blocked(x2, y); ++x2) {
        x_end = x2 + 1;
        visited[size_t(y) * w + x2] = 1;
      }
      int y_end = y + 1;
      for (int y2 = y + 1; y2 < h; ++y2) {
        bool all = true;
        for (int x2 = x; x2 < x_end && all; ++x2) all = blocked(x2, y2);
        if (!all) break;
        y_end = y2 + 1;
        for (int x2 = x; x2 < x_end; ++x2) visited[size_t(y2) * w + x2] = 1;
      }
      rects.push_back({x, y, x_end - x, y_end - y});
    }
  }
  return rects;
}

std::vector<ObstacleVertex> obstacleVertices(const std::vector<Rect>& rects) {
  std::vector<ObstacleVertex> v;
  v.reserve(rects.size() * 4);
  for (const Rect& r : rects) {
    const int base = int(v.size());
    const Vec2 p[4] = {{double(r.x), double(r.y)},
                       {double(r.x + r.w), double(r.y)},
                       {double(r.x + r.w), double(r.y + r.h)},
                       {double(r.x), double(r.y + r.h)}};
    const Vec2 d[4] = {{1, 0}, {0, 1}, {-1, 0}, {0, -1}};  // east, north, west, south
    for (int k = 0; k < 4; ++k) {
      ObstacleVertex o;
      o.point = p[k];
      o.unit_dir = d[k];
      o.next = base + (k + 1) % 4;
      o.prev = base + (k + 3) % 4;
      v.push_back(o);
    }
  }
  return v;
}

Orca::Orca(std::vector<ObstacleVertex> obstacles, int max_neighbours, double time_horizon,
           double time_horizon_obst, double time_step)
    : obstacles_(std::move(obstacles)),
      max_neighbours_(max_neighbours),
      inv_tau_(1.0 / time_horizon),
      inv_tau_obst_(1.0 / time_horizon_obst),
      inv_dt_(1.0 / time_step) {
  const size_t cap = obstacles_.size() + size_t(std::max(max_neighbours, 0)) + 1;
  lines_.reserve(cap);
  proj_.reserve(cap);
  obst_nb_.reserve(obstacles_.size() + 1);
}

void Orca::addObstacleLines(const OrcaAgent& self) {
  // The edges facing the unit within reach, nearest first (RVO2 computeObstacleNeighbors with
  // range timeHorizonObst * maxSpeed + radius; insertion keeps equal distances in edge order).
  const double range = self.max_speed / inv_tau_obst_ + self.radius;
  const double range_sq = range * range;
  obst_nb_.clear();
  for (int i = 0; i < int(obstacles_.size()); ++i) {
    const ObstacleVertex& o1 = obstacles_[size_t(i)];
    const ObstacleVertex& o2 = obstacles_[size_t(o1.next)];
    if (leftOf(o1.point, o2.point, self.pos) >= 0) continue;  // inside or on the edge's line
    const double d = distSqPointSegment(o1.point, o2.point, self.pos);
    if (d >= range_sq) continue;
    obst_nb_.emplace_back(d, i);
    for (size_t k = obst_nb_.size() - 1; k > 0 && obst_nb_[k].first < obst_nb_[k - 1].first; --k)
      std::swap(obst_nb_[k], obst_nb_[k - 1]);
  }

  const double inv = inv_tau_obst_;
  const double radius = self.radius, radius_sq = radius * radius;
  for (const auto& entry : obst_nb_) {
    const ObstacleVertex* ob1 = &obstacles_[size_t(entry.second)];
    const ObstacleVertex* ob2 = &obstacles_[size_t(ob1->next)];
    const Vec2 rel1 = ob1->point - self.pos, rel2 = ob2->point - self.pos;

    // Already covered by an earlier obstacle line?
    bool covered = false;
    for (const OrcaLine& l : lines_) {
      if (det(inv * rel1 - l.point, l.direction) - inv * radius >= -kEpsilon &&
          det(inv * rel2 - l.point, l.direction) - inv * radius >= -kEpsilon) {
        covered = true;
        break;
      }
    }
    if (covered) continue;

    const double dist_sq1 = absSq(rel1), dist_sq2 = absSq(rel2);
    const Vec2 obstacle_vec = ob2->point - ob1->point;
    const double s = dot(-rel1, obstacle_vec) / absSq(obstacle_vec);
    const double dist_sq_line = absSq(-rel1 - s * obstacle_vec);

    OrcaLine line;
    // Already touching: a vertex or the edge itself.
    if (s < 0 && dist_sq1 <= radius_sq) {  // left vertex (all vertices are convex)
      line.point = Vec2();
      line.direction = normalize(Vec2(-rel1.y, rel1.x));
      lines_.push_back(line);
      continue;
    }
    if (s > 1 && dist_sq2 <= radius_sq) {  // right vertex, unless the next edge handles it
      if (det(rel2, ob2->unit_dir) >= 0) {
        line.point = Vec2();
        line.direction = normalize(Vec2(-rel2.y, rel2.x));
        lines_.push_back(line);
      }
      continue;
    }
    if (s >= 0 && s < 1 && dist_sq_line <= radius_sq) {  // the edge
      line.point = Vec2();
      line.direction = -ob1->unit_dir;
      lines_.push_back(line);
      continue;
    }

    // Not touching: the legs of the velocity obstacle (from one vertex when seen obliquely).
    Vec2 left_leg, right_leg;
    if (s < 0 && dist_sq_line <= radius_sq) {
      ob2 = ob1;
      const double leg1 = std::sqrt(dist_sq1 - radius_sq);
      left_leg = Vec2(rel1.x * leg1 - rel1.y * radius, rel1.x * radius + rel1.y * leg1) / dist_sq1;
      right_leg =
          Vec2(rel1.x * leg1 + rel1.y * radius, -rel1.x * radius + rel1.y * leg1) / dist_sq1;
    } else if (s > 1 && dist_sq_line <= radius_sq) {
      ob1 = ob2;
      const double leg2 = std::sqrt(dist_sq2 - radius_sq);
      left_leg = Vec2(rel2.x * leg2 - rel2.y * radius, rel2.x * radius + rel2.y * leg2) / dist_sq2;
      right_leg =
          Vec2(rel2.x * leg2 + rel2.y * radius, -rel2.x * radius + rel2.y * leg2) / dist_sq2;
    } else {
      const double leg1 = std::sqrt(dist_sq1 - radius_sq);
      left_leg = Vec2(rel1.x * leg1 - rel1.y * radius, rel1.x * radius + rel1.y * leg1) / dist_sq1;
      const double leg2 = std::sqrt(dist_sq2 - radius_sq);
      right_leg =
          Vec2(rel2.x * leg2 + rel2.y * radius, -rel2.x * radius + rel2.y * leg2) / dist_sq2;
    }

    // A leg pointing into the neighbouring edge is replaced by that edge ("foreign" leg).
    const ObstacleVertex& left_neighbour = obstacles_[size_t(ob1->prev)];
    bool left_foreign = false, right_foreign = false;
    if (det(left_leg, -left_neighbour.unit_dir) >= 0) {
      left_leg = -left_neighbour.unit_dir;
      left_foreign = true;
    }
    if (det(right_leg, ob2->unit_dir) <= 0) {
      right_leg = ob2->unit_dir;
      right_foreign = true;
    }

    const Vec2 left_cutoff = inv * (ob1->point - self.pos);
    const Vec2 right_cutoff = inv * (ob2->point - self.pos);
    const Vec2 cutoff_vec = right_cutoff - left_cutoff;
    const bool same = ob1 == ob2;
    const double t = same ? 0.5 : dot(self.vel - left_cutoff, cutoff_vec) / absSq(cutoff_vec);
    const double t_left = dot(self.vel - left_cutoff, left_leg);
    const double t_right = dot(self.vel - right_cutoff, right_leg);

    if ((t < 0 && t_left < 0) || (same && t_left < 0 && t_right < 0)) {  // left cut-off circle
      const Vec2 w = normalize(self.vel - left_cutoff);
      line.direction = Vec2(w.y, -w.x);
      line.point = left_cutoff + radius * inv * w;
      lines_.push_back(line);
      continue;
    }
    if (t > 1 && t_right < 0) {  // right cut-off circle
      const Vec2 w = normalize(self.vel - right_cutoff);
      line.direction = Vec2(w.y, -w.x);
      line.point = right_cutoff + radius * inv * w;
      lines_.push_back(line);
      continue;
    }
    const double d_cutoff =
        (t < 0 || t > 1 || same) ? kInf : absSq(self.vel - (left_cutoff + t * cutoff_vec));
    const double d_left = t_left < 0 ? kInf : absSq(self.vel - (left_cutoff + t_left * left_leg));
    const double d_right =
        t_right < 0 ? kInf : absSq(self.vel - (right_cutoff + t_right * right_leg));
    if (d_cutoff <= d_left && d_cutoff <= d_right) {  // the cut-off line
      line.direction = -ob1->unit_dir;
      line.point = left_cutoff + radius * inv * Vec2(-line.direction.y, line.direction.x);
      lines_.push_back(line);
    } else if (d_left <= d_right) {  // the left leg
      if (left_foreign) continue;
      line.direction = left_leg;
      line.point = left_cutoff + radius * inv * Vec2(-line.direction.y, line.direction.x);
      lines_.push_back(line);
    } else {  // the right leg
      if (right_foreign) continue;
      line.direction = -right_leg;
      line.point = right_cutoff + radius * inv * Vec2(-line.direction.y, line.direction.x);
      lines_.push_back(line);
    }
  }
}

Vec2 Orca::newVelocity(const OrcaAgent& self, const OrcaNeighbour* nb, int n) {
  if (self.pref_vel.isZero()) return Vec2();  // SMAClite: a unit standing still stays still
  lines_.clear();
  if (self.avoid_obstacles) addObstacleLines(self);
  const int num_obst = int(lines_.size());

  n = std::min(n, max_neighbours_);
  for (int i = 0; i < n; ++i) {
    const OrcaNeighbour& o = nb[i];
    const Vec2 rel_pos = o.pos - self.pos;
    const Vec2 rel_vel = self.vel - o.vel;
    const double dist_sq = absSq(rel_pos);
    const double r = self.radius + o.radius, r_sq = r * r;
    OrcaLine line;
    Vec2 u;
    if (dist_sq > r_sq) {                           // apart
      const Vec2 w = rel_vel - inv_tau_ * rel_pos;  // from the cut-off centre to rel_vel
      const double w_len_sq = absSq(w);
      const double dp1 = dot(w, rel_pos);
      if (dp1 < 0 && dp1 * dp1 > r_sq * w_len_sq) {  // project on the cut-off circle
        const double w_len = std::sqrt(w_len_sq);
        const Vec2 unit_w = w / w_len;
        line.direction = Vec2(unit_w.y, -unit_w.x);
        u = (r * inv_tau_ - w_len) * unit_w;
      } else {  // project on a leg
        const double leg = std::sqrt(dist_sq - r_sq);
        if (det(rel_pos, w) > 0)
          line.direction =
              Vec2(rel_pos.x * leg - rel_pos.y * r, rel_pos.x * r + rel_pos.y * leg) / dist_sq;
        else
          line.direction =
              -Vec2(rel_pos.x * leg + rel_pos.y * r, -rel_pos.x * r + rel_pos.y * leg) / dist_sq;
        u = dot(rel_vel, line.direction) * line.direction - rel_vel;
      }
    } else {  // overlapping: get apart within one tick
      const Vec2 w = rel_vel - inv_dt_ * rel_pos;
      const double w_len = norm(w);
      // w = 0 only when the two coincide at equal velocities; any fixed direction then does.
      const Vec2 unit_w = w_len > 0 ? w / w_len : Vec2(1, 0);
      line.direction = Vec2(unit_w.y, -unit_w.x);
      u = (r * inv_dt_ - w_len) * unit_w;
    }
    // SMAClite: a moving neighbour is assumed to do half of the avoiding, a still one none.
    line.point = self.vel + (o.moving ? 0.5 : 1.0) * u;
    lines_.push_back(line);
  }

  Vec2 result;
  const int ok = linearProgram2(lines_.data(), int(lines_.size()), self.max_speed, self.pref_vel,
                                false, result);
  if (ok < int(lines_.size())) linearProgram3(lines_, num_obst, ok, self.max_speed, proj_, result);
  return result;
}

}  // namespace fcmnet::smac
