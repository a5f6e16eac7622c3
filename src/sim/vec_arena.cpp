#include "fcmnet/sim/vec_arena.h"

#include <algorithm>
#include <condition_variable>
#include <cstring>
#include <functional>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>

namespace fcmnet::sim {

/// A fixed set of worker threads that run one job (a function of the worker index) per call.
struct VecArena::Pool {
  explicit Pool(int workers) {
    for (int t = 1; t <= workers; ++t) threads.emplace_back([this, t] { loop(t); });
  }
  ~Pool() {
    {
      std::lock_guard<std::mutex> lock(m);
      stop = true;
    }
    start.notify_all();
    for (auto& th : threads) th.join();
  }
  /// Runs job(0) here and job(1..workers) on the workers; returns when all are done.
  void run(const std::function<void(int)>& fn) {
    {
      std::lock_guard<std::mutex> lock(m);
      job = &fn;
      pending = int(threads.size());
      ++generation;
    }
    start.notify_all();
    fn(0);
    std::unique_lock<std::mutex> lock(m);
    done.wait(lock, [this] { return pending == 0; });
    job = nullptr;
  }
  void loop(int t) {
    uint64_t seen = 0;
    for (;;) {
      const std::function<void(int)>* fn;
      {
        std::unique_lock<std::mutex> lock(m);
        start.wait(lock, [&] { return stop || generation != seen; });
        if (stop) return;
        seen = generation;
        fn = job;
      }
      (*fn)(t);
      std::lock_guard<std::mutex> lock(m);
      if (--pending == 0) done.notify_one();
    }
  }

  std::vector<std::thread> threads;
  std::mutex m;
  std::condition_variable start, done;
  const std::function<void(int)>* job = nullptr;
  uint64_t generation = 0;
  int pending = 0;
  bool stop = false;
};

VecArena::VecArena(const ArenaOptions& options, int num_arenas, uint64_t seed, int num_threads)
    : n_(options.num_agents), num_threads_(num_threads) {
  options.validate();
  if (num_arenas < 1 || num_arenas > (1 << 20))
    throw std::invalid_argument("VecArena: num_arenas = " + std::to_string(num_arenas) +
                                ": must be in [1, 1048576]");
  if (num_threads < 1 || num_threads > 256)
    throw std::invalid_argument("VecArena: num_threads = " + std::to_string(num_threads) +
                                ": must be in [1, 256]");
  num_threads_ = std::min(num_threads, num_arenas);
  obs_dim_ = sim::obsDim(n_);
  state_dim_ = sim::stateDim(n_);
  for (int r = 0; r < num_arenas; ++r)
    arenas_.push_back(std::make_unique<Arena>(options, seed + 100 * uint64_t(r)));
  obs_.assign(size_t(num_arenas) * n_ * obs_dim_, 0.f);
  states_.assign(size_t(num_arenas) * n_ * state_dim_, 0.f);
  term_obs_ = obs_;
  term_states_ = states_;
  rewards_.assign(size_t(num_arenas) * n_, 0.f);
  dones_.assign(num_arenas, 0);
  timeouts_.assign(num_arenas, 0);
  slot_.resize(num_arenas);
  if (num_threads_ > 1) pool_ = std::make_unique<Pool>(num_threads_ - 1);
  for (int r = 0; r < num_arenas; ++r)
    writeObs(r, &obs_[size_t(r) * n_ * obs_dim_], &states_[size_t(r) * n_ * state_dim_]);
  term_obs_ = obs_;
  term_states_ = states_;
}

VecArena::~VecArena() = default;

void VecArena::writeObs(int r, float* obs, float* states) const {
  const Arena& a = *arenas_[r];
  for (int i = 0; i < n_; ++i) {
    a.observation(i, obs + size_t(i) * obs_dim_);
    a.criticState(i, states + size_t(i) * state_dim_);
  }
}

void VecArena::resetAll() {
  for (auto& a : arenas_) a->reset();
  refreshAll();
}

void VecArena::refreshAll() {
  for (int r = 0; r < size(); ++r)
    writeObs(r, &obs_[size_t(r) * n_ * obs_dim_], &states_[size_t(r) * n_ * state_dim_]);
  term_obs_ = obs_;
  term_states_ = states_;
  std::fill(rewards_.begin(), rewards_.end(), 0.f);
  std::fill(dones_.begin(), dones_.end(), 0);
  std::fill(timeouts_.begin(), timeouts_.end(), 0);
  finished_.clear();
}

std::string VecArena::saveState() const {
  std::string out;
  const uint32_t head[2] = {uint32_t(size()), uint32_t(n_)};
  out.append(reinterpret_cast<const char*>(head), sizeof(head));
  for (const auto& a : arenas_) {
    const std::string s = a->saveState();
    const uint32_t len = uint32_t(s.size());
    out.append(reinterpret_cast<const char*>(&len), sizeof(len));
    out += s;
  }
  return out;
}

void VecArena::restoreState(const std::string& bytes) {
  uint32_t head[2];
  if (bytes.size() < sizeof(head))
    throw std::invalid_argument("VecArena::restoreState: " + std::to_string(bytes.size()) +
                                " bytes is too short for a state");
  std::memcpy(head, bytes.data(), sizeof(head));
  if (int(head[0]) != size() || int(head[1]) != n_)
    throw std::invalid_argument("VecArena::restoreState: state of " + std::to_string(head[0]) +
                                " arenas x " + std::to_string(head[1]) + " robots, this has " +
                                std::to_string(size()) + " x " + std::to_string(n_));
  size_t at = sizeof(head);
  std::vector<std::string> parts;
  for (int r = 0; r < size(); ++r) {
    uint32_t len = 0;
    if (bytes.size() - at < sizeof(len))
      throw std::invalid_argument("VecArena::restoreState: truncated at arena " +
                                  std::to_string(r));
    std::memcpy(&len, bytes.data() + at, sizeof(len));
    at += sizeof(len);
    if (bytes.size() - at < len)
      throw std::invalid_argument("VecArena::restoreState: truncated at arena " +
                                  std::to_string(r));
    parts.emplace_back(bytes.substr(at, len));
    at += len;
  }
  if (at != bytes.size())
    throw std::invalid_argument("VecArena::restoreState: " + std::to_string(bytes.size() - at) +
                                " trailing bytes");
  // Validate all before changing any (restoreState throws before touching an arena on bad size
  // or team size; the magic is checked there too).
  for (int r = 0; r < size(); ++r) arenas_[r]->restoreState(parts[r]);
  refreshAll();
}

void VecArena::stepRange(const int* actions, int begin, int end) {
  const size_t ob = size_t(n_) * obs_dim_, sb = size_t(n_) * state_dim_;
  for (int r = begin; r < end; ++r) {
    Arena& a = *arenas_[r];
    const StepResult res = a.step(actions + size_t(r) * n_);
    const std::vector<double>& rw = a.rewards();
    for (int i = 0; i < n_; ++i) rewards_[size_t(r) * n_ + i] = float(rw[i]);
    dones_[r] = res.done;
    timeouts_[r] = res.timeout;
    float* obs = &obs_[r * ob];
    float* st = &states_[r * sb];
    writeObs(r, &term_obs_[r * ob], &term_states_[r * sb]);
    if (res.done) {
      slot_[r] = {r, a.episode(), a.stepCount(), res.success, a.episodeReturn()};
      a.reset();
      writeObs(r, obs, st);
    } else {
      std::memcpy(obs, &term_obs_[r * ob], ob * sizeof(float));
      std::memcpy(st, &term_states_[r * sb], sb * sizeof(float));
    }
  }
}

void VecArena::step(const int* actions) {
  const int E = size();
  for (int r = 0; r < E; ++r)
    for (int i = 0; i < n_; ++i) {
      const int a = actions[size_t(r) * n_ + i];
      if (a < 0 || a >= kNumActions)
        throw std::invalid_argument("VecArena::step: action of arena " + std::to_string(r) +
                                    " robot " + std::to_string(i) + " = " + std::to_string(a) +
                                    ": must be in 0..4");
    }
  if (pool_) {
    const int T = num_threads_;
    const std::function<void(int)> job = [&](int t) {
      stepRange(actions, int(int64_t(E) * t / T), int(int64_t(E) * (t + 1) / T));
    };
    pool_->run(job);
  } else {
    stepRange(actions, 0, E);
  }
  finished_.clear();
  for (int r = 0; r < E; ++r)
    if (dones_[r]) finished_.push_back(slot_[r]);
}

}  // namespace fcmnet::sim
