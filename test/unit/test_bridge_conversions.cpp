// Channel messages without a master: the payload round trip (real-valued and binarized), every
// branch of validateChannelMessage (the new bounds on |h| and |c| included), and the messages the
// shipped real-valued models send in the arena, all inside those bounds.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <vector>

#include "fcmnet/bridge/conversions.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/team_auth.h"
#include "fcmnet/core/weights_file.h"
#include "fcmnet/sim/arena.h"

using fcmnet::ChannelMessage;
using fcmnet::WireMessage;
using fcmnet::bridge::validateChannelMessage;

namespace {

bool contains(const std::string& s, const std::string& what) {
  return s.find(what) != std::string::npos;
}

/// A valid real-valued message for robot 2 of 4 (H = 3): channel 1, from robot 1, position 2.
ChannelMessage realMessage() {
  ChannelMessage m;
  m.episode = 4;
  m.step = 17;
  m.channel = 1;
  m.sender = 1;
  m.receiver = 2;
  m.position = 2;
  m.h = {0.25f, -0.5f, 0.75f};
  m.c = {1.5f, -2.0f, 0.0f};
  return m;
}

}  // namespace

TEST(ChannelPayload, RealAndBinarizedRoundTrip) {
  WireMessage w;
  w.h = {0.1f, -0.2f, 1.0f, -1.0f};
  w.c = {3.0f, -7.5f, 0.0f, 1e-30f};
  ChannelMessage m;
  fcmnet::bridge::fillChannelPayload(w, m);
  EXPECT_EQ(m.h, w.h);
  EXPECT_EQ(m.c, w.c);
  EXPECT_TRUE(m.bits.empty());
  const WireMessage back = fcmnet::bridge::wireFromChannelMessage(m);
  EXPECT_EQ(back.h, w.h);
  EXPECT_EQ(back.c, w.c);
  EXPECT_FALSE(back.binary());

  WireMessage b;
  b.bits = {0xa5, 0x0f, 0x03};  // 20 bits, LSB first
  ChannelMessage mb;
  fcmnet::bridge::fillChannelPayload(b, mb);
  EXPECT_TRUE(mb.h.empty());
  EXPECT_TRUE(mb.c.empty());
  EXPECT_EQ(mb.bits, b.bits);
  const WireMessage bb = fcmnet::bridge::wireFromChannelMessage(mb);
  EXPECT_EQ(bb.bits, b.bits);
  EXPECT_TRUE(bb.binary());
  // The packed bits are the ±1 message: x >= 0 -> 1.
  const float pm1[20] = {1, -1, 1, -1, -1, 1, -1, 1, 1, 1, 1, 1, -1, -1, -1, -1, 1, 1, -1, -1};
  uint8_t packed[3];
  fcmnet::packBits(pm1, 20, packed);
  EXPECT_EQ(std::vector<uint8_t>(packed, packed + 3), b.bits);
  float un[20];
  fcmnet::unpackBits(packed, 20, un);
  EXPECT_TRUE(std::equal(un, un + 20, pm1));
}

// The tag travels in fcmnet/ChannelMessage's mac and still verifies after the round trip through
// the ROS message (the tag covers the protocol's fields, not the header).
TEST(ChannelPayload, TagSurvivesTheRosMessage) {
  const fcmnet::TeamKey key = fcmnet::randomTeamKey();
  fcmnet::ChainMessage m;
  m.episode = 9;
  m.step = 4;
  m.channel = 1;
  m.sender = 2;
  m.receiver = 0;
  m.position = 2;
  m.payload.h = {0.25f, -0.5f};
  m.payload.c = {1.5f, -2.0f};
  fcmnet::tagChainMessage(key, m);
  const std::vector<uint8_t> mac = m.mac;
  ChannelMessage ros_msg;
  fcmnet::bridge::fillChannelMessage(fcmnet::ChainMessage(m), ros::Time(12, 34), ros_msg);
  EXPECT_EQ(std::vector<uint8_t>(ros_msg.mac.begin(), ros_msg.mac.end()), mac);
  const fcmnet::ChainMessage back =
      fcmnet::bridge::chainFromChannelMessage(ros_msg, "/robot_2/policy");
  EXPECT_EQ(back.mac, mac);
  EXPECT_TRUE(fcmnet::verifyChainMessage(key, back));
  ros_msg.header.stamp = ros::Time(99, 0);  // not covered
  EXPECT_TRUE(
      fcmnet::verifyChainMessage(key, fcmnet::bridge::chainFromChannelMessage(ros_msg, "")));
  ros_msg.c[1] = -2.5f;
  EXPECT_FALSE(
      fcmnet::verifyChainMessage(key, fcmnet::bridge::chainFromChannelMessage(ros_msg, "")));
}

TEST(ChannelValidation, EveryMalformedFieldIsNamed) {
  const ChannelMessage good = realMessage();
  EXPECT_EQ(validateChannelMessage(good, 4, 3, 0, 2), "");
  ChannelMessage m = good;
  m.channel = 4;
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "unknown channel 4 (team of 4)"));
  m = good;
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 3), "receiver 2 is not this robot (3)"));
  m = good;
  m.sender = 4;
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "invalid sender 4"));
  m.sender = 2;  // itself
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "invalid sender 2"));
  m = good;
  m.position = 0;  // the first cell receives nothing
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "invalid chain position 0"));
  m.position = 4;
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "invalid chain position 4"));
  m = good;
  m.h.pop_back();
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "h and c need 3 floats each"));
  m = good;
  m.bits = {1};
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "1 bytes of bits"));
  m = good;
  m.c[1] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "non-finite value at index 1"));
  m = good;
  m.h[2] = -std::numeric_limits<float>::infinity();
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "non-finite value at index 2"));
  // Binarized (20 bits = 3 bytes): bits only.
  ChannelMessage b = good;
  b.h.clear();
  b.c.clear();
  b.bits = {1, 2, 3};
  EXPECT_EQ(validateChannelMessage(b, 4, 3, 20, 2), "");
  b.bits.pop_back();
  EXPECT_TRUE(contains(validateChannelMessage(b, 4, 3, 20, 2), "needs 3 bytes of bits"));
  EXPECT_TRUE(contains(validateChannelMessage(good, 4, 3, 20, 2), "needs 3 bytes of bits"));
}

// Finite but absurd payloads (h = c = 3.4e38) used to pass. An LSTM's h = o * tanh(c) is in
// [-1, 1]; its c grows by at most 1 per cell (|c_t| <= |c_{t-1}| + 1), so a message of a chain of
// at most 16 robots has |c| <= 15: kMaxChannelC = 1e4 leaves a wide margin. Values at the bounds
// pass, anything beyond is rejected, naming the value.
TEST(ChannelValidation, PayloadBeyondTheLstmsRangeIsRejected) {
  EXPECT_EQ(fcmnet::bridge::kMaxChannelH, 1.0f);
  EXPECT_GE(fcmnet::bridge::kMaxChannelC, 15.0f);
  const float cmax = fcmnet::bridge::kMaxChannelC;
  ChannelMessage m = realMessage();
  m.h = {1.0f, -1.0f, 0.0f};
  m.c = {cmax, -cmax, 0.0f};
  EXPECT_EQ(validateChannelMessage(m, 4, 3, 0, 2), "");
  const float huge = 3.4e38f;
  m = realMessage();
  m.h[1] = huge;
  m.c[1] = huge;
  std::string e = validateChannelMessage(m, 4, 3, 0, 2);
  EXPECT_TRUE(contains(e, "h[1]")) << e;
  m = realMessage();
  m.h[0] = std::nextafter(1.0f, 2.0f);
  e = validateChannelMessage(m, 4, 3, 0, 2);
  EXPECT_TRUE(contains(e, "h[0]")) << e;
  EXPECT_TRUE(contains(e, "outside [-1, 1]")) << e;
  m = realMessage();
  m.h[2] = -1.5f;
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "h[2] = -1.5")) << e;
  m = realMessage();
  m.c[2] = std::nextafter(-cmax, -2 * cmax);
  e = validateChannelMessage(m, 4, 3, 0, 2);
  EXPECT_TRUE(contains(e, "c[2]")) << e;
  EXPECT_TRUE(contains(e, "outside [-10000, 10000]")) << e;
  m = realMessage();
  m.c[0] = huge;
  EXPECT_TRUE(contains(validateChannelMessage(m, 4, 3, 0, 2), "c[0] = 3.4e+38")) << e;
}

// The shipped real-valued models in the arena: every message of every chain, for a few episodes
// of the arena's observations and a few steps of absurd ones (the encoder's tanh bounds what the
// cells see), is valid, with |h| <= 1 and |c| <= its chain position, as the LSTM's algebra says.
TEST(ChannelValidation, ShippedModelsMessagesStayInsideTheBounds) {
  int models = 0;
  for (const char* path : {"models/fcmnet_fixed.safetensors", "models/fcmnet_random.safetensors",
                           "models/fcmnet_loss3.safetensors"}) {
    SCOPED_TRACE(path);
    fcmnet::WeightsFile w = fcmnet::loadWeights(path);
    ASSERT_EQ(w.config.bits, 0);
    const fcmnet::ActorModel model(w.config, std::move(w.actor));
    const int n = w.config.num_agents, H = w.config.hidden;
    std::vector<fcmnet::RobotStep> robots;
    for (int i = 0; i < n; ++i) robots.emplace_back(model, i);
    fcmnet::sim::ArenaOptions ao;
    ao.num_agents = n;
    fcmnet::sim::Arena arena(ao, 3);
    std::vector<float> obs(size_t(fcmnet::sim::obsDim(n)));
    float max_h = 0, max_c_over_position = 0;
    int messages = 0;
    for (int t = 0; t < 600; ++t) {
      const fcmnet::StepKey key{9, arena.episode(), uint64_t(arena.stepCount())};
      for (int i = 0; i < n; ++i) {
        arena.observation(i, obs.data());
        if (t >= 590)  // absurd observations
          for (size_t k = 0; k < obs.size(); ++k) obs[k] = (k % 2 ? -1e30f : 1e30f) * float(k + 1);
        robots[size_t(i)].begin(obs.data(), key);
      }
      for (int ch = 0; ch < model.spec().numChannels(); ++ch) {
        std::vector<int> chain(static_cast<size_t>(n));
        for (int i = 0; i < n; ++i) chain[size_t(robots[size_t(i)].position(ch))] = i;
        WireMessage in;
        for (int p = 0; p < n; ++p) {
          const int r = chain[size_t(p)];
          const bool lost = p > 0 && robots[size_t(r)].incomingLost(ch);
          if (p > 0 && !lost) {
            ChannelMessage m;
            m.channel = uint8_t(ch);
            m.sender = uint16_t(chain[size_t(p - 1)]);
            m.receiver = uint16_t(r);
            m.position = uint8_t(p);
            fcmnet::bridge::fillChannelPayload(in, m);
            ASSERT_EQ(validateChannelMessage(m, n, H, 0, r), "") << "step " << t << " ch " << ch;
            for (int j = 0; j < H; ++j) {
              max_h = std::max(max_h, std::fabs(m.h[size_t(j)]));
              max_c_over_position = std::max(max_c_over_position, std::fabs(m.c[size_t(j)]) / p);
            }
            ++messages;
          }
          in = robots[size_t(r)].runChannel(ch, p > 0 && !lost ? &in : nullptr);
        }
      }
      std::vector<int> actions(static_cast<size_t>(n));
      for (int i = 0; i < n; ++i) actions[size_t(i)] = robots[size_t(i)].finish(true).action;
      if (arena.step(actions.data()).done) {
        arena.reset();
        for (auto& r : robots) r.resetMemory();
      }
    }
    EXPECT_GT(messages, 600 * (n - 1));
    EXPECT_LE(max_h, 1.0f);
    EXPECT_LE(max_c_over_position, 1.0f);
    std::printf("%s: %d messages, max |h| %.7f, max |c| / position %.4f\n", path, messages, max_h,
                max_c_over_position);
    ++models;
  }
  EXPECT_EQ(models, 3);
}
