#pragma once
/// @file robot_step.h
/// Inference for execution: the step-wise per-robot API of the ROS policy node (each robot runs
/// its own cells as messages arrive) and the centralized one-sample team forward.
///
/// Both run the one actor implementation, Network (network.h): TeamForward is Network::forward()
/// at batch 1; RobotStep is a scheduler over Network's stages for one robot (which stage when,
/// and the buffers between them; docs/design.md §2, "Inference paths"): begin() runs the encoder,
/// the input products of every cell and the self-memory cell, runChannel() the codec's decoder
/// for a binarized message, the channel's cell and the encoder and binarizer of the message it
/// sends, finish() the head. Every stage runs on the packed weights of ActorModel::packed() with
/// the small kernel at m = 1, the batch-1 path of the batched forward.

#include <cstdint>
#include <memory>
#include <vector>

#include "fcmnet/core/actor_model.h"
#include "fcmnet/core/model_config.h"
#include "fcmnet/core/network.h"
#include "fcmnet/core/parameters.h"
#include "fcmnet/core/step_key.h"
#include "fcmnet/core/wire_message.h"

namespace fcmnet {

/// Step-wise inference of one robot. Per step: begin(), then runChannel() for every channel, in
/// any order, each as soon as its incoming message is there (or known lost), then finish(). A
/// scheduler over the stages of the model's Network (no layer of its own): it keeps the robot's
/// chain positions, its self-memory and the buffers between the stages. Gives the same logits
/// and actions as the batched team forward (within float rounding: at m = 1 the small kernel
/// splits its sums differently).
class RobotStep {
 public:
  /// @throw std::invalid_argument for a robot outside [0, n) or the commnet variant (whose
  /// communication is not a chain).
  RobotStep(const ActorModel& model, int robot);

  /// Zero self-memory (episode start).
  void resetMemory();
  void setMemory(const float* h, const float* c);
  const std::vector<float>& memoryH() const { return mem_h_; }
  const std::vector<float>& memoryC() const { return mem_c_; }

  /// Starts a step: encodes the observation [obs_dim], computes W_ih·x of every cell and the
  /// self-memory cell. `stochastic`: sample the binarizer (training) instead of taking the sign.
  void begin(const float* obs, const StepKey& key, bool stochastic = false);
  /// This robot's position in a channel's chain, and its neighbours there (-1 = none).
  int position(int channel) const;
  int predecessor(int channel) const;
  int successor(int channel) const;
  /// Whether loss injection (config.loss_prob, from the step key) drops the message INTO this
  /// robot's cell of `channel` (never at position 0).
  bool incomingLost(int channel) const;
  /// Runs this robot's cell of `channel`. `in`: the predecessor's message; nullptr = first cell
  /// or lost (zero state). Returns the message for the successor (empty if this robot is last).
  /// @throw std::invalid_argument on a malformed message (wireMessageError), std::logic_error out
  /// of sequence.
  WireMessage runChannel(int channel, const WireMessage* in);
  bool channelDone(int channel) const { return done_[channel] != 0; }

  struct Result {
    std::vector<float> logits;
    int action = 0;
  };
  /// Head and action (argmax when greedy, else sampled with `uniform`) over the actions that
  /// `avail` [num_actions] marks available (null: all; maskedArgmaxAction / maskedSampleAction of
  /// core/policy.h); commits the new memory. @throw std::logic_error when a channel has not run.
  Result finish(bool greedy, double uniform = 0.0, const uint8_t* avail = nullptr);

 private:
  const ActorModel& model_;
  const Network<float>& net_;  // model_.network(): the stages
  StageKernel<float> kn_;      // the small kernel on model_.packed()
  int robot_;
  int n_, H_, G_, ldg_;
  StepKey key_;
  bool stochastic_ = false;
  bool begun_ = false;
  std::vector<int> order_, chains_;  // chains_[k*n + p]
  std::vector<uint8_t> done_;
  std::vector<float> mem_h_, mem_c_, new_c_;
  std::vector<float> bias_;  // Network::cellBias()
  std::vector<float> phi_;   // Fourier input features (ModelConfig::input_fourier)
  // x [E], gates [cells·4H], head input [headIn], W_hh·h [4H], c' [H], and the codec's buffers:
  // message (h, c) [2H], e1 [H], bits [bits], d1 [H], the decoded (h, c) [2H]
  std::vector<float> x_, gates_, head_in_, hh_, cout_, msg_, e1_, e2_, d1_, d2_;
};

class SpinPair;  // spin_pair.h: TeamForward's helper thread

/// The centralized one-sample team forward (all n robots, actor only), reusing one workspace.
class TeamForward {
 public:
  /// `threads` 1 or 2. With 2, a helper thread runs half of the LSTM cells of every step
  /// (Network::forward with a PairRunner: bitwise the same results as 1 thread); between steps
  /// it spins for `spin_us` [us] waiting for the next one, then sleeps (a step after a sleep
  /// pays a thread wake-up, tens of microseconds).
  /// @throw std::invalid_argument for threads outside [1, 2] or spin_us < 0.
  explicit TeamForward(const ActorModel& model, int threads = 1, double spin_us = 200);
  ~TeamForward();
  TeamForward(const TeamForward&) = delete;
  TeamForward& operator=(const TeamForward&) = delete;
  int threads() const { return pair_ ? 2 : 1; }
  /// obs [n][obs_dim], mem_h/mem_c [n][H] (null = zero), logits [n][A], new memory [n][H]
  /// (optional). Order and loss come from the key (or the optional overrides order [n], lost
  /// [n][n] as in ForwardArgs).
  void run(const float* obs, const float* mem_h, const float* mem_c, const StepKey& key,
           bool stochastic, bool apply_loss, float* logits, float* new_mem_h = nullptr,
           float* new_mem_c = nullptr, const int* order = nullptr, const uint8_t* lost = nullptr);
  const Workspace<float>& workspace() const { return ws_; }

 private:
  const ActorModel& model_;
  Workspace<float> ws_;
  std::unique_ptr<SpinPair> pair_;
  Network<float>::PairRunner runner_;
};

}  // namespace fcmnet
