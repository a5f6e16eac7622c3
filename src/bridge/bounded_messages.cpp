#include "fcmnet/bridge/bounded_messages.h"

#include <cstring>
#include <type_traits>

#include "fcmnet/bridge/conversions.h"

namespace fcmnet::bridge {
namespace {

using ros::serialization::IStream;

/// One length-prefixed array (or string) as roscpp's VectorSerializer / StringSerializer reads
/// it, but the length is checked against `bound` first (false: over it, nothing read into `v`)
/// and the bytes are taken from the stream before `v` is resized (a truncated buffer throws
/// without allocating).
template <class V>
bool readArray(IStream& s, V& v, uint32_t bound) {
  uint32_t len = 0;
  s.next(len);
  if (len > bound) return false;
  const uint32_t bytes = len * static_cast<uint32_t>(sizeof(typename V::value_type));
  const uint8_t* p = s.advance(bytes);
  v.resize(len);
  if (len > 0) std::memcpy(&v[0], p, bytes);
  return true;
}

constexpr uint32_t kBound = static_cast<uint32_t>(kMaxReceivedPayload);

bool readHeader(IStream& s, std_msgs::Header& h) {
  s.next(h.seq);
  s.next(h.stamp.sec);
  s.next(h.stamp.nsec);
  return readArray(s, h.frame_id, kBound);
}

// Each read: false at the first array over its bound (the fields after it are not read).

/// Observation and CriticState: the same fields, and the observation's action mask after its data.
template <class M>
bool readStateLike(IStream& s, M& m) {
  if (!readHeader(s, m.header)) return false;
  s.next(m.episode);
  s.next(m.step);
  s.next(m.robot);
  s.next(m.robots);
  if (!readArray(s, m.data, kBound)) return false;
  if constexpr (std::is_same_v<M, fcmnet::Observation>)
    if (!readArray(s, m.avail_actions, kBoundedLogits)) return false;
  s.next(m.run_nonce);
  return readArray(s, m.mac, kBound);
}

bool readAction(IStream& s, fcmnet::Action& m) {
  if (!readHeader(s, m.header)) return false;
  s.next(m.episode);
  s.next(m.step);
  s.next(m.robot);
  s.next(m.action);
  if (!readArray(s, m.logits, kBoundedLogits)) return false;
  s.next(m.weights_version);
  s.next(m.run_nonce);
  return readArray(s, m.mac, kBound);
}

bool readChannelMessage(IStream& s, fcmnet::ChannelMessage& m) {
  if (!readHeader(s, m.header)) return false;
  s.next(m.episode);
  s.next(m.step);
  s.next(m.channel);
  s.next(m.sender);
  s.next(m.receiver);
  s.next(m.position);
  if (!readArray(s, m.h, kBound) || !readArray(s, m.c, kBound) || !readArray(s, m.bits, kBound))
    return false;
  s.next(m.run_nonce);
  return readArray(s, m.mac, kBound);
}

}  // namespace

// Oversized: every array of the message empty (also those read before the oversized one), so
// that the payload is never taken for a valid one.
void readBounded(IStream& s, BoundedAction& b) {
  b.oversized = !readAction(s, b.msg);
  if (b.oversized) b.msg.logits.clear(), b.msg.mac.clear();
}
void readBounded(IStream& s, BoundedChannelMessage& b) {
  b.oversized = !readChannelMessage(s, b.msg);
  if (b.oversized) b.msg.h.clear(), b.msg.c.clear(), b.msg.bits.clear(), b.msg.mac.clear();
}
void readBounded(IStream& s, BoundedObservation& b) {
  b.oversized = !readStateLike(s, b.msg);
  if (b.oversized) b.msg.data.clear(), b.msg.avail_actions.clear(), b.msg.mac.clear();
}
void readBounded(IStream& s, BoundedCriticState& b) {
  b.oversized = !readStateLike(s, b.msg);
  if (b.oversized) b.msg.data.clear(), b.msg.mac.clear();
}

}  // namespace fcmnet::bridge
