// The micromanagement engine's step does not allocate (env.h): counted by replacing the global
// operator new in this test program.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>
#include <vector>

#include "smac_test_util.h"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
}  // namespace

void* operator new(std::size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}

namespace fcmnet::smac {
namespace {

// Every step of whole episodes of random legal actions, with its observations, state and masks,
// on each of the seven maps: no allocation.
TEST(SmacAlloc, StepObservationsStateAndMasksDoNotAllocate) {
  const UnitCatalog c = test::shippedUnits();
  for (const std::string& name : paperMaps()) {
    SCOPED_TRACE(name);
    Env env(test::shippedMap(name, c), c, 1);
    std::vector<float> obs(size_t(env.numAgents() * env.obsDim())), st(size_t(env.stateDim()));
    std::vector<uint8_t> mask(size_t(env.numAgents() * env.numActions()));
    std::vector<int> actions(size_t(env.numAgents()));
    Rng rng(2);
    long steps = 0;
    for (int episode = 0; episode < 2; ++episode) {
      if (episode > 0) env.reset();
      while (!env.ended()) {
        g_allocations = 0;
        g_counting = true;
        env.availActions(mask.data());
        for (int a = 0; a < env.numAgents(); ++a) {  // a random available action, no vector
          const uint8_t* m = &mask[size_t(a * env.numActions())];
          int n = 0;
          for (int k = 0; k < env.numActions(); ++k) n += m[k];
          int pick = int(rng.uniformInt(uint64_t(n)));
          for (int k = 0; k < env.numActions(); ++k)
            if (m[k] && pick-- == 0) actions[size_t(a)] = k;
        }
        env.step(actions.data());
        env.observations(obs.data());
        env.state(st.data());
        g_counting = false;
        ASSERT_EQ(g_allocations.load(), 0) << "step " << env.episodeStep();
        ++steps;
      }
    }
    EXPECT_GT(steps, 2);
  }
  // The counter works.
  g_counting = true;
  std::vector<int>* v = new std::vector<int>(100);
  g_counting = false;
  EXPECT_GE(g_allocations.load(), 1);
  delete v;
}

}  // namespace
}  // namespace fcmnet::smac
