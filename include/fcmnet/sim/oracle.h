#pragma once
/// @file oracle.h
/// The scripted oracle (docs/design.md §2, §4): a controller that knows its own goal, a floor for
/// the learned team's episode length. Each robot independently takes the action a minimising the
/// 3-step look-ahead cost
///   `J(a) = Σ_{k=1..3} |p_k - g|²`,  p_1 after action a, p_2 and p_3 after no-ops,
/// under the arena's closed-form dynamics (`v <- (1 - damping) v + (F/m) dt; p <- p + v dt`, no
/// contacts, goal assumed fixed); ties go to the lowest action index.
///
/// Calibration against docs/design.md §4 (2000 episodes, teleporting goals;
/// `fcmnet oracle --seed 0`): mean episode length 11.85 (n = 2; design 11.8), 13.09 (3; 13.0),
/// 16.76 (8; 17.0); for n = 5, 15.01 +- 0.09 over 10000 episodes (design 14.99 +- 0.20). A full
/// search over all 5³ action sequences with the same cost gives ~0.3 shorter episodes (11.52 /
/// 13.04 / 14.72 / 16.69 over 4000 episodes, seed 1), further from the design's numbers, so this
/// is the oracle.

#include "fcmnet/sim/arena.h"

namespace fcmnet::sim {

/// Look-ahead depth of the oracle [steps].
constexpr int kOracleHorizon = 3;

/// Best action for one robot at `pos` [m] with velocity `vel` [m/s] heading for `goal` [m].
int oracleAction(const Vec2& pos, const Vec2& vel, const Vec2& goal, const ArenaOptions& options);

/// The oracle's joint action for every robot of `arena` (n values).
void oracleActions(const Arena& arena, int* actions_out);

}  // namespace fcmnet::sim
