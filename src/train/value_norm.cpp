#include "fcmnet/train/value_norm.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace fcmnet::train {

void ValueNormalizer::update(const float* x, size_t n, const uint8_t* active) {
  double s = 0, s2 = 0;
  size_t count = 0;
  for (size_t i = 0; i < n; ++i) {
    if (active && !active[i]) continue;
    s += double(x[i]);
    s2 += double(x[i]) * double(x[i]);
    ++count;
  }
  if (count == 0) return;
  m1_ = beta_ * m1_ + (1 - beta_) * (s / double(count));
  m2_ = beta_ * m2_ + (1 - beta_) * (s2 / double(count));
  debias_ = beta_ * debias_ + (1 - beta_);
}

double ValueNormalizer::mean() const {
  return m1_ / std::max(debias_, 1e-5);
}

double ValueNormalizer::stddev() const {
  const double mu = mean();
  return std::sqrt(std::max(m2_ / std::max(debias_, 1e-5) - mu * mu, 1e-2));
}

void ValueNormalizer::normalize(float* x, size_t n) const {
  const double mu = mean(), inv = 1.0 / stddev();
  for (size_t i = 0; i < n; ++i) x[i] = static_cast<float>((double(x[i]) - mu) * inv);
}

void ValueNormalizer::denormalize(float* x, size_t n) const {
  const double mu = mean(), sd = stddev();
  for (size_t i = 0; i < n; ++i) x[i] = static_cast<float>(double(x[i]) * sd + mu);
}

std::string ValueNormalizer::saveState() const {
  const double d[4] = {beta_, m1_, m2_, debias_};
  return std::string("FCMVNRM1") + std::string(reinterpret_cast<const char*>(d), sizeof(d));
}

void ValueNormalizer::loadState(const std::string& bytes) {
  if (bytes.size() != 8 + 4 * sizeof(double) || bytes.compare(0, 8, "FCMVNRM1") != 0)
    throw std::runtime_error("value normaliser state: malformed (" + std::to_string(bytes.size()) +
                             " bytes)");
  double d[4];
  std::memcpy(d, bytes.data() + 8, sizeof(d));
  beta_ = d[0];
  m1_ = d[1];
  m2_ = d[2];
  debias_ = d[3];
}

}  // namespace fcmnet::train
