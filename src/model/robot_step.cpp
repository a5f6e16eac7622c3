#include "fcmnet/core/robot_step.h"

#include <algorithm>
#include <cstring>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>

#include "fcmnet/core/policy.h"
#include "fcmnet/core/spin_pair.h"

namespace fcmnet {

RobotStep::RobotStep(const ActorModel& model, int robot)
    : model_(model), net_(model.network()), robot_(robot) {
  const NetworkSpec& s = model.spec();
  if (robot < 0 || robot >= s.n)
    throw std::invalid_argument("RobotStep: robot " + std::to_string(robot) + " outside [0, " +
                                std::to_string(s.n) + ")");
  if (s.variant == Variant::kCommnet)
    throw std::invalid_argument("RobotStep: variant commnet has no per-robot chain inference");
  if (model.config().privileged())
    throw std::invalid_argument(
        "RobotStep: a privileged model (actor_input=" + toString(model.config().actor_input) +
        ") reads the centralized state, which a "
        "robot does not have: it is a training teacher, not a robot's policy");
  kn_.packed = model.packed();  // the small kernel at m = 1, as in a batch-1 forward
  n_ = s.n;
  H_ = s.hidden;
  G_ = 4 * H_;
  ldg_ = s.numCells() * G_;
  order_.resize(n_);
  chains_.resize(size_t(n_) * n_);
  done_.assign(n_, 0);
  mem_h_.assign(H_, 0.f);
  mem_c_.assign(H_, 0.f);
  new_c_.resize(H_);
  bias_.resize(ldg_);
  net_.cellBias(model.params().data(), bias_.data());
  phi_.resize(size_t(s.fourierDim()));
  x_.resize(s.embed);
  gates_.resize(ldg_);
  head_in_.resize(s.headIn());
  hh_.resize(G_);
  cout_.resize(H_);
  msg_.resize(2 * H_);
  e1_.resize(H_);
  e2_.resize(std::max(1, s.bits));
  d1_.resize(H_);
  d2_.resize(2 * H_);
}

void RobotStep::resetMemory() {
  std::fill(mem_h_.begin(), mem_h_.end(), 0.f);
  std::fill(mem_c_.begin(), mem_c_.end(), 0.f);
}

void RobotStep::setMemory(const float* h, const float* c) {
  std::memcpy(mem_h_.data(), h, sizeof(float) * H_);
  std::memcpy(mem_c_.data(), c, sizeof(float) * H_);
}

void RobotStep::begin(const float* obs, const StepKey& key, bool stochastic) {
  const NetworkSpec& s = model_.spec();
  const float* P = model_.params().data();
  key_ = key;
  stochastic_ = stochastic;
  net_.encode(P, kn_, 1, obs, phi_.data(), x_.data());
  net_.cellInputs(P, kn_, 1, 0, s.numCells(), x_.data(), bias_.data(), gates_.data(), ldg_);
  net_.memoryCell(P, kn_, 1, gates_.data() + size_t(s.memCell()) * G_, ldg_, mem_h_.data(),
                  mem_c_.data(), new_c_.data(), head_in_.data() + net_.memOffset(), H_);
  // chains
  robotOrder(key, n_, s.random_order, order_.data());
  for (int k = 0; k < s.numChannels(); ++k)
    channelChain(k, order_.data(), n_, &chains_[size_t(k) * n_]);
  std::fill(done_.begin(), done_.end(), 0);
  begun_ = true;
}

int RobotStep::position(int channel) const {
  if (channel < 0 || channel >= model_.spec().numChannels())
    throw std::invalid_argument("RobotStep: channel " + std::to_string(channel) + " outside [0, " +
                                std::to_string(model_.spec().numChannels()) + ")");
  if (!begun_) throw std::logic_error("RobotStep: begin() has not been called");
  for (int p = 0; p < n_; ++p)
    if (chains_[size_t(channel) * n_ + p] == robot_) return p;
  return -1;
}

int RobotStep::predecessor(int channel) const {
  const int p = position(channel);
  return p == 0 ? -1 : chains_[size_t(channel) * n_ + p - 1];
}

int RobotStep::successor(int channel) const {
  const int p = position(channel);
  return p == n_ - 1 ? -1 : chains_[size_t(channel) * n_ + p + 1];
}

bool RobotStep::incomingLost(int channel) const {
  const int p = position(channel);
  return p > 0 && messageLost(key_, channel, p, model_.spec().loss_prob);
}

WireMessage RobotStep::runChannel(int k, const WireMessage* in) {
  const NetworkSpec& s = model_.spec();
  const float* P = model_.params().data();
  const int p = position(k);
  if (done_[k]) throw std::logic_error("RobotStep: channel " + std::to_string(k) + " already ran");
  if (p == 0 && in)
    throw std::invalid_argument("RobotStep: the first cell of a chain takes no message");
  const int nb = s.bits;
  const float* hin = nullptr;
  const float* cin = nullptr;
  if (in) {
    const std::string why = wireMessageError(*in, H_, nb);
    if (!why.empty())
      throw std::invalid_argument("RobotStep: message on channel " + std::to_string(k) + ": " +
                                  why);
    if (nb > 0) {
      unpackBits(in->bits.data(), nb, e2_.data());
      net_.codecDecode(P, kn_, k, 1, e2_.data(), d1_.data(), d2_.data());
      hin = d2_.data();
      cin = d2_.data() + H_;
    } else {
      hin = in->h.data();
      cin = in->c.data();
    }
  }
  // no message at p > 0: lost (the zero state); at p = 0: the chain's first cell (no state)
  float* hout = head_in_.data() + size_t(k) * H_;
  net_.channelCell(P, kn_, k, gates_.data() + size_t(k) * G_, hin, cin, p > 0, hh_.data(),
                   cout_.data(), hout);
  done_[k] = 1;
  WireMessage out;
  if (p == n_ - 1) return out;
  if (nb == 0) {
    out.h.assign(hout, hout + H_);
    out.c.assign(cout_.begin(), cout_.end());
    return out;
  }
  std::memcpy(msg_.data(), hout, sizeof(float) * H_);
  std::memcpy(msg_.data() + H_, cout_.data(), sizeof(float) * H_);
  net_.codecEncode(P, kn_, k, 1, msg_.data(), e1_.data(), e2_.data());
  Network<float>::binarizeMessage(key_, k, p + 1, stochastic_, nb, e2_.data(), e2_.data());
  out.bits.resize((nb + 7) / 8);
  packBits(e2_.data(), nb, out.bits.data());
  return out;
}

RobotStep::Result RobotStep::finish(bool greedy, double uniform, const uint8_t* avail) {
  const NetworkSpec& s = model_.spec();
  if (!begun_) throw std::logic_error("RobotStep: finish() before begin()");
  for (int k = 0; k < s.numChannels(); ++k)
    if (!done_[k])
      throw std::logic_error("RobotStep: channel " + std::to_string(k) + " has not run");
  Result r;
  r.logits.resize(s.out);
  net_.applyHead(model_.params().data(), kn_, 1, head_in_.data(), s.headIn(), r.logits.data());
  r.action = greedy ? maskedArgmaxAction(r.logits.data(), avail, s.out)
                    : maskedSampleAction(r.logits.data(), avail, s.out, uniform);
  std::memcpy(mem_h_.data(), head_in_.data() + net_.memOffset(), sizeof(float) * H_);
  mem_c_ = new_c_;
  begun_ = false;
  return r;
}

TeamForward::TeamForward(const ActorModel& model, int threads, double spin_us)
    : model_(model), ws_(model.spec(), 1) {
  if (threads < 1 || threads > 2)
    throw std::invalid_argument("TeamForward: threads " + std::to_string(threads) +
                                " outside [1, 2]");
  if (!(spin_us >= 0))
    throw std::invalid_argument("TeamForward: spin_us " + std::to_string(spin_us) + " < 0");
  if (threads == 2) {
    pair_ = std::make_unique<SpinPair>(spin_us);
    runner_ = [p = pair_.get()](const std::function<void(int)>& fn) { p->run(fn); };
  }
}

TeamForward::~TeamForward() = default;

void TeamForward::run(const float* obs, const float* mem_h, const float* mem_c, const StepKey& key,
                      bool stochastic, bool apply_loss, float* logits, float* new_mem_h,
                      float* new_mem_c, const int* order, const uint8_t* lost) {
  ForwardArgs<float> a;
  a.batch = 1;
  a.input = obs;
  a.mem_h = mem_h;
  a.mem_c = mem_c;
  a.keys = &key;
  a.order = order;
  a.lost = lost;
  a.stochastic = stochastic;
  a.apply_loss = apply_loss;
  a.head = logits;
  a.new_mem_h = new_mem_h;
  a.new_mem_c = new_mem_c;
  a.packed = model_.packed();
  if (pair_)
    model_.network().forward(model_.params().data(), a, ws_, runner_);
  else
    model_.network().forward(model_.params().data(), a, ws_);
}

}  // namespace fcmnet
