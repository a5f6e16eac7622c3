#pragma once
/// @file run_follow.h
/// The robots' run (docs/security.md, "Runs"), without ROS: the world draws a RunIdentity when it
/// starts (run_auth.h: a random nonce and the team namespace) and announces it, tagged, with its
/// start time (fcmnet/RunAnnouncement, latched); robots adopt it (RunFollower) and put its nonce
/// into every tag they make and check it in every tag they verify (team_auth.h's encodings), so a
/// message recorded in an earlier run, or in another team under the same key, is refused.
///
/// Replay of an announcement: a recorded announcement keeps its valid tag, so the start time is
/// inside the tag and a robot adopts an announcement only when its start is later than the one it
/// follows. An older one (an earlier run's, replayed) is refused and counted, and a repeat of the
/// current one (a latched re-delivery) changes nothing. The start is the world's wall clock: a
/// world restarted on a machine whose clock is behind the earlier run's start is not followed
/// until it starts again after it (docs/security.md).

#include <cstdint>
#include <string>
#include <vector>

#include "fcmnet/core/run_auth.h"
#include "fcmnet/core/team_auth.h"

namespace fcmnet {

/// fcmnet/RunAnnouncement's fields.
struct AnnouncedRun {
  uint64_t run_nonce = 0;
  std::string team_namespace;
  uint64_t started_ns = 0;  ///< the world's start [ns since the epoch, wall clock]
  std::vector<uint8_t> mac;
};

/// The announcement's tag: RunTagger(key, "fcmnet/RunAnnouncement/1", {run_nonce,
/// team_namespace}, started_ns) over nothing more (domain, nonce u64, namespace bytes, start u64).
AuthTag runAnnouncementTag(const TeamKey& key, const AnnouncedRun& a);
/// A tagged announcement of `run` started at `started_ns`.
AnnouncedRun makeRunAnnouncement(const TeamKey& key, const RunIdentity& run, uint64_t started_ns);

/// A robot's adoption rule for the announcements it receives.
class RunFollower {
 public:
  enum class Verdict {
    kAdopted,          ///< a newer run: follow it from now on
    kRepeat,           ///< the run it follows, again (a latched re-delivery): nothing changes
    kOlder,            ///< validly tagged but not newer than the run it follows (a replay)
    kOtherTeam,        ///< another team namespace than this robot's
    kUnauthenticated,  ///< untagged or an invalid tag under the team key
  };
  /// Robots of team `team_namespace` (teamPrefix: ends in '/').
  explicit RunFollower(std::string team_namespace) : ns_(std::move(team_namespace)) {}
  /// The verdict on announcement `a` under `key` (without a key nothing is adopted:
  /// kUnauthenticated); kAdopted switches run(). Counted unless kAdopted or kRepeat. `own`: the
  /// world's object handed over in this process (team_node; own_messages.h): authentic without a
  /// tag, the other rules apply.
  Verdict offer(const TeamKey* key, const AnnouncedRun& a, bool own = false);
  /// The run followed (nonce 0: none yet).
  const RunIdentity& run() const { return run_; }
  uint64_t startedNs() const { return started_ns_; }
  uint64_t adopted() const { return adopted_; }
  uint64_t refused() const { return refused_; }

 private:
  Verdict judge(const TeamKey* key, const AnnouncedRun& a, bool own) const;
  std::string ns_;
  RunIdentity run_;
  uint64_t started_ns_ = 0;
  uint64_t adopted_ = 0, refused_ = 0;
};

}  // namespace fcmnet
