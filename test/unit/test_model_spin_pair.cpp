// The spin pair (fcmnet/core/spin_pair.h), TeamForward's helper thread: part 0 on the caller and
// part 1 on the helper, both done when run() returns, at the same time (each waits for the
// other); exceptions (part 0's first) with the pair usable after; the hand-off when the helper
// spins and when it has fallen asleep; destruction while it spins or sleeps.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>

#include "fcmnet/core/spin_pair.h"

namespace fcmnet {
namespace {

using Clock = std::chrono::steady_clock;

// Part 0 on the calling thread, part 1 on one helper thread (the same one every run), each once
// per run, and both finished (their writes visible) when run() returns.
TEST(SpinPair, RunsPartZeroHereAndPartOneOnTheHelper) {
  SpinPair pair(200);
  std::thread::id helper;
  for (int rep = 0; rep < 100; ++rep) {
    int part0 = 0, part1 = 0;  // plain ints: run()'s return must publish part 1's write
    std::thread::id who0, who1;
    pair.run([&](int part) {
      if (part == 0) {
        ++part0;
        who0 = std::this_thread::get_id();
      } else {
        ++part1;
        who1 = std::this_thread::get_id();
      }
    });
    ASSERT_EQ(part0, 1) << "run " << rep;
    ASSERT_EQ(part1, 1) << "run " << rep;
    EXPECT_EQ(who0, std::this_thread::get_id());
    EXPECT_NE(who1, std::this_thread::get_id());
    if (rep == 0) helper = who1;
    EXPECT_EQ(who1, helper) << "run " << rep;
  }
}

// The two parts run at the same time: each announces itself and waits for the other (at most
// 10 s, which a pair that ran them one after the other would spend and then fail).
TEST(SpinPair, RunsThePartsAtTheSameTime) {
  SpinPair pair(0);  // the helper asleep before each run: woken, it still meets part 0
  for (int rep = 0; rep < 20; ++rep) {
    std::atomic<bool> here{false}, there{false};
    std::atomic<bool> met0{false}, met1{false};
    pair.run([&](int part) {
      std::atomic<bool>& mine = part == 0 ? here : there;
      std::atomic<bool>& other = part == 0 ? there : here;
      mine.store(true);
      const auto until = Clock::now() + std::chrono::seconds(10);
      while (!other.load() && Clock::now() < until) std::this_thread::yield();
      (part == 0 ? met0 : met1).store(other.load());
    });
    EXPECT_TRUE(met0.load()) << "run " << rep;
    EXPECT_TRUE(met1.load()) << "run " << rep;
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
}

// An exception of either part reaches the caller once both parts are done; with both throwing,
// part 0's; the next run works.
TEST(SpinPair, RethrowsPartZerosExceptionFirst) {
  SpinPair pair(200);
  auto thrown = [&](bool throw0, bool throw1) {
    std::atomic<int> done{0};
    try {
      pair.run([&](int part) {
        if (part == 1) std::this_thread::sleep_for(std::chrono::milliseconds(2));
        ++done;
        if (part == 0 && throw0) throw std::runtime_error("part 0");
        if (part == 1 && throw1) throw std::runtime_error("part 1");
      });
    } catch (const std::runtime_error& e) {
      EXPECT_EQ(done.load(), 2) << e.what();
      return std::string(e.what());
    }
    EXPECT_EQ(done.load(), 2);
    return std::string("none");
  };
  EXPECT_EQ(thrown(false, false), "none");
  EXPECT_EQ(thrown(true, false), "part 0");
  EXPECT_EQ(thrown(false, true), "part 1");
  EXPECT_EQ(thrown(true, true), "part 0");
  EXPECT_EQ(thrown(false, false), "none");  // an old error is not thrown again
}

// The hand-off with the helper spinning (a run every few microseconds), and after pauses longer
// than its spin, asleep (spin 0: asleep at once): every run runs both parts once. A lost
// wake-up hangs here.
TEST(SpinPair, HandsOverWhetherTheHelperSpinsOrSleeps) {
  for (double spin : {0.0, 20.0, 2000.0}) {
    SpinPair pair(spin);
    int count0 = 0, count1 = 0;
    const int reps = 1000;
    for (int rep = 0; rep < reps; ++rep) {
      pair.run([&](int part) { ++(part == 0 ? count0 : count1); });
      if (rep % 250 == 249) std::this_thread::sleep_for(std::chrono::microseconds(3000));
    }
    EXPECT_EQ(count0, reps) << "spin " << spin;
    EXPECT_EQ(count1, reps) << "spin " << spin;
  }
}

// Destroying the pair joins its helper, whether it spins, sleeps or never ran a job.
TEST(SpinPair, StopsWhetherTheHelperSpinsOrSleeps) {
  for (int rep = 0; rep < 20; ++rep) {
    { SpinPair never(rep % 2 ? 0.0 : 1e6); }
    auto pair = std::make_unique<SpinPair>(rep % 2 ? 0.0 : 1e6);
    int n = 0;
    pair->run([&](int part) { n += part + 1; });
    EXPECT_EQ(n, 3);
    if (rep % 4 == 1) std::this_thread::sleep_for(std::chrono::microseconds(500));  // asleep
    pair.reset();
  }
}

}  // namespace
}  // namespace fcmnet
