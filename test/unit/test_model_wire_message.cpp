// The payload of a channel message (fcmnet/core/wire_message.h): the bit packing, and the one check
// of its sizes and values (wireMessageError) with what RobotStep::runChannel does with a message
// it fails (the chain protocol's validateChainMessage applies it too: test_protocol_chain).
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "fcmnet/core/actor_model.h"
#include "fcmnet/core/init.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/wire_message.h"

namespace fcmnet {
namespace {

TEST(WireMessage, PackBits) {
  float v[20], w[20];
  for (int j = 0; j < 20; ++j) v[j] = (j * 7 % 3 == 0) ? 1.f : -1.f;
  uint8_t b[3];
  packBits(v, 20, b);
  unpackBits(b, 20, w);
  for (int j = 0; j < 20; ++j) EXPECT_EQ(v[j], w[j]);
  EXPECT_EQ(b[0] & 1, 1);   // v[0] = +1 is bit 0 of byte 0
  EXPECT_EQ(b[2] >> 4, 0);  // the unused bits of the last byte are 0
}

WireMessage real(int hidden) {
  WireMessage w;
  w.h.assign(size_t(hidden), 0.5f);
  w.c.assign(size_t(hidden), -2.f);
  return w;
}

WireMessage binary(int bytes) {
  WireMessage w;
  w.bits.assign(size_t(bytes), 0x5a);
  return w;
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

// Real-valued: h and c of `hidden` floats each, all finite, no bits. Binarized: ceil(bits/8)
// bytes, no h and no c. Each error says what is wrong.
TEST(WireMessage, ErrorNamesWhatIsWrong) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  EXPECT_EQ(wireMessageError(real(3), 3, 0), "");
  // values of any size are the protocol's bound to check (validateChainMessage), not this one's
  WireMessage big = real(3);
  big.c[1] = 1e30f;
  EXPECT_EQ(wireMessageError(big, 3, 0), "");
  WireMessage w = real(3);
  w.h.pop_back();
  EXPECT_TRUE(contains(wireMessageError(w, 3, 0), "h and c need 3 floats each (got 2 and 3"));
  w = real(3);
  w.c.push_back(0.f);
  EXPECT_TRUE(contains(wireMessageError(w, 3, 0), "(got 3 and 4"));
  w = real(3);
  w.bits.push_back(1);
  EXPECT_TRUE(contains(wireMessageError(w, 3, 0), "1 bytes of bits"));
  EXPECT_TRUE(contains(wireMessageError(WireMessage{}, 3, 0), "(got 0 and 0"));
  for (size_t at : {size_t(0), size_t(2)})
    for (float bad : {nan, inf, -inf})
      for (bool in_c : {false, true}) {
        w = real(3);
        (in_c ? w.c : w.h)[at] = bad;
        EXPECT_EQ(wireMessageError(w, 3, 0), "non-finite value at index " + std::to_string(at))
            << (in_c ? "c" : "h") << "[" << at << "] = " << bad;
      }
  // binarized, 20 bits: 3 bytes
  EXPECT_EQ(wireMessageError(binary(3), 3, 20), "");
  EXPECT_EQ(wireMessageError(binary(1), 3, 8), "");
  EXPECT_EQ(wireMessageError(binary(2), 3, 9), "");
  for (int bytes : {0, 2, 4})
    EXPECT_TRUE(contains(wireMessageError(binary(bytes), 3, 20),
                         "binarized message needs 3 bytes of bits and no h/c (got " +
                             std::to_string(bytes) + " bytes"))
        << bytes;
  w = binary(3);
  w.h.assign(3, 0.f);
  EXPECT_TRUE(contains(wireMessageError(w, 3, 20), "3+0 floats"));
  w = binary(3);
  w.c.assign(3, 0.f);
  EXPECT_TRUE(contains(wireMessageError(w, 3, 20), "0+3 floats"));
  EXPECT_TRUE(contains(wireMessageError(real(3), 3, 20), "got 0 bytes, 3+3 floats"));
}

ActorModel makeActor(const ModelConfig& c) {
  Parameters<float> p(actorSpec(c).layout());
  initParameters(actorSpec(c), p, 7);
  return ActorModel(c, std::move(p));
}

// RobotStep::runChannel takes what wireMessageError passes and refuses what it fails, with its
// words, the channel's cell still to run.
TEST(WireMessage, RobotStepRefusesWhatTheCheckFails) {
  for (int bits : {0, 20}) {
    ModelConfig c;
    c.bits = bits;
    const ActorModel model = makeActor(c);
    const int H = c.hidden;
    std::vector<WireMessage> cases = {real(H), binary(3), real(H - 1), binary(2), WireMessage{}};
    WireMessage nan = real(H);
    nan.c[5] = std::numeric_limits<float>::quiet_NaN();
    WireMessage both = binary(3);
    both.c.assign(size_t(H), 0.f);  // bits and a c
    cases.push_back(nan);
    cases.push_back(both);
    for (size_t i = 0; i < cases.size(); ++i) {
      RobotStep r(model, 2);  // fixed order: channel 0's chain is 1 2 3 4 0
      const std::vector<float> obs(size_t(c.obsDim()), 0.25f);
      r.begin(obs.data(), {1, 2, 3});
      ASSERT_EQ(r.position(0), 1);
      const std::string why = wireMessageError(cases[i], H, bits);
      if (why.empty()) {
        EXPECT_NO_THROW(r.runChannel(0, &cases[i])) << "bits " << bits << ", case " << i;
        continue;
      }
      try {
        r.runChannel(0, &cases[i]);
        ADD_FAILURE() << "bits " << bits << ", case " << i << " accepted: " << why;
      } catch (const std::invalid_argument& e) {
        EXPECT_EQ(std::string(e.what()), "RobotStep: message on channel 0: " + why);
      }
      EXPECT_FALSE(r.channelDone(0)) << "bits " << bits << ", case " << i;
    }
  }
}

}  // namespace
}  // namespace fcmnet
