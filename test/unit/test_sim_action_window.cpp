// The world's acceptance rule for actions beyond the step window and of another run
// (fcmnet/sim/world_stepper.h, ActionGate; docs/security.md "Runs" and "Bounded windows").
#include <gtest/gtest.h>

#include "fcmnet/sim/world_stepper.h"

namespace fcmnet::sim {
namespace {

ActionOffer act(uint64_t episode, uint32_t step, uint64_t run = 0, bool carries_run = false) {
  ActionOffer a;
  a.robot = 0;
  a.action = 1;
  a.episode = episode;
  a.step = step;
  a.run_nonce = run;
  a.carries_run = carries_run;
  return a;
}

TEST(SimActionGate, AnActionBeyondTheStepWindowIsRejectedAndCountedAsFuture) {
  ActionGate gate(2);
  gate.open(5, 10);
  auto yes = [] { return true; };
  using V = ActionVerdict;
  // Within the window (kStepWindowAhead = 2 steps, or steps 0 and 1 of the next episode): another
  // step, counted rejected; beyond it: too far, counted future.
  EXPECT_EQ(gate.offer(0, act(5, 12), yes), V::kOtherStep);
  EXPECT_EQ(gate.offer(0, act(5, 13), yes), V::kTooFar);
  EXPECT_EQ(gate.offer(0, act(6, 1), yes), V::kOtherStep);
  EXPECT_EQ(gate.offer(0, act(6, 2), yes), V::kTooFar);
  EXPECT_EQ(gate.offer(0, act(606, 0), yes), V::kTooFar);
  EXPECT_EQ(gate.offer(0, act(5, 3), yes), V::kOtherStep);  // the past: late
  EXPECT_EQ(gate.counters().future[0], 3u);
  EXPECT_EQ(gate.counters().rejected[0], 3u);
  // None of them took robot 0's place: its action for the step is still taken.
  EXPECT_EQ(gate.offer(0, act(5, 10), yes), V::kAccepted);
  // A forgery is unauthenticated first, wherever it points.
  EXPECT_EQ(gate.offer(1, act(606, 0), [] { return false; }), V::kMalformed);  // robot 0 on 1
  ActionOffer forged = act(606, 0);
  forged.robot = 1;
  EXPECT_EQ(gate.offer(1, forged, [] { return false; }), V::kUnauthenticated);
  // Closed: the window is the step last opened.
  std::vector<int> actions;
  gate.close(actions);
  EXPECT_EQ(gate.offer(0, act(5, 13), yes), V::kTooFar);
  EXPECT_EQ(gate.offer(0, act(5, 11), yes), V::kOtherStep);
}

TEST(SimActionGate, ATaggedActionOfAnotherRunIsRejectedAndCounted) {
  ActionGate gate(1);
  auto yes = [] { return true; };
  using V = ActionVerdict;
  gate.setRun(77);
  gate.open(0, 4);
  // A genuine action recorded in an earlier run, at the same (episode, step).
  EXPECT_EQ(gate.offer(0, act(0, 4, 76, true), yes), V::kOtherRun);
  EXPECT_EQ(gate.counters().other_run[0], 1u);
  EXPECT_EQ(gate.counters().rejected[0], 0u);
  // A forgery claiming another run is unauthenticated (the tag is checked first).
  EXPECT_EQ(gate.offer(0, act(0, 4, 76, true), [] { return false; }), V::kUnauthenticated);
  // This run's action is taken.
  EXPECT_EQ(gate.offer(0, act(0, 4, 77, true), yes), V::kAccepted);
  // An untagged action (a team without ~require_auth) has no run to check.
  gate.open(0, 5);
  EXPECT_EQ(gate.offer(0, act(0, 5, 0, false), yes), V::kAccepted);
  // A world without a run (no key) checks none.
  ActionGate plain(1);
  plain.open(0, 4);
  EXPECT_EQ(plain.offer(0, act(0, 4, 76, true), yes), V::kAccepted);
}

}  // namespace
}  // namespace fcmnet::sim
