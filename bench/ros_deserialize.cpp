// What one oversized fcmnet/Action costs the world (docs/security.md, "Size before cost"):
// roscpp's own deserialization of it (the copy roscpp makes before any callback runs, in the
// receiving thread), the world's check of it now (bridge::checkWorldAction: malformed by its
// size, no tag computed), the tag check the world made before (encodeAction + HMAC), and the
// bounded read the world's subscription makes now (bridge::readBounded: the logits' length, then
// it stops: marked oversized, nothing allocated).
//   cmake --build build --target ros_deserialize && build/devel/lib/fcmnet/ros_deserialize [LOGITS]
// LOGITS: the action's logits (default 2e7: an 80 MB message). Best of 5 of each, in ms.
#include <ros/serialization.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "fcmnet/Action.h"
#include "fcmnet/bridge/bounded_messages.h"
#include "fcmnet/bridge/message_auth.h"
#include "fcmnet/core/team_auth.h"

int main(int argc, char** argv) {
  const size_t n = argc > 1 ? std::strtoull(argv[1], nullptr, 10) : 20000000;
  fcmnet::Action a;
  a.robot = 0;
  a.action = 1;
  a.logits.assign(n, 0.5f);
  a.mac.assign(32, 0xa5);  // a tag that is not one
  const uint32_t len = ros::serialization::serializationLength(a);
  std::vector<uint8_t> wire(len);
  ros::serialization::OStream out(wire.data(), len);
  ros::serialization::serialize(out, a);

  fcmnet::bridge::TeamAuthOptions auth;
  auth.team_key = std::make_shared<const fcmnet::TeamKey>(fcmnet::randomTeamKey());
  auth.require_auth = true;
  using Clock = std::chrono::steady_clock;
  auto ms = [](Clock::time_point t0, Clock::time_point t1) {
    return 1e3 * std::chrono::duration<double>(t1 - t0).count();
  };
  double deser = 1e9, check = 1e9, old_tag = 1e9, bounded = 1e9;
  bool marked = false;
  int verdict = -1;
  for (int k = 0; k < 5; ++k) {
    fcmnet::Action b;
    const auto t0 = Clock::now();
    ros::serialization::IStream in(wire.data(), len);
    ros::serialization::deserialize(in, b);
    const auto t1 = Clock::now();
    verdict = static_cast<int>(fcmnet::bridge::checkWorldAction(b, 0, 0, 0, false, auth));
    const auto t2 = Clock::now();
    // The world's tag check before the size gate: the canonical encoding (a copy of the logits'
    // bytes and a few fields; the fields are left out here), then HMAC over it.
    const auto* bytes = reinterpret_cast<const uint8_t*>(b.logits.data());
    const std::vector<uint8_t> enc(bytes, bytes + sizeof(float) * b.logits.size());
    const bool valid = fcmnet::authVerify(*auth.team_key, enc, b.mac.data(), b.mac.size());
    const auto t3 = Clock::now();
    fcmnet::bridge::BoundedAction c;
    ros::serialization::IStream bin(wire.data(), len);
    ros::serialization::deserialize(bin, c);
    const auto t4 = Clock::now();
    marked = c.oversized;
    bounded = std::min(bounded, ms(t3, t4));
    deser = std::min(deser, ms(t0, t1));
    check = std::min(check, ms(t1, t2));
    old_tag = std::min(old_tag, ms(t2, t3));
    if (valid) std::printf("unexpected: the tag verified\n");
  }
  std::printf(
      "fcmnet/Action with %zu logits (%u bytes), best of 5: roscpp deserialize %.1f ms; "
      "checkWorldAction %.4f ms (verdict %d, 1 = malformed); the tag check before the size gate "
      "%.1f ms; the bounded read %.4f ms (%s)\n",
      n, len, deser, check, verdict, old_tag, bounded, marked ? "oversized" : "read in full");
  return 0;
}
