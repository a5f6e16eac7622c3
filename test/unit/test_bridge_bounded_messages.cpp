// The bounded receive types (fcmnet/bridge/bounded_messages.h): a real message serialized with
// ros::serialization reads back equal to the generated deserializer's result; an oversized array
// marks the message and stays empty; a truncated buffer throws. No master needed.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <vector>

#include "fcmnet/bridge/bounded_messages.h"
#include "fcmnet/bridge/conversions.h"

namespace ser = ros::serialization;
using namespace fcmnet::bridge;

namespace {

template <class M>
std::vector<uint8_t> wire(const M& m) {
  std::vector<uint8_t> b(ser::serializationLength(m));
  ser::OStream out(b.data(), static_cast<uint32_t>(b.size()));
  ser::serialize(out, m);
  return b;
}

template <class M>
M generated(std::vector<uint8_t> b) {
  M m;
  ser::IStream in(b.data(), static_cast<uint32_t>(b.size()));
  ser::deserialize(in, m);
  return m;
}

template <class M>
Bounded<M> bounded(std::vector<uint8_t> b) {
  Bounded<M> m;
  ser::IStream in(b.data(), static_cast<uint32_t>(b.size()));
  ser::deserialize(in, m);
  return m;
}

std_msgs::Header header() {
  std_msgs::Header h;
  h.seq = 17;
  h.stamp.sec = 1234;
  h.stamp.nsec = 5678;
  h.frame_id = "world";
  return h;
}

fcmnet::Action action() {
  fcmnet::Action a;
  a.header = header();
  a.episode = 0x0102030405060708ull;
  a.step = 99;
  a.robot = 3;
  a.action = 4;
  a.logits = {0.5f, -1.0f, 2.0f, 3.5f, -0.25f};
  a.weights_version = 7;
  a.run_nonce = 0xdeadbeefcafef00dull;
  a.mac.assign(32, 0xa5);
  return a;
}

fcmnet::ChannelMessage channel() {
  fcmnet::ChannelMessage m;
  m.header = header();
  m.episode = 11;
  m.step = 12;
  m.channel = 2;
  m.sender = 1;
  m.receiver = 3;
  m.position = 2;
  m.h = {0.1f, 0.2f, 0.3f};
  m.c = {-0.1f, -0.2f, -0.3f};
  m.bits = {1, 2, 3};
  m.run_nonce = 42;
  m.mac.assign(32, 0x5a);
  return m;
}

template <class M>
M stateLike() {
  M m;
  m.header = header();
  m.episode = 21;
  m.step = 22;
  m.robot = 1;
  m.robots = 4;
  m.data = {1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f};
  m.run_nonce = 43;
  m.mac.assign(32, 0x33);
  return m;
}

// Field for field through the generated message's operator== (every field, header included).
template <class M>
void expectRoundTrip(const M& m) {
  const std::vector<uint8_t> b = wire(m);
  const Bounded<M> got = bounded<M>(b);
  EXPECT_FALSE(got.oversized);
  EXPECT_TRUE(got.msg == generated<M>(b));
  EXPECT_TRUE(got.msg == m);
}

}  // namespace

TEST(BoundedMessages, RoundTripEqualsGeneratedDeserializer) {
  expectRoundTrip(action());
  expectRoundTrip(channel());
  expectRoundTrip(stateLike<fcmnet::Observation>());
  expectRoundTrip(stateLike<fcmnet::CriticState>());
  fcmnet::Action scripted = action();  // no logits (a scripted controller), no tag
  scripted.logits.clear();
  scripted.mac.clear();
  expectRoundTrip(scripted);
}

TEST(BoundedMessages, TraitsAreTheRealMessages) {
  EXPECT_STREQ(ros::message_traits::md5sum<BoundedAction>(),
               ros::message_traits::md5sum<fcmnet::Action>());
  EXPECT_STREQ(ros::message_traits::datatype<BoundedObservation>(), "fcmnet/Observation");
  EXPECT_STREQ(ros::message_traits::definition<BoundedChannelMessage>(),
               ros::message_traits::definition<fcmnet::ChannelMessage>());
}

TEST(BoundedMessages, OversizedActionIsMarkedAndStaysEmpty) {
  fcmnet::Action a = action();
  a.logits.assign(kBoundedLogits + 1, 1.0f);  // one over: as an 80 MB one, without the 80 MB
  const BoundedAction got = bounded<fcmnet::Action>(wire(a));
  EXPECT_TRUE(got.oversized);
  EXPECT_TRUE(got.msg.logits.empty());
  EXPECT_TRUE(got.msg.mac.empty());
  EXPECT_EQ(got.msg.weights_version, 0u);  // fields after it: not read
  EXPECT_EQ(got.msg.robot, 3);             // fields before it: read
  EXPECT_EQ(got.msg.step, 99u);
  a.logits.resize(kBoundedLogits);
  EXPECT_FALSE(bounded<fcmnet::Action>(wire(a)).oversized);
}

TEST(BoundedMessages, OversizedLengthIsNotAllocated) {
  // A length prefix of 2e7 logits with none of the 80 MB behind it: the bounded read stops at
  // the length (marked), where the generated one would have to read (and here overruns).
  fcmnet::Action a = action();
  a.logits.clear();
  std::vector<uint8_t> b = wire(a);
  const size_t at = ser::serializationLength(a.header) + 8 + 4 + 2 + 1;  // the logits' length
  const uint32_t n = 20000000;
  std::memcpy(&b[at], &n, 4);
  const BoundedAction got = bounded<fcmnet::Action>(b);
  EXPECT_TRUE(got.oversized);
  EXPECT_TRUE(got.msg.logits.empty());
  EXPECT_THROW(generated<fcmnet::Action>(b), ser::StreamOverrunException);
}

TEST(BoundedMessages, OversizedArraysOfEveryTypeAreMarked) {
  const uint32_t over = static_cast<uint32_t>(kMaxReceivedPayload) + 1;
  {
    fcmnet::ChannelMessage m = channel();
    m.c.assign(over, 0.0f);
    const BoundedChannelMessage got = bounded<fcmnet::ChannelMessage>(wire(m));
    EXPECT_TRUE(got.oversized);
    EXPECT_EQ(got.msg.position, 2);  // read before the oversized array
    EXPECT_TRUE(got.msg.h.empty());  // read before it, but emptied: no partial payload
    EXPECT_TRUE(got.msg.c.empty() && got.msg.bits.empty() && got.msg.mac.empty());
    EXPECT_EQ(got.msg.run_nonce, 0u);
    m.c.resize(over - 1);
    EXPECT_FALSE(bounded<fcmnet::ChannelMessage>(wire(m)).oversized);
  }
  {
    fcmnet::ChannelMessage m = channel();
    m.mac.assign(over, 1);
    const BoundedChannelMessage got = bounded<fcmnet::ChannelMessage>(wire(m));
    EXPECT_TRUE(got.oversized);
    EXPECT_TRUE(got.msg.mac.empty() && got.msg.h.empty() && got.msg.bits.empty());
    EXPECT_EQ(got.msg.run_nonce, 42u);
  }
  {
    fcmnet::Observation o = stateLike<fcmnet::Observation>();
    o.data.assign(over, 0.0f);
    const BoundedObservation got = bounded<fcmnet::Observation>(wire(o));
    EXPECT_TRUE(got.oversized);
    EXPECT_TRUE(got.msg.data.empty() && got.msg.mac.empty());
  }
  {
    fcmnet::CriticState c = stateLike<fcmnet::CriticState>();
    c.header.frame_id.assign(over, 'x');  // a string's length is bounded as well
    const BoundedCriticState got = bounded<fcmnet::CriticState>(wire(c));
    EXPECT_TRUE(got.oversized);
    EXPECT_TRUE(got.msg.header.frame_id.empty() && got.msg.data.empty());
    EXPECT_EQ(got.msg.episode, 0u);
  }
}

TEST(BoundedMessages, TruncatedBufferThrowsStreamOverrun) {
  const std::vector<uint8_t> full = wire(action());
  for (size_t len = 0; len < full.size(); ++len) {
    std::vector<uint8_t> b(full.begin(), full.begin() + len);
    EXPECT_THROW(bounded<fcmnet::Action>(b), ser::StreamOverrunException) << "length " << len;
  }
  const std::vector<uint8_t> obs = wire(stateLike<fcmnet::Observation>());
  std::vector<uint8_t> cut(obs.begin(), obs.end() - 1);
  EXPECT_THROW(bounded<fcmnet::Observation>(cut), ser::StreamOverrunException);
}

TEST(BoundedMessages, TrailingBytesAreIgnored) {
  // roscpp's own read does not require the whole buffer consumed, nor does this one.
  std::vector<uint8_t> b = wire(channel());
  b.push_back(0xff);
  const BoundedChannelMessage got = bounded<fcmnet::ChannelMessage>(b);
  EXPECT_FALSE(got.oversized);
  EXPECT_TRUE(got.msg == channel());
}

TEST(BoundedMessages, MarkTravelsWithTheMessage) {
  boost::shared_ptr<fcmnet::Action> marked(new fcmnet::Action, OversizeMark<fcmnet::Action>{true});
  boost::shared_ptr<const fcmnet::Action> copy = marked;
  EXPECT_TRUE(receivedOversized(copy));
  EXPECT_FALSE(receivedOversized(boost::shared_ptr<const fcmnet::Action>(new fcmnet::Action)));
  EXPECT_FALSE(receivedOversized(boost::shared_ptr<const fcmnet::Action>(
      new fcmnet::Action, OversizeMark<fcmnet::Action>{false})));
}

TEST(BoundedMessages, SubscriptionHelperMarksWhatItReads) {
  // What roscpp calls for a message read from a socket (subscribeBounded's helper), no master.
  int calls = 0;
  boost::function<void(const ros::MessageEvent<const fcmnet::Action>&)> cb =
      [&calls](const ros::MessageEvent<const fcmnet::Action>&) { ++calls; };
  boost::function<boost::shared_ptr<fcmnet::Action>()> create = [&calls] {
    ++calls;
    return boost::make_shared<fcmnet::Action>();
  };
  BoundedCallbackHelper<fcmnet::Action> helper(cb, create);
  EXPECT_TRUE(helper.getTypeInfo() == typeid(fcmnet::Action));  // in-process: handed over as is
  auto read = [&](std::vector<uint8_t> b) {
    ros::SubscriptionCallbackHelperDeserializeParams p;
    p.buffer = b.data();
    p.length = static_cast<uint32_t>(b.size());
    return boost::static_pointer_cast<const fcmnet::Action>(helper.deserialize(p));
  };
  const boost::shared_ptr<const fcmnet::Action> normal = read(wire(action()));
  EXPECT_FALSE(receivedOversized(normal));
  EXPECT_TRUE(*normal == action());
  fcmnet::Action big = action();
  big.logits.assign(1000, 1.0f);
  const boost::shared_ptr<const fcmnet::Action> marked = read(wire(big));
  EXPECT_TRUE(receivedOversized(marked));
  EXPECT_TRUE(marked->logits.empty());
  EXPECT_EQ(calls, 0);  // deserialize() alone: no callback, no default-created message
}
