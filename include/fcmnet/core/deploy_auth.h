#pragma once
/// @file deploy_auth.h
/// Deploy mode's trust (docs/security.md, "Deploy mode: stop and goals"), ROS-free, on the team
/// key of team_auth.h:
/// - the tag of a whole goal set (fcmnet/GoalSet: goal_relay_node -> every deploy_node), over the
///   team's namespace, the stamp, the frame and every goal;
/// - StopLatch, a robot's stop: anyone may stop the robot (a safety stop must stay callable), but
///   only a request tagged with the team key lifts it. Each stop draws a fresh random challenge;
///   the lift's tag covers the team's namespace, the robot and that challenge, so a recorded lift
///   lifts no later stop, and a lift made for one robot lifts no other.

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "fcmnet/core/team_auth.h"

namespace fcmnet {

/// A goal set's encoding: domain "fcmnet/GoalSet/1", the team namespace (e.g. "/" or "/team_a/"),
/// the stamp (sec, nsec), the frame, the number of goals, then each goal's x and y (doubles by
/// their bits).
std::vector<uint8_t> encodeGoalSet(const std::string& team_ns, uint32_t stamp_sec,
                                   uint32_t stamp_nsec, const std::string& frame,
                                   const std::vector<double>& xy);
AuthTag tagGoalSet(const TeamKey& key, const std::vector<uint8_t>& encoded);
bool verifyGoalSet(const TeamKey& key, const std::vector<uint8_t>& encoded, const uint8_t* tag,
                   size_t tag_len);

constexpr size_t kStopChallengeBytes = 16;
using StopChallenge = std::array<uint8_t, kStopChallengeBytes>;

/// A lift's encoding: domain "fcmnet/DeployResume/1", the team namespace, the robot, the stop's
/// challenge.
std::vector<uint8_t> encodeStopLift(const std::string& team_ns, uint16_t robot,
                                    const StopChallenge& challenge);
/// The tag that lifts robot `robot`'s stop of challenge `challenge` (what the operator's tool
/// sends).
AuthTag tagStopLift(const TeamKey& key, const std::string& team_ns, uint16_t robot,
                    const StopChallenge& challenge);

/// One robot's stop. Thread-unsafe (the adapter holds its lock).
class StopLatch {
 public:
  enum class Lift { kLifted, kNotStopped, kUnauthenticated, kUntaggedRefused };
  /// `key` null: an unauthenticated robot, whose stop an untagged request lifts. With a key,
  /// `require_auth` false also lets an untagged request lift it (a team part-way to keys, as for
  /// messages); a wrong tag never. `random`: fills the challenge (default: libsodium's CSPRNG).
  StopLatch(std::shared_ptr<const TeamKey> key, bool require_auth, std::string team_ns,
            uint16_t robot, std::function<void(uint8_t*, size_t)> random = nullptr);
  /// Stops (or stops again): a new challenge, so a lift made for an earlier one lifts nothing.
  void stop();
  /// A request to lift the stop carrying `tag_len` bytes of tag (0: untagged).
  Lift lift(const uint8_t* tag, size_t tag_len);
  bool stopped() const { return stopped_; }
  /// The current stop's challenge (meaningful while stopped).
  const StopChallenge& challenge() const { return challenge_; }
  /// Whether an untagged request lifts a stop here (no key, or require_auth false).
  bool untaggedLifts() const { return !key_ || !require_auth_; }
  uint64_t stops() const { return stops_; }
  uint64_t lifts() const { return lifts_; }
  uint64_t refused() const { return refused_; }  ///< lifts refused (untagged or a wrong tag)

 private:
  std::shared_ptr<const TeamKey> key_;
  bool require_auth_;
  std::string team_ns_;
  uint16_t robot_;
  std::function<void(uint8_t*, size_t)> random_;
  bool stopped_ = false;
  StopChallenge challenge_{};
  uint64_t stops_ = 0, lifts_ = 0, refused_ = 0;
};

/// "lifted", "not_stopped", "unauthenticated", "untagged_refused".
const char* toString(StopLatch::Lift l);

}  // namespace fcmnet
