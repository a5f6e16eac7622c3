#pragma once
/// @file oracle.h
/// The scripted oracle (DESIGN §2, §4): a controller that knows its own goal, a floor for the
/// learned team's episode length. Each robot independently takes the action a minimising the
/// 3-step look-ahead cost
///   `J(a) = Σ_{k=1..3} |p_k - g|²`,  p_1 after action a, p_2 and p_3 after no-ops,
/// under the arena's closed-form dynamics (`v <- (1 - damping) v + (F/m) dt; p <- p + v dt`, no
/// contacts, goal assumed fixed); ties go to the lowest action index.
///
/// Calibration against DESIGN §4 (2000 episodes there; 4000 here, seed 1, teleporting goals):
/// mean length 11.71 (n = 2; DESIGN 11.8), 13.23 (3; 13.0), 14.94 (5; 14.99 +- 0.20), 16.95 (8;
/// 17.0). A full search over all 5³ sequences with the same cost gives 11.52 / 13.04 / 14.72 /
/// 16.69, further from the DESIGN numbers, so this is the oracle.

#include "fcmnet/sim/arena.h"

namespace fcmnet::sim {

/// Look-ahead depth of the oracle [steps].
constexpr int kOracleHorizon = 3;

/// Best action for one robot at `pos` [m] with velocity `vel` [m/s] heading for `goal` [m].
int oracleAction(const Vec2& pos, const Vec2& vel, const Vec2& goal, const ArenaOptions& options);

/// The oracle's joint action for every robot of `arena` (n values).
void oracleActions(const Arena& arena, int* actions_out);

}  // namespace fcmnet::sim
