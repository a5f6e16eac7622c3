#include "fcmnet/core/deploy_auth.h"

#include <sodium.h>

#include <cstring>
#include <utility>

namespace fcmnet {

namespace {
void appendString(AuthEncoder& e, const std::string& s) {
  e.bytes(reinterpret_cast<const uint8_t*>(s.data()), s.size());
}
}  // namespace

std::vector<uint8_t> encodeGoalSet(const std::string& team_ns, uint32_t stamp_sec,
                                   uint32_t stamp_nsec, const std::string& frame,
                                   const std::vector<double>& xy) {
  AuthEncoder e("fcmnet/GoalSet/1");
  appendString(e, team_ns);
  e.u32(stamp_sec).u32(stamp_nsec);
  appendString(e, frame);
  e.u32(static_cast<uint32_t>(xy.size()));
  for (const double v : xy) {
    uint64_t bits = 0;
    std::memcpy(&bits, &v, sizeof bits);
    e.u64(bits);
  }
  return e.data();
}

AuthTag tagGoalSet(const TeamKey& key, const std::vector<uint8_t>& encoded) {
  return authTag(key, encoded);
}

bool verifyGoalSet(const TeamKey& key, const std::vector<uint8_t>& encoded, const uint8_t* tag,
                   size_t tag_len) {
  return authVerify(key, encoded, tag, tag_len);
}

std::vector<uint8_t> encodeStopLift(const std::string& team_ns, uint16_t robot,
                                    const StopChallenge& challenge) {
  AuthEncoder e("fcmnet/DeployResume/1");
  appendString(e, team_ns);
  e.u16(robot);
  e.bytes(challenge.data(), challenge.size());
  return e.data();
}

AuthTag tagStopLift(const TeamKey& key, const std::string& team_ns, uint16_t robot,
                    const StopChallenge& challenge) {
  return authTag(key, encodeStopLift(team_ns, robot, challenge));
}

StopLatch::StopLatch(std::shared_ptr<const TeamKey> key, bool require_auth, std::string team_ns,
                     uint16_t robot, std::function<void(uint8_t*, size_t)> random)
    : key_(std::move(key)),
      require_auth_(require_auth),
      team_ns_(std::move(team_ns)),
      robot_(robot),
      random_(std::move(random)) {
  if (!random_) {
    initSodium();
    random_ = [](uint8_t* p, size_t n) { randombytes_buf(p, n); };
  }
}

void StopLatch::stop() {
  random_(challenge_.data(), challenge_.size());
  stopped_ = true;
  ++stops_;
}

StopLatch::Lift StopLatch::lift(const uint8_t* tag, size_t tag_len) {
  if (!stopped_) return Lift::kNotStopped;
  if (tag_len == 0) {
    if (!untaggedLifts()) {
      ++refused_;
      return Lift::kUntaggedRefused;
    }
  } else if (key_ &&
             !authVerify(*key_, encodeStopLift(team_ns_, robot_, challenge_), tag, tag_len)) {
    ++refused_;
    return Lift::kUnauthenticated;
  }
  stopped_ = false;
  challenge_.fill(0);
  ++lifts_;
  return Lift::kLifted;
}

const char* toString(StopLatch::Lift l) {
  switch (l) {
    case StopLatch::Lift::kLifted:
      return "lifted";
    case StopLatch::Lift::kNotStopped:
      return "not_stopped";
    case StopLatch::Lift::kUnauthenticated:
      return "unauthenticated";
    case StopLatch::Lift::kUntaggedRefused:
      return "untagged_refused";
  }
  return "?";
}

}  // namespace fcmnet
