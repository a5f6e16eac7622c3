#include "fcmnet/sim/oracle.h"

#include <limits>

namespace fcmnet::sim {

int oracleAction(const Vec2& pos, const Vec2& vel, const Vec2& goal, const ArenaOptions& o) {
  static const double kDir[kNumActions][2] = {{0, 0}, {-1, 0}, {1, 0}, {0, -1}, {0, 1}};
  const double keep = 1.0 - o.damping;
  const double dv = o.force_newtons / o.mass_kg * o.dt_s;
  const double dt = o.dt_s;
  double best = std::numeric_limits<double>::infinity();
  int best_action = 0;
  for (int a = 0; a < kNumActions; ++a) {
    Vec2 v = keep * vel + dv * Vec2(kDir[a][0], kDir[a][1]);
    Vec2 p = pos + dt * v;
    double cost = (p - goal).squaredNorm();
    for (int k = 1; k < kOracleHorizon; ++k) {  // then coast (no-ops)
      v *= keep;
      p += dt * v;
      cost += (p - goal).squaredNorm();
    }
    if (cost < best) {
      best = cost;
      best_action = a;
    }
  }
  return best_action;
}

void oracleActions(const Arena& arena, int* actions_out) {
  for (int i = 0; i < arena.numAgents(); ++i)
    actions_out[i] =
        oracleAction(arena.position(i), arena.velocity(i), arena.goal(i), arena.options());
}

}  // namespace fcmnet::sim
