#pragma once
/// @file step_key.h
/// Everything random inside the actor is a pure function of a StepKey (docs/design.md §4): the
/// robot order of a step, the message-loss mask and the binarization noise. A distributed robot,
/// the rollout and the training forward all derive the same values without sending them around.

#include <cstdint>
#include <vector>

namespace fcmnet {

/// The key of one sample: (run seed, globally unique episode id, step in episode).
struct StepKey {
  uint64_t seed = 0;
  uint64_t episode = 0;
  uint64_t step = 0;
};

/// Tags mixed into the seed so that each purpose draws independent numbers.
namespace key_tags {
constexpr uint64_t kOrder = 0x6f72646572000001ULL;
constexpr uint64_t kLoss = 0x6c6f737300000002ULL;
constexpr uint64_t kBinarize = 0x62696e6172000003ULL;
constexpr uint64_t kAction = 0x616374696f6e0004ULL;
constexpr uint64_t kBitDrop = 0x6269746472000005ULL;
}  // namespace key_tags

/// The robot order of a step: identity when `random` is false, else a permutation of 0..n-1
/// drawn (Fisher-Yates) from (seed, episode, step). Every robot computes the same one locally.
std::vector<int> robotOrder(const StepKey& key, int n, bool random);
/// Same, into `out[n]`, without allocating.
void robotOrder(const StepKey& key, int n, bool random, int* out);

/// Chain of channel k for a robot order: `order` without robot k, then k last. With the identity
/// order, n = 5: ch0 = [1,2,3,4,0], ch4 = [0,1,2,3,4]. Writes order.size() robots.
void channelChain(int k, const std::vector<int>& order, int* chain_out);
void channelChain(int k, const int* order, int n, int* chain_out);

/// Whether the message into the cell at `position` (1..n-1, index in the chain of the RECEIVING
/// cell) of `channel` is lost, with probability p, independently for every message and step.
bool messageLost(const StepKey& key, int channel, int position, double p);

/// The uniform in [0, 1) of the stochastic binarizer for bit `bit` of the message into the cell at
/// `position` of `channel`.
double binarizeUniform(const StepKey& key, int channel, int position, int bit);

/// The uniform in [0, 1) that decides whether bit `bit` of that message is dropped
/// (ForwardArgs::bit_drop_prob; independent of the binarizer's).
double bitDropUniform(const StepKey& key, int channel, int position, int bit);

/// The stochastic binarizer of docs/design.md §2: +1 with probability (1+x)/2, else -1 (given the
/// uniform u). At evaluation (`stochastic` false): sign(x), with sign(0) = +1.
template <typename T>
inline T binarize(T x, double u, bool stochastic) {
  if (!stochastic) return x >= T(0) ? T(1) : T(-1);
  return u < (1.0 + static_cast<double>(x)) * 0.5 ? T(1) : T(-1);
}

/// The uniform used to sample robot `robot`'s action at a step (training / non-greedy execution).
double actionUniform(const StepKey& key, int robot);

/// Where step (episode, step) stands against a receiver's reference step (its current step, else
/// the last one it finished; `have_ref` false: none yet, everything is kAhead): before it, it, at
/// most `max_ahead` steps ahead in the same episode or among the first `max_ahead` steps of the
/// next episode, or further. The chain protocol's step window (ChainProtocol::receive) and
/// ReplayGuard's (team_auth.h).
enum class StepWindow { kPast, kCurrent, kAhead, kTooFar };
/// The one step window's `max_ahead` of the team's receivers: the robots' channel messages and
/// observations (ChainProtocol::kMaxStepsAhead), ReplayGuard's and the world's actions
/// (sim::checkAction). A constant, not a parameter, so that they cannot disagree.
constexpr uint64_t kStepWindowAhead = 2;
StepWindow stepWindow(bool have_ref, uint64_t ref_episode, uint64_t ref_step, uint64_t episode,
                      uint64_t step, uint64_t max_ahead);

}  // namespace fcmnet
