#include "fcmnet/train/optim.h"

#include <cmath>
#include <cstring>
#include <stdexcept>

namespace fcmnet::train {

Adam::Adam(size_t num_params, const AdamOptions& opts)
    : opts_(opts), m_(num_params, 0.0f), v_(num_params, 0.0f) {}

Adam::StepConstants Adam::beginStep(double lr) {
  ++t_;
  // As PyTorch: the scalars β and 1-β are computed in double, then used as float.
  StepConstants k;
  k.b1 = static_cast<float>(opts_.beta1);
  k.b2 = static_cast<float>(opts_.beta2);
  k.omb1 = static_cast<float>(1.0 - opts_.beta1);
  k.omb2 = static_cast<float>(1.0 - opts_.beta2);
  const double bc1 = 1.0 - std::pow(opts_.beta1, double(t_));
  const double bc2 = 1.0 - std::pow(opts_.beta2, double(t_));
  k.step_size = static_cast<float>(lr / bc1);
  k.inv_bc2_sqrt = static_cast<float>(1.0 / std::sqrt(bc2));
  k.eps = static_cast<float>(opts_.eps);
  return k;
}

void Adam::applyStep(const StepConstants& k, float* params, const float* grads, size_t i0,
                     size_t i1) {
  const float b1 = k.b1, b2 = k.b2, omb1 = k.omb1, omb2 = k.omb2;
  const float step_size = k.step_size, inv_bc2_sqrt = k.inv_bc2_sqrt, eps = k.eps;
  float* m = m_.data();
  float* v = v_.data();
  for (size_t i = i0; i < i1; ++i) {
    const float g = grads[i];
    m[i] = b1 * m[i] + omb1 * g;
    v[i] = b2 * v[i] + omb2 * g * g;
    const float denom = std::sqrt(v[i]) * inv_bc2_sqrt + eps;
    params[i] -= step_size * m[i] / denom;
  }
}

void Adam::step(float* params, const float* grads, double lr) {
  const StepConstants k = beginStep(lr);
  applyStep(k, params, grads, 0, m_.size());
}

void Adam::step(float* params, float* grads, double lr, const ParallelFor& pf,
                const float* grad_scale) {
  const StepConstants k = beginStep(lr);
  // 8 ranges of whole cache lines: 4 per thread at 2 threads.
  parallelRanges(pf, m_.size(), 8, 16, [&](size_t i0, size_t i1) {
    if (grad_scale) {
      const float scale = *grad_scale;
      for (size_t i = i0; i < i1; ++i) grads[i] *= scale;
    }
    applyStep(k, params, grads, i0, i1);
  });
}

namespace {
constexpr char kAdamMagic[8] = {'F', 'C', 'M', 'A', 'D', 'A', 'M', '1'};

template <typename T>
void put(std::string& s, const T& x) {
  s.append(reinterpret_cast<const char*>(&x), sizeof(T));
}
template <typename T>
T take(const std::string& s, size_t& off) {
  if (off + sizeof(T) > s.size()) throw std::runtime_error("Adam state: truncated");
  T x;
  std::memcpy(&x, s.data() + off, sizeof(T));
  off += sizeof(T);
  return x;
}
}  // namespace

std::string Adam::saveState() const {
  std::string s(kAdamMagic, sizeof(kAdamMagic));
  put<uint64_t>(s, m_.size());
  put<int64_t>(s, t_);
  put<double>(s, opts_.beta1);
  put<double>(s, opts_.beta2);
  put<double>(s, opts_.eps);
  s.append(reinterpret_cast<const char*>(m_.data()), m_.size() * sizeof(float));
  s.append(reinterpret_cast<const char*>(v_.data()), v_.size() * sizeof(float));
  return s;
}

void Adam::loadState(const std::string& bytes) {
  if (bytes.size() < sizeof(kAdamMagic) || std::memcmp(bytes.data(), kAdamMagic, 8) != 0)
    throw std::runtime_error("Adam state: bad magic (not an Adam state blob)");
  size_t off = sizeof(kAdamMagic);
  const uint64_t n = take<uint64_t>(bytes, off);
  if (n != m_.size())
    throw std::runtime_error("Adam state: holds " + std::to_string(n) +
                             " parameters, this optimiser has " + std::to_string(m_.size()));
  const int64_t t = take<int64_t>(bytes, off);
  AdamOptions o;
  o.beta1 = take<double>(bytes, off);
  o.beta2 = take<double>(bytes, off);
  o.eps = take<double>(bytes, off);
  if (bytes.size() != off + 2 * n * sizeof(float))
    throw std::runtime_error("Adam state: size " + std::to_string(bytes.size()) +
                             " bytes, expected " + std::to_string(off + 2 * n * sizeof(float)));
  if (t < 0) throw std::runtime_error("Adam state: negative step count");
  std::memcpy(m_.data(), bytes.data() + off, n * sizeof(float));
  std::memcpy(v_.data(), bytes.data() + off + n * sizeof(float), n * sizeof(float));
  t_ = t;
  opts_ = o;
}

double globalNorm(const std::vector<std::pair<const float*, size_t>>& arrays) {
  double ss = 0;
  for (const auto& [p, n] : arrays)
    for (size_t i = 0; i < n; ++i) ss += double(p[i]) * double(p[i]);
  return std::sqrt(ss);
}

double clipGradNorm(const std::vector<std::pair<float*, size_t>>& arrays, double max_norm) {
  std::vector<std::pair<const float*, size_t>> c;
  c.reserve(arrays.size());
  for (const auto& [p, n] : arrays) c.emplace_back(p, n);
  const double norm = globalNorm(c);
  bool clips = false;
  const float scale = clipScale(norm, max_norm, &clips);
  if (clips)
    for (const auto& [p, n] : arrays)
      for (size_t i = 0; i < n; ++i) p[i] *= scale;
  return norm;
}

float clipScale(double norm, double max_norm, bool* clips) {
  *clips = max_norm > 0 && std::isfinite(norm) && norm > max_norm;
  return *clips ? static_cast<float>(max_norm / (norm + 1e-6)) : 1.0f;
}

double linearSchedule(double start, double end, int64_t step, int64_t total) {
  if (total <= 0 || step >= total) return end;
  if (step <= 0) return start;
  const double f = double(step) / double(total);
  return start + (end - start) * f;
}

}  // namespace fcmnet::train
