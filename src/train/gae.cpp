#include "fcmnet/train/gae.h"

#include <stdexcept>
#include <string>
#include <vector>

namespace fcmnet::train {

void computeGae(int T, int E, int n, const float* rewards, const float* values,
                const uint8_t* dones, const uint8_t* timeouts, const float* terminal_values,
                const float* last_values, const GaeParams& p, float* advantages, float* returns) {
  if (T <= 0 || E <= 0 || n <= 0)
    throw std::invalid_argument("computeGae: dimensions must be positive (T=" + std::to_string(T) +
                                ", E=" + std::to_string(E) + ", n=" + std::to_string(n) + ")");
  if (!rewards || !values || !dones || !last_values || !advantages || !returns)
    throw std::invalid_argument("computeGae: null array");
  if (p.bootstrap_timeouts && (!timeouts || !terminal_values))
    throw std::invalid_argument(
        "computeGae: bootstrap_timeouts needs the timeouts and terminal_values arrays");
  const size_t row = size_t(E) * n;
  std::vector<double> next_adv(row, 0.0);
  for (int t = T - 1; t >= 0; --t) {
    for (int e = 0; e < E; ++e) {
      const size_t te = size_t(t) * E + e;
      const bool done = dones[te] != 0;
      const bool boot = done && p.bootstrap_timeouts && timeouts[te] != 0;
      for (int i = 0; i < n; ++i) {
        const size_t k = te * n + i;
        const size_t ei = size_t(e) * n + i;
        double v_next;
        if (boot)
          v_next = terminal_values[k];
        else if (done)
          v_next = 0.0;
        else
          v_next = t + 1 < T ? double(values[k + row]) : double(last_values[ei]);
        const double delta = double(rewards[k]) + p.gamma * v_next - double(values[k]);
        const double a = delta + (done ? 0.0 : p.gamma * p.lambda * next_adv[ei]);
        next_adv[ei] = a;
        advantages[k] = static_cast<float>(a);
        returns[k] = static_cast<float>(a + double(values[k]));
      }
    }
  }
}

}  // namespace fcmnet::train
