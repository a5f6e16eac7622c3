// Network's shape: the spec of an actor or critic and its parameter layout, the workspace's
// buffers, the parameters' offsets and their packed copy (Network::makePacked). The forward pass
// is network_forward.cpp, the backward pass network_backward.cpp.
#include "fcmnet/core/network.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

#include "lstm_kernels.h"

namespace fcmnet {

using namespace kernels;

int NetworkSpec::headIn() const {
  switch (variant) {
    case Variant::kFcmnet:
      return (n + 1) * hidden;
    case Variant::kNocomm:
      return hidden;
    case Variant::kCommnet:
      return 2 * hidden;
  }
  return hidden;
}

ParameterLayout NetworkSpec::layout() const {
  ParameterLayout l;
  const std::string p = prefix + ".";
  const int G = 4 * hidden;
  auto cellName = [&](int c) {
    return c == memCell() ? p + "memory" : p + "channel" + std::to_string(c);
  };
  l.add(p + "encoder.weight", {embed, in_dim});
  l.add(p + "encoder.bias", {embed});
  if (fourier > 0) l.add(p + "encoder_fourier.weight", {embed, fourierDim()});
  for (int c = 0; c < numCells(); ++c) l.add(cellName(c) + ".weight_ih", {G, embed});
  for (int c = 0; c < numCells(); ++c) l.add(cellName(c) + ".bias_ih", {G});
  for (int c = 0; c < numCells(); ++c) l.add(cellName(c) + ".bias_hh", {G});
  for (int c = 0; c < numCells(); ++c) l.add(cellName(c) + ".weight_hh", {G, hidden});
  if (variant == Variant::kCommnet) {
    for (int r = 0; r < commnet_rounds; ++r) {
      const std::string q = p + "commnet.round" + std::to_string(r);
      l.add(q + ".weight", {hidden, embed + hidden});
      l.add(q + ".bias", {hidden});
    }
  }
  if (bits > 0) {
    for (int k = 0; k < numChannels(); ++k) {
      const std::string q = p + "channel" + std::to_string(k) + ".codec.";
      l.add(q + "enc1.weight", {hidden, 2 * hidden});
      l.add(q + "enc1.bias", {hidden});
      l.add(q + "enc2.weight", {bits, hidden});
      l.add(q + "enc2.bias", {bits});
      l.add(q + "dec1.weight", {hidden, bits});
      l.add(q + "dec1.bias", {hidden});
      l.add(q + "dec2.weight", {2 * hidden, hidden});
      l.add(q + "dec2.bias", {2 * hidden});
    }
  }
  l.add(p + "head.weight", {out, headIn()});
  l.add(p + "head.bias", {out});
  return l;
}

Parameters<float> keepMessageBits(const ModelConfig& config, const Parameters<float>& actor,
                                  int keep) {
  if (config.bits <= 0)
    throw std::invalid_argument(
        "the model has real-valued messages (bits 0); cutting bits "
        "applies to binarized models");
  if (keep < 1 || keep > config.bits)
    throw std::invalid_argument("keep " + std::to_string(keep) + " outside [1, " +
                                std::to_string(config.bits) + "] (the model's bits)");
  ModelConfig c = config;
  c.bits = keep;
  Parameters<float> out(actorSpec(c).layout());
  const int H = config.hidden, B = config.bits;
  const std::string dec1 = ".codec.dec1.weight";
  for (const TensorInfo& t : out.tensors()) {
    const float* src = actor.tensor(t.name);
    float* dst = out.tensor(t.name);
    if (t.name.size() > dec1.size() &&
        t.name.compare(t.name.size() - dec1.size(), dec1.size(), dec1) == 0) {
      for (int r = 0; r < H; ++r)  // [H][bits]: the first `keep` columns of every row
        std::copy(src + size_t(r) * B, src + size_t(r) * B + keep, dst + size_t(r) * keep);
    } else {  // everything else, enc2 ([bits][H], [bits]) included: its first t.size values
      std::copy(src, src + t.size, dst);
    }
  }
  return out;
}

NetworkSpec actorSpec(const ModelConfig& config) {
  config.validate();
  NetworkSpec s;
  s.prefix = "actor";
  s.variant = config.variant;
  s.n = config.num_agents;
  s.in_dim = config.actorInDim();
  s.embed = config.actor_embed;
  s.hidden = config.hidden;
  s.out = config.num_actions;
  s.bits = s.variant == Variant::kFcmnet ? config.bits : 0;
  s.commnet_rounds = config.commnet_rounds;
  s.random_order = config.randomOrder();
  s.loss_prob = s.variant == Variant::kFcmnet ? config.loss_prob : 0.0;
  s.fourier = config.input_fourier;
  return s;
}

NetworkSpec criticSpec(const ModelConfig& config) {
  NetworkSpec s = actorSpec(config);
  s.prefix = "critic";
  s.in_dim = config.stateDim();
  s.embed = config.critic_embed;
  s.out = 1;
  s.bits = 0;
  s.loss_prob = 0.0;
  s.fourier = 0;
  return s;
}

// ------------------------------------------------------------------------------------------------
// Workspace
// ------------------------------------------------------------------------------------------------

template <typename T>
Workspace<T>::Workspace(const NetworkSpec& spec, int max_batch)
    : spec_(spec), max_batch_(max_batch) {
  if (max_batch < 1) throw std::invalid_argument("Workspace: max_batch must be >= 1");
  const size_t B = max_batch, n = spec.n, R = B * n, H = spec.hidden, E = spec.embed;
  const size_t cells = spec.numCells(), K = spec.numChannels(), F = spec.headIn();
  order_.resize(B * n);
  chain_.resize(B * n * n);
  lost_.resize(B * n * n);
  in_.resize(R * spec.in_dim);
  phi_.resize(R * spec.fourierDim());
  x_.resize(R * E);
  gates_.resize(R * cells * 4 * H);
  mem_h0_.resize(R * H);
  mem_c0_.resize(R * H);
  mem_c1_.resize(R * H);
  head_in_.resize(R * F);
  d_head_in_.resize(R * F);
  dx_.resize(R * E);
  hin_.resize(K * n * B * H);
  cin_.resize(K * n * B * H);
  cout_.resize(K * n * B * H);
  hh_.resize(B * 4 * H);
  dgate_.resize(B * 4 * H);
  dh_.resize(B * H);
  dc_.resize(B * H);
  mem_tmp_.resize(R * 4 * H);
  if (spec.bits > 0) {
    const size_t P = K * n * B;
    msg_.resize(P * 2 * H);
    e1_.resize(P * H);
    e2_.resize(P * spec.bits);
    bits_.resize(P * spec.bits);
    noise_.resize(P * spec.bits);
    dropped_.resize(P * spec.bits);
    d1_.resize(P * H);
    cs_a_.resize(B * 2 * H);
    cs_b_.resize(B * 2 * H);
    cs_c_.resize(B * 2 * H + B * spec.bits);
  }
  if (spec.variant == Variant::kCommnet) {
    cz_.resize(size_t(spec.commnet_rounds) * R * (E + H));
    cout_r_.resize(size_t(spec.commnet_rounds) * R * H);
    cdz_.resize(R * H);
    cdz2_.resize(R * H);
    cdzin_.resize(R * (E + H));
  }
  bias_.resize(cells * 4 * H);
  colsum_.resize(cells * 4 * H);
  row_scratch_.resize(8 * H);
}

// ------------------------------------------------------------------------------------------------
// Network
// ------------------------------------------------------------------------------------------------

template <typename T>
Network<T>::Network(const NetworkSpec& spec) : spec_(spec), layout_(spec.layout()) {
  const std::string p = spec.prefix + ".";
  enc_w_ = layout_.find(p + "encoder.weight").offset;
  enc_b_ = layout_.find(p + "encoder.bias").offset;
  if (spec_.fourier > 0) enc_f_ = layout_.find(p + "encoder_fourier.weight").offset;
  const std::string first = spec.variant == Variant::kFcmnet ? p + "channel0" : p + "memory";
  wih_ = layout_.find(first + ".weight_ih").offset;
  bih_ = layout_.find(first + ".bias_ih").offset;
  bhh_ = layout_.find(first + ".bias_hh").offset;
  whh_ = layout_.find(first + ".weight_hh").offset;
  head_w_ = layout_.find(p + "head.weight").offset;
  head_b_ = layout_.find(p + "head.bias").offset;
  if (spec.variant == Variant::kCommnet) {
    for (int r = 0; r < spec.commnet_rounds; ++r) {
      const std::string q = p + "commnet.round" + std::to_string(r);
      cn_w_.push_back(layout_.find(q + ".weight").offset);
      cn_b_.push_back(layout_.find(q + ".bias").offset);
    }
  }
  if (spec.bits > 0) {
    static const char* names[8] = {"enc1.weight", "enc1.bias", "enc2.weight", "enc2.bias",
                                   "dec1.weight", "dec1.bias", "dec2.weight", "dec2.bias"};
    for (int k = 0; k < spec.numChannels(); ++k)
      for (int j = 0; j < 8; ++j)
        cd_[j].push_back(
            layout_.find(p + "channel" + std::to_string(k) + ".codec." + names[j]).offset);
  }
}

template <typename T>
void Network<T>::makePacked(const T* params, T* out) const {
  std::memcpy(out, params, sizeof(T) * layout_.size());
  auto pk = [&](size_t off, int rows, int cols) {
    packWeights<T>(params + off, rows, cols, out + off);
  };
  const int H = spec_.hidden, G = 4 * H, E = spec_.embed, cells = spec_.numCells();
  pk(enc_w_, E, spec_.in_dim);
  if (spec_.fourier > 0) pk(enc_f_, E, spec_.fourierDim());
  pk(wih_, cells * G, E);
  for (int c = 0; c < cells; ++c) pk(whh_ + size_t(c) * G * H, G, H);
  pk(head_w_, spec_.out, spec_.headIn());
  for (size_t r = 0; r < cn_w_.size(); ++r) pk(cn_w_[r], H, E + H);
  for (int k = 0; k < spec_.numChannels() && spec_.bits > 0; ++k) {
    pk(cd_[0][k], H, 2 * H);
    pk(cd_[2][k], spec_.bits, H);
    pk(cd_[4][k], H, spec_.bits);
    pk(cd_[6][k], 2 * H, H);
  }
}

template class Workspace<float>;
template class Workspace<double>;
// Network's members defined here (and those defined in the class); network_forward.cpp and
// network_backward.cpp instantiate their own.
template class Network<float>;
template class Network<double>;

}  // namespace fcmnet
