#include "fcmnet/core/step_key.h"

#include <stdexcept>

#include "fcmnet/core/random.h"

namespace fcmnet {

void robotOrder(const StepKey& key, int n, bool random, int* out) {
  for (int i = 0; i < n; ++i) out[i] = i;
  if (!random) return;
  // Fisher-Yates from the top, one counter-based draw per swap.
  for (int i = n - 1; i > 0; --i) {
    const double u = counterUniform(key.seed ^ key_tags::kOrder, key.episode, key.step, i);
    int j = static_cast<int>(u * (i + 1));
    if (j > i) j = i;
    std::swap(out[i], out[j]);
  }
}

std::vector<int> robotOrder(const StepKey& key, int n, bool random) {
  std::vector<int> out(n);
  robotOrder(key, n, random, out.data());
  return out;
}

void channelChain(int k, const int* order, int n, int* chain_out) {
  int m = 0;
  bool found = false;
  for (int i = 0; i < n; ++i) {
    if (order[i] == k)
      found = true;
    else if (m < n - 1)
      chain_out[m++] = order[i];
  }
  if (!found || m != n - 1)
    throw std::invalid_argument("channelChain: channel " + std::to_string(k) +
                                " is not a robot of the order");
  chain_out[n - 1] = k;
}

void channelChain(int k, const std::vector<int>& order, int* chain_out) {
  channelChain(k, order.data(), static_cast<int>(order.size()), chain_out);
}

bool messageLost(const StepKey& key, int channel, int position, double p) {
  if (p <= 0.0) return false;
  return counterUniform(key.seed ^ key_tags::kLoss, key.episode, key.step,
                        static_cast<uint64_t>(channel), static_cast<uint64_t>(position)) < p;
}

double binarizeUniform(const StepKey& key, int channel, int position, int bit) {
  return counterUniform(key.seed ^ key_tags::kBinarize, key.episode, key.step,
                        static_cast<uint64_t>(channel),
                        (static_cast<uint64_t>(position) << 32) | static_cast<uint32_t>(bit));
}

double bitDropUniform(const StepKey& key, int channel, int position, int bit) {
  return counterUniform(key.seed ^ key_tags::kBitDrop, key.episode, key.step,
                        static_cast<uint64_t>(channel),
                        (static_cast<uint64_t>(position) << 32) | static_cast<uint32_t>(bit));
}

double actionUniform(const StepKey& key, int robot) {
  return counterUniform(key.seed ^ key_tags::kAction, key.episode, key.step,
                        static_cast<uint64_t>(robot));
}

StepWindow stepWindow(bool have_ref, uint64_t ref_episode, uint64_t ref_step, uint64_t episode,
                      uint64_t step, uint64_t max_ahead) {
  if (!have_ref) return StepWindow::kAhead;
  if (episode < ref_episode || (episode == ref_episode && step < ref_step))
    return StepWindow::kPast;
  if (episode == ref_episode && step == ref_step) return StepWindow::kCurrent;
  const bool near = (episode == ref_episode && step <= ref_step + max_ahead) ||
                    (episode == ref_episode + 1 && step < max_ahead);
  return near ? StepWindow::kAhead : StepWindow::kTooFar;
}

}  // namespace fcmnet
