// fcmnet::PublishedRegistry: a process's own live published objects, recognised by address and
// type, registered for their lifetime.
#include <gtest/gtest.h>

#include <memory>
#include <thread>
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
  fcmnet::PublishedRegistry reg;
  auto m = std::make_unique<Msg>();
  m->step = 7;
  m->data = {1.f, 2.f};
  EXPECT_FALSE(reg.contains<Msg>(m.get()));
  reg.add<Msg>(m.get());
  EXPECT_TRUE(reg.contains<Msg>(m.get()));
  // The same content in another object (what a TCPROS subscriber deserializes) is not own.
  auto copy = std::make_unique<Msg>(*m);
  EXPECT_FALSE(reg.contains<Msg>(copy.get()));
  EXPECT_FALSE(reg.contains<Msg>(nullptr));
  reg.remove<Msg>(m.get());
}

TEST(PublishedRegistry, RecognisesOnlyTheRegisteredType) {
  fcmnet::PublishedRegistry reg;
  auto m = std::make_unique<Msg>();
  reg.add<Msg>(m.get());
  // Its first member lives at the same address: as another type it is not recognised.
  const Other* alias = reinterpret_cast<const Other*>(m.get());
  EXPECT_FALSE(reg.contains<Other>(alias));
  // Nor does removing the other type remove it.
  reg.remove<Other>(alias);
  EXPECT_TRUE(reg.contains<Msg>(m.get()));
  reg.remove<Msg>(m.get());
}

TEST(PublishedRegistry, ForgetsARemovedObjectAndItsAddressReused) {
  fcmnet::PublishedRegistry reg;
  std::vector<const Msg*> freed;
  for (int i = 0; i < 64; ++i) {
    auto m = std::make_unique<Msg>();
    reg.add<Msg>(m.get());
    EXPECT_EQ(reg.size(), 1u);
    reg.remove<Msg>(m.get());  // before it is freed, as the owner must
    EXPECT_EQ(reg.size(), 0u);
    freed.push_back(m.get());
  }
  // The allocator hands the freed blocks out again: a fresh object there is not recognised.
  size_t reused = 0;
  std::vector<std::unique_ptr<Msg>> fresh;
  for (int k = 0; k < 64; ++k) {
    fresh.push_back(std::make_unique<Msg>());
    for (const Msg* a : freed)
      if (fresh.back().get() == a) {
        ++reused;
        EXPECT_FALSE(reg.contains<Msg>(fresh.back().get()));
      }
  }
  EXPECT_GT(reused, 0u);  // the case above happened
}

TEST(PublishedRegistry, HoldsExactlyTheLiveObjects) {
  fcmnet::PublishedRegistry reg;
  std::vector<std::unique_ptr<Msg>> live;
  for (int i = 0; i < 100; ++i) {
    live.push_back(std::make_unique<Msg>());
    reg.add<Msg>(live.back().get());
    reg.add<Msg>(live.back().get());  // twice: one entry
  }
  EXPECT_EQ(reg.size(), 100u);
  for (int i = 0; i < 100; i += 2) reg.remove<Msg>(live[i].get());
  EXPECT_EQ(reg.size(), 50u);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(reg.contains<Msg>(live[i].get()), i % 2 == 1) << i;
  for (int i = 1; i < 100; i += 2) reg.remove<Msg>(live[i].get());
  EXPECT_EQ(reg.size(), 0u);
}

TEST(PublishedRegistry, ThreadsAddAndRemoveTheirOwn) {
  fcmnet::PublishedRegistry reg;
  auto work = [&reg](int rounds, bool* ok) {
    for (int r = 0; r < rounds; ++r) {
      auto m = std::make_unique<Msg>();
      reg.add<Msg>(m.get());
      if (!reg.contains<Msg>(m.get())) *ok = false;
      reg.remove<Msg>(m.get());
      if (reg.contains<Msg>(m.get())) *ok = false;
    }
  };
  bool ok1 = true, ok2 = true;
  std::thread t1(work, 20000, &ok1), t2(work, 20000, &ok2);
  t1.join();
  t2.join();
  EXPECT_TRUE(ok1);
  EXPECT_TRUE(ok2);
  EXPECT_EQ(reg.size(), 0u);
}

}  // namespace
