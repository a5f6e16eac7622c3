// fcmnet::PublishedRegistry: a process's own published objects, recognised by address and type.
#include <gtest/gtest.h>

#include <memory>
#include <vector>

#include "fcmnet/core/published_registry.h"

namespace {

struct Msg {
  int step = 0;
  std::vector<float> data;
};
struct Other {
  int step = 0;
};

TEST(PublishedRegistry, RecognisesARegisteredObjectNotACopy) {
  fcmnet::PublishedRegistry reg(8);
  auto m = std::make_shared<Msg>();
  m->step = 7;
  m->data = {1.f, 2.f};
  reg.add<Msg>(m);
  EXPECT_TRUE(reg.contains<Msg>(m.get()));
  // The same content in another object (what a TCPROS subscriber deserializes) is not own.
  auto copy = std::make_shared<Msg>(*m);
  EXPECT_FALSE(reg.contains<Msg>(copy.get()));
  EXPECT_FALSE(reg.contains<Msg>(nullptr));
}

TEST(PublishedRegistry, RecognisesOnlyTheRegisteredType) {
  fcmnet::PublishedRegistry reg(8);
  auto m = std::make_shared<Msg>();
  reg.add<Msg>(m);
  // Its first member lives at the same address: as another type it is not recognised.
  const Other* alias = reinterpret_cast<const Other*>(m.get());
  EXPECT_FALSE(reg.contains<Other>(alias));
}

TEST(PublishedRegistry, KeepsTheObjectAliveWhileRegistered) {
  fcmnet::PublishedRegistry reg(4);
  std::weak_ptr<Msg> weak;
  {
    auto m = std::make_shared<Msg>();
    weak = m;
    reg.add<Msg>(m);
  }
  EXPECT_FALSE(weak.expired());  // the publisher let go; the registry holds it
}

TEST(PublishedRegistry, EvictionKeepsItBoundedAndForgetsTheEvicted) {
  const size_t cap = 16;
  fcmnet::PublishedRegistry reg(cap);
  std::vector<std::weak_ptr<Msg>> weak;
  std::vector<const Msg*> addr;
  for (size_t i = 0; i < 3 * cap; ++i) {
    auto m = std::make_shared<Msg>();
    m->step = static_cast<int>(i);
    weak.push_back(m);
    addr.push_back(m.get());
    reg.add<Msg>(m);
    EXPECT_LE(reg.size(), cap);
  }
  EXPECT_EQ(reg.size(), cap);
  for (size_t i = 0; i < 3 * cap; ++i) {
    const bool kept = i >= 2 * cap;  // the last `cap`
    EXPECT_EQ(!weak[i].expired(), kept) << i;
    if (kept) {
      EXPECT_TRUE(reg.contains<Msg>(addr[i])) << i;
    }
  }
  // An evicted object's address, taken by a fresh object (the allocator reuses freed blocks of
  // the same size), is not recognised.
  size_t reused = 0;
  std::vector<std::shared_ptr<Msg>> fresh;
  for (size_t k = 0; k < 4 * cap; ++k) {
    fresh.push_back(std::make_shared<Msg>());
    for (size_t i = 0; i < 2 * cap; ++i)
      if (fresh.back().get() == addr[i]) {
        ++reused;
        EXPECT_FALSE(reg.contains<Msg>(fresh.back().get())) << "evicted address " << i;
      }
  }
  for (size_t i = 0; i < 2 * cap; ++i) EXPECT_FALSE(reg.contains<Msg>(addr[i])) << i;
  RecordProperty("reused_addresses", static_cast<int>(reused));
}

TEST(PublishedRegistry, RegisteringTwiceKeepsOneEntry) {
  fcmnet::PublishedRegistry reg(2);
  auto a = std::make_shared<Msg>(), b = std::make_shared<Msg>();
  reg.add<Msg>(a);
  reg.add<Msg>(a);
  reg.add<Msg>(b);
  EXPECT_EQ(reg.size(), 2u);
  EXPECT_TRUE(reg.contains<Msg>(a.get()));
  EXPECT_TRUE(reg.contains<Msg>(b.get()));
}

}  // namespace
