#include "fcmnet/core/init.h"

#include <Eigen/QR>
#include <cmath>
#include <vector>

#include "fcmnet/core/random.h"

namespace fcmnet {

void orthogonalInit(double* w, int rows, int cols, double gain, uint64_t seed) {
  Rng rng(seed);
  const int big = std::max(rows, cols), small = std::min(rows, cols);
  Eigen::MatrixXd a(big, small);
  for (int j = 0; j < small; ++j)
    for (int i = 0; i < big; ++i) a(i, j) = rng.normal();
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(a);
  Eigen::MatrixXd q = qr.householderQ() * Eigen::MatrixXd::Identity(big, small);
  // sign correction (as in torch.nn.init.orthogonal_) so that Q is uniformly distributed
  const Eigen::MatrixXd r = qr.matrixQR().topRows(small).template triangularView<Eigen::Upper>();
  for (int j = 0; j < small; ++j)
    if (r(j, j) < 0) q.col(j) = -q.col(j);
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j)
      w[size_t(i) * cols + j] = gain * (rows >= cols ? q(i, j) : q(j, i));
}

template <typename T>
void initParameters(const NetworkSpec& spec, Parameters<T>& params, uint64_t seed) {
  if (params.size() != spec.layout().size())
    throw std::invalid_argument("initParameters: parameters are not laid out for " + spec.prefix);
  const int H = spec.hidden;
  uint64_t idx = 0;
  for (const TensorInfo& t : params.tensors()) {
    T* d = params.data() + t.offset;
    const uint64_t tseed = counterHash(seed, 0x696e6974ULL, idx++);
    const std::string& nm = t.name;
    auto endsWith = [&](const std::string& s) {
      return nm.size() >= s.size() && nm.compare(nm.size() - s.size(), s.size(), s) == 0;
    };
    if (endsWith(".weight_ih") || endsWith(".weight_hh")) {
      Rng rng(tseed);
      const double lim = 1.0 / std::sqrt(double(H));
      for (size_t i = 0; i < t.size; ++i) d[i] = static_cast<T>(rng.uniform(-lim, lim));
    } else if (endsWith(".bias_ih")) {
      for (size_t i = 0; i < t.size; ++i)
        d[i] = (i >= size_t(H) && i < size_t(2 * H)) ? T(1) : T(0);
    } else if (t.shape.size() == 1 || endsWith(".encoder_fourier.weight")) {
      for (size_t i = 0; i < t.size; ++i) d[i] = T(0);
    } else {
      const double gain = (spec.prefix == "actor" && nm == "actor.head.weight") ? 0.01 : 1.0;
      std::vector<double> w(t.size);
      orthogonalInit(w.data(), t.shape[0], t.shape[1], gain, tseed);
      for (size_t i = 0; i < t.size; ++i) d[i] = static_cast<T>(w[i]);
    }
  }
}

template void initParameters<float>(const NetworkSpec&, Parameters<float>&, uint64_t);
template void initParameters<double>(const NetworkSpec&, Parameters<double>&, uint64_t);

}  // namespace fcmnet
