#pragma once
/// @file network.h
/// One FCMNet network (actor or critic; docs/design.md §2) with a hand-written batched forward and
/// backward pass over B samples, each one time step of one arena with all n robots.
///
/// For robot i of a sample (rows are sample-major, robot-minor: row = b*n + i):
///   x_i = tanh(W_e·input_i + b_e)
///   LSTM cell (PyTorch gate order i, f, g, o):
///     [i f g o] = W_ih·x + b_ih + W_hh·h + b_hh
///     c' = σ(f)⊙c + σ(i)⊙tanh(g),  h' = σ(o)⊙tanh(c')
///   channel k (fcmnet): chain = robot order without k, then k; the cell at position p takes x of
///     its robot and the (h, c) of position p-1 (zero at p = 0, or when the message is lost); the
///     robot's output on channel k is the h of its own cell. Binarized actor messages pass through
///     enc1 (2H->H tanh), enc2 (H->bits tanh), b(x) (straight-through), dec1 (bits->H tanh),
///     dec2 (H->2H linear), split into (h, c).
///   self-memory: LSTM(x_i, (h, c) of t-1)
///   commnet: z^0 = h_mem; z^{r+1}_i = tanh(W_r·[x_i; mean_{j≠i} z^r_j] + b_r); head sees
///     [z^R; h_mem].
///   head: linear on [ch0 .. ch_{n-1}, mem] ((n+1)H), [mem] (nocomm) or [z^R, mem] (commnet).
///
/// The forward's layers are also public stages over m rows (encode, cellInputs, memoryCell,
/// channelCell, the codec, applyHead): RobotStep runs one robot's step as a schedule of them at
/// m = 1 on the packed weights, so the actor has this one implementation (docs/design.md §2,
/// "Inference paths"). BatchRunner (batch_runner.h) runs a batch over several threads.
///
/// Performance: W_ih·x of every cell is one GEMM (all channels read the same x); each channel
/// position is one GEMM over the whole batch; the first cell of every chain skips W_hh·h (zero
/// state). Workspaces are allocated once; forward/backward do not allocate (Eigen's GEMM blocking
/// buffers aside, which malloc recycles).

#include <cstdint>
#include <functional>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "fcmnet/core/model_config.h"
#include "fcmnet/core/parameters.h"
#include "fcmnet/core/step_key.h"

namespace fcmnet {

/// The shape of one network, derived from a ModelConfig.
struct NetworkSpec {
  std::string prefix;  ///< "actor" or "critic" (tensor name prefix)
  Variant variant = Variant::kFcmnet;
  int n = 5;
  int in_dim = 12;
  int embed = 128;
  int hidden = 64;
  int out = 5;
  int bits = 0;  ///< binarized messages (actor only)
  int commnet_rounds = 1;
  bool random_order = false;
  double loss_prob = 0.0;  ///< actor only
  int fourier = 0;         ///< actor only: ModelConfig::input_fourier (K; 2K·in_dim features)

  int fourierDim() const { return 2 * fourier * in_dim; }
  /// Number of LSTM cells per robot: n channels + memory (fcmnet) or the memory alone.
  int numCells() const { return variant == Variant::kFcmnet ? n + 1 : 1; }
  /// Index of the memory cell among the cells.
  int memCell() const { return numCells() - 1; }
  int numChannels() const { return variant == Variant::kFcmnet ? n : 0; }
  /// Width of the head input.
  int headIn() const;
  /// The tensors of this network (docs/design.md §2 names) in flat order.
  ParameterLayout layout() const;
};

NetworkSpec actorSpec(const ModelConfig& config);
NetworkSpec criticSpec(const ModelConfig& config);

/// A binarized actor's parameters with messages cut to their first `keep` bits: every tensor
/// copied, each codec's last encoder layer cut to its first `keep` outputs and its first decoder
/// layer to its first `keep` inputs. The result, an actor of `config` with bits = keep, computes
/// what `actor` computes with bits keep.. of every message at 0 (ForwardArgs::bit_drop_prob 1).
/// @throw std::invalid_argument unless 1 <= keep <= config.bits.
Parameters<float> keepMessageBits(const ModelConfig& config, const Parameters<float>& actor,
                                  int keep);

/// Inputs of one batched forward.
template <typename T>
struct ForwardArgs {
  int batch = 0;                  ///< B samples
  const T* input = nullptr;       ///< [B*n][in_dim]
  const T* mem_h = nullptr;       ///< self-memory h [B*n][H] as recorded while acting; null = 0
  const T* mem_c = nullptr;       ///< self-memory c [B*n][H]; null = 0
  const StepKey* keys = nullptr;  ///< [B]; needed for random order, loss, stochastic bits
  const int* order = nullptr;     ///< optional override of the robot order [B][n]
  const uint8_t* lost = nullptr;  ///< optional override of the loss mask [B][n][n]
                                  ///< (channel, receiving position; 1 = lost)
  bool stochastic = false;        ///< binarizer samples (training/acting) or takes sign (eval)
  bool apply_loss = false;        ///< draw message loss with spec.loss_prob from the keys
  bool reuse_noise = false;       ///< testing: b = x + ε with ε of the previous forward
  /// *(ours)* Bit dropout, a training curriculum towards fewer bits: bits bit_drop_from.. of every
  /// binarized message are replaced by 0 (a decoder input that carries nothing; no gradient)
  /// independently with probability bit_drop_prob, drawn from the keys (so acting and training
  /// forward drop the same bits). At probability 1 the network computes what the model cut to
  /// its first bit_drop_from bits computes (keepMessageBits).
  int bit_drop_from = 0;
  double bit_drop_prob = 0.0;
  /// Optional: Network::makePacked() of the same params. Small batches (at most
  /// kSmallBatchRows rows per thread) then use the weight-streaming small kernel (team steps,
  /// per-robot inference, rollout steps of 16 arenas). Larger float batches on AVX-512 or AVX2 +
  /// FMA use that kernel in any case (faster than Eigen's GEMM there too), packing the weights into
  /// the workspace when `packed` is not given.
  const T* packed = nullptr;
  /// With `packed`: the small kernel's result for a sample independent of the batch size (as
  /// Eigen's GEMM; a little slower for batches of 1-3): results then do not depend on how samples
  /// are split into calls or threads (rollout collection: embedded == aggregated workers, bitwise).
  bool packed_batch_invariant = false;
  /// Outputs (required: head; optional: new memory).
  T* head = nullptr;       ///< [B*n][out]
  T* new_mem_h = nullptr;  ///< [B*n][H]
  T* new_mem_c = nullptr;  ///< [B*n][H]
  /// Optional output: the head's input [B*n][headIn()] (the n channel outputs and the
  /// self-memory output), for auxiliary heads trained beside the network (ppo.goal_aux_coef).
  T* features = nullptr;
};

/// Inputs/outputs of one batched backward (after a forward on the same workspace).
template <typename T>
struct BackwardArgs {
  const T* d_head = nullptr;       ///< [B*n][out] (required)
  const T* d_new_mem_h = nullptr;  ///< optional [B*n][H]
  const T* d_new_mem_c = nullptr;  ///< optional [B*n][H]
  /// Optional gradient with respect to ForwardArgs::features [B*n][headIn()], added to what
  /// flows back from d_head (an auxiliary head's loss on the features).
  const T* d_features = nullptr;
  T* grad = nullptr;     ///< flat gradient, ACCUMULATED into (required)
  T* d_mem_h = nullptr;  ///< optional d(initial memory) [B*n][H] (overwritten)
  T* d_mem_c = nullptr;
  /// *(ours)* Binarized messages: adds the gradient of the codec's reconstruction loss
  /// `codec_recon_coef · (1/B) Σ_samples mean_messages mean_j (dec(b(enc(m)))_j - m_j)²` (m the
  /// (h, c) a cell sends, 2H values; every message of the sample, n(n-1), lost ones too), with
  /// respect to everything it depends on: the codec and, through m, the cells that send. B is
  /// `codec_recon_batch` (0: this call's batch; a batch split over calls gives its whole size).
  T codec_recon_coef = 0;
  int codec_recon_batch = 0;
  /// Optional, ACCUMULATED into: Σ over this call's samples of the sample's mean squared error
  /// above (without the coefficient): divide by B for the loss. Computed when not null or when
  /// codec_recon_coef != 0; only for bits > 0.
  T* codec_recon_sum = nullptr;
  /// *(ours)* Binarized messages: adds the gradient of the bit-noise penalty
  /// `codec_noise_coef · (1/B) Σ_samples mean_messages mean_j (1 - x_j²)`, x the codec's tanh
  /// output before binarization (x_j² < 1 means bit j is sampled: 1 - x_j² is the variance of the
  /// stochastic b(x_j) around x_j; a dropped bit counts 0), with respect to the codec's encoder
  /// and, through it, the cells that send. Pushes the senders towards bits they choose rather
  /// than draw. B as for codec_recon_batch.
  T codec_noise_coef = 0;
  /// Optional, ACCUMULATED into: Σ over this call's samples of the sample's mean bit variance
  /// above (without the coefficient): divide by B for the mean. Only for bits > 0.
  T* codec_noise_sum = nullptr;
};

/// An allocator of cache-line (64-byte) aligned arrays: the workspace's buffers, so that the two
/// parts of a split forward (Network::forward with a PairRunner), which write disjoint slices at
/// multiples of 64 bytes, never write the same cache line.
template <typename T>
struct CacheAligned {
  using value_type = T;
  static constexpr std::align_val_t kAlign{64};
  CacheAligned() = default;
  template <typename U>
  CacheAligned(const CacheAligned<U>&) {}
  T* allocate(size_t count) { return static_cast<T*>(::operator new(count * sizeof(T), kAlign)); }
  void deallocate(T* ptr, size_t) { ::operator delete(ptr, kAlign); }
  template <typename U>
  bool operator==(const CacheAligned<U>&) const {
    return true;
  }
  template <typename U>
  bool operator!=(const CacheAligned<U>&) const {
    return false;
  }
};

/// Caches and scratch of one network for up to `max_batch` samples (allocated once).
template <typename T>
class Workspace {
 public:
  Workspace(const NetworkSpec& spec, int max_batch);
  int maxBatch() const { return max_batch_; }
  int batch() const { return batch_; }
  /// Robot order [b][n] and loss mask [b][n][n] used by the last forward.
  const int* order(int b) const { return order_.data() + size_t(b) * spec_.n; }
  const uint8_t* lost(int b) const { return lost_.data() + size_t(b) * spec_.n * spec_.n; }
  /// Channel chains [b][k][n] of the last forward.
  const int* chain(int b, int k) const {
    return chain_.data() + (size_t(b) * spec_.n + k) * spec_.n;
  }
  /// Head input features of the last forward [B*n][headIn].
  const T* headInput() const { return head_in_.data(); }

 private:
  template <typename U>
  friend class Network;
  template <typename U>
  using AlignedVector = std::vector<U, CacheAligned<U>>;
  NetworkSpec spec_;
  int max_batch_ = 0;
  int batch_ = 0;
  bool flip_ = false;       // small path: traverse the weights in reverse on alternate calls
  bool invariant_ = false;  // small path: ForwardArgs::packed_batch_invariant
  bool bias_init_ = false;  // packed large batch: the products start from the bias (no setRows)
  bool has_mem_h_ = false, has_mem_c_ = false;
  std::vector<int> order_, chain_;
  std::vector<uint8_t> lost_;
  AlignedVector<T> in_, x_;           // input copy [R][in], encoder output [R][E]
  AlignedVector<T> phi_;              // Fourier input features [R][fourierDim()] (fourier > 0)
  AlignedVector<T> gates_;            // [R][cells*4H] pre-act -> activations -> d(pre-act)
  AlignedVector<T> mem_h0_, mem_c0_;  // initial memory [R][H]
  AlignedVector<T> mem_c1_;           // new memory c [R][H]
  AlignedVector<T> head_in_;          // [R][F]
  AlignedVector<T> d_head_in_;        // [R][F]
  AlignedVector<T> dx_;               // [R][E]
  // channels, per (k, p): compact over the batch
  AlignedVector<T> hin_, cin_;  // [k][p][B][H] input state of the cell at p
  AlignedVector<T> cout_;       // [k][p][B][H] c' of the cell
  AlignedVector<T> hh_;         // [B][4H] scratch: W_hh·h
  AlignedVector<T> dgate_;      // [B][4H] scratch: compact d(gates)
  AlignedVector<T> dh_, dc_;    // [B][H] message gradients
  AlignedVector<T> mem_tmp_;    // [R][H] scratch
  // codec, per (k, p) for p = 0..n-2 (message from p to p+1)
  AlignedVector<T> msg_, e1_, e2_, bits_, d1_;  // [k][p][B][2H|H|bits|bits|H]
  AlignedVector<T> noise_;                      // [k][p][B][bits] ε = b - x
  std::vector<uint8_t> dropped_;                // [k][p][B][bits] bit dropout: 1 = dropped
  AlignedVector<T> cs_a_, cs_b_, cs_c_;         // codec scratch [B][2H]
  AlignedVector<T> hh2_, cs_a2_;  // the second part's hh_ and cs_a_ (forward split in two)
  AlignedVector<T> recon_;        // [B][2H] backward scratch: the decoder output, recomputed
  // commnet, per round r: input z [R][E+H], output [R][H]
  AlignedVector<T> cz_, cout_r_;
  AlignedVector<T> cdz_, cdz2_, cdzin_;  // commnet backward scratch
  AlignedVector<T> bias_;                // b_ih + b_hh of every cell [cells*4H]
  AlignedVector<T> colsum_;              // backward: column sums of the gate gradients [cells*4H]
  AlignedVector<T> row_scratch_;         // [6H] per-row kernel scratch
  AlignedVector<T> packed_;              // makePacked() of the params (large float batches)
};

/// How one of Network's stages runs its matrix products.
template <typename T>
struct StageKernel {
  /// Network::makePacked() of the parameters: the small kernel (kernels::gemmSmallT) streams
  /// them, the batch-1 path of per-robot inference and team steps; null: Eigen's GEMM on the
  /// plain parameters.
  const T* packed = nullptr;
  bool reverse = false;    ///< small kernel: stream the weights last panel first (same results)
  bool invariant = false;  ///< small kernel: ForwardArgs::packed_batch_invariant
  bool bias_init = false;  ///< small kernel: a product with a bias starts its sums from it
};

/// The forward and backward of one network (stateless; parameters passed in as a flat array).
///
/// Besides the batched forward() and backward(), the network exposes the stages forward() is
/// made of, each over m rows of one layer: the encoder, the cells' input products, the
/// self-memory cell, one channel cell, the message codec and the head. RobotStep runs a robot's
/// step as a schedule of these stages at m = 1 on the packed weights (docs/design.md §2,
/// "Inference paths"); forward() calls the same stages over the whole batch, except for the
/// channel cells, which it gathers over the batch (one W_hh·h product per chain position, then
/// the cell's row kernel for every sample, the arithmetic of channelCell()).
template <typename T>
class Network {
 public:
  explicit Network(const NetworkSpec& spec);
  const NetworkSpec& spec() const { return spec_; }
  const ParameterLayout& layout() const { return layout_; }

  /// Largest row count for which a forward uses the small kernel (given transposed weights).
  static constexpr int kSmallBatchRows = 128;
  /// A copy of `params` with every weight matrix packed by kernels::packWeights() in place of its
  /// region (the stacked W_ih of all cells as one matrix), for ForwardArgs::packed. `out` has
  /// layout().size() elements.
  void makePacked(const T* params, T* out) const;

  /// Batched forward; caches what backward needs in `ws`.
  /// @throw std::invalid_argument on a batch larger than the workspace or missing pointers.
  void forward(const T* params, const ForwardArgs<T>& args, Workspace<T>& ws) const;

  /// Runs fn(0) and fn(1) concurrently and returns once both have returned.
  using PairRunner = std::function<void(const std::function<void(int)>&)>;
  /// forward() with the LSTM cells split over the two parts of `pair`: part 0 runs the first
  /// ceil((n+1)/2) channels, part 1 the other channels and the self-memory cell, each with its
  /// own slice of W_ih·x, its own scratch and only its own cells' weights (for one sample, each
  /// part's weights then fit one core's L2). Only the fcmnet variant on the small-batch path
  /// (ForwardArgs::packed, at most kSmallBatchRows rows) is split; anything else runs as
  /// forward(). Every value is computed by the same operations as in forward(): the results are
  /// bitwise the same.
  void forward(const T* params, const ForwardArgs<T>& args, Workspace<T>& ws,
               const PairRunner& pair) const;
  /// Backward of the last forward on `ws`; accumulates parameter gradients into args.grad.
  void backward(const T* params, const BackwardArgs<T>& args, Workspace<T>& ws) const;

  // --- Stages of forward(), over m rows (robot-major rows of one layer); `params` the flat
  // parameters (biases are read there), `kn` how the products run. ---

  /// Encoder: x [m][embed] = tanh(b_e + W_e·in + W_f·φ(in)), in [m][in_dim]; the Fourier features
  /// φ (fourier > 0; no W_f term otherwise) are written to `phi` [m][fourierDim()] (null when
  /// fourier is 0).
  void encode(const T* params, const StageKernel<T>& kn, int m, const T* in, T* phi, T* x) const;
  /// b_ih + b_hh of every cell [numCells()·4H], the gates' bias (cellInputs()).
  void cellBias(const T* params, T* bias) const;
  /// The input part of the gates of cells [c0, c1): for rows r < m, columns c·4H.. of gates
  /// [m][ldg] = bias + W_ih·x of cell c (x [m][embed], bias from cellBias()). All cells of a row
  /// read the same x: one product with the stacked W_ih.
  void cellInputs(const T* params, const StageKernel<T>& kn, int m, int c0, int c1, const T* x,
                  const T* bias, T* gates, int ldg) const;
  /// The self-memory cell: `a` [m][lda] holds its gates from cellInputs(); adds W_hh·h (h [m][H];
  /// null: the zero state, no product), applies the cell with the cell state c [m][H] (null: 0)
  /// in place (activations), writes c' [m][H] to cout and h' to hout (rows ldh apart).
  void memoryCell(const T* params, const StageKernel<T>& kn, int m, T* a, int lda, const T* h,
                  const T* c, T* cout, T* hout, int ldh) const;
  /// One robot's cell of channel k (one row): `a` [4H] holds its gates from cellInputs() and
  /// becomes its activations; writes c' to cout and h' to hout [H] (the message it sends). The
  /// incoming message is (h, c) [H] each, its gate part W_hh·h computed into `hh` [4H]
  /// (scratch); h null is no message: `lost` false for the first cell of a chain (no state),
  /// true for a lost message (the zero state, computed as forward() computes it).
  void channelCell(const T* params, const StageKernel<T>& kn, int k, T* a, const T* h, const T* c,
                   bool lost, T* hh, T* cout, T* hout) const;
  /// Binarized messages (bits > 0), the codec of channel k: the encoder, msg [m][2H] = (h, c) ->
  /// e1 [m][H] (tanh) -> x [m][bits] (tanh, the binarizer's input).
  void codecEncode(const T* params, const StageKernel<T>& kn, int k, int m, const T* msg, T* e1,
                   T* x) const;
  /// The binarizer of one message of channel k into chain position `to`: b [bits] = b(x), the
  /// sign (sign(0) = +1) or, `stochastic`, sampled with the key's draws (binarizeUniform). In
  /// place (b == x) allowed.
  static void binarizeMessage(const StepKey& key, int k, int to, bool stochastic, int bits,
                              const T* x, T* b);
  /// The decoder: b [m][bits] (±1, 0 for a dropped bit) -> d1 [m][H] (tanh) -> out [m][2H], the
  /// (h, c) the receiving cell takes.
  void codecDecode(const T* params, const StageKernel<T>& kn, int k, int m, const T* b, T* d1,
                   T* out) const;
  /// The head: out [m][spec().out] = b + W·features, features [m][headIn()] (rows ldf apart).
  void applyHead(const T* params, const StageKernel<T>& kn, int m, const T* features, int ldf,
                 T* out) const;
  /// Column of the self-memory output h in the head input (features).
  int memOffset() const {
    return spec_.variant == Variant::kFcmnet
               ? spec_.n * spec_.hidden
               : (spec_.variant == Variant::kCommnet ? spec_.hidden : 0);
  }

 private:
  /// C[m][n] (+)= A[m][k] · W^T for the weight [n][k] at flat offset `off`.
  void linear(const T* params, const StageKernel<T>& kn, size_t off, int m, int n, int k,
              const T* A, int lda, T* C, int ldc, bool acc) const;
  /// C[m][n] = bias + A[m][k] · W^T: the small kernel starting from the bias with kn.bias_init,
  /// else bias-filled rows accumulated by linear() (the small path's arithmetic, which
  /// packed_batch_invariant keeps).
  void biasLinear(const T* params, const StageKernel<T>& kn, size_t off, int m, int n, int k,
                  const T* A, int lda, T* C, int ldc, const T* bias) const;
  /// The stage kernel of the workspace's current forward with the weights `tp` (null: Eigen).
  static StageKernel<T> kernelOf(const T* tp, const Workspace<T>& ws) {
    return StageKernel<T>{tp, ws.flip_, ws.invariant_, ws.bias_init_};
  }
  /// W_ih·x, the self-memory cell and the channels of the cells [c0, c1) (see forward's split).
  void cellsForward(const T* params, const T* tp, const ForwardArgs<T>& args, Workspace<T>& ws,
                    int c0, int c1, T* hh, T* d2) const;
  /// Channels [k0, k1); hh [B][4H] and d2 [B][2H] scratch.
  void channelsForward(const T* params, const T* tp, const ForwardArgs<T>& args, Workspace<T>& ws,
                       int k0, int k1, T* hh, T* d2) const;
  void forwardImpl(const T* params, const ForwardArgs<T>& args, Workspace<T>& ws,
                   const PairRunner* pair) const;
  void commnetForward(const T* params, const T* tp, Workspace<T>& ws, int R) const;
  void channelsBackward(const T* params, const BackwardArgs<T>& args, Workspace<T>& ws,
                        T* grad) const;
  void commnetBackward(const T* params, Workspace<T>& ws, T* grad, int R) const;

  NetworkSpec spec_;
  ParameterLayout layout_;
  // offsets into the flat array
  size_t enc_w_, enc_b_, enc_f_ = 0, wih_, bih_, bhh_, whh_, head_w_, head_b_;
  std::vector<size_t> cn_w_, cn_b_;  // commnet rounds
  std::vector<size_t> cd_[8];        // codec per channel: w1 b1 w2 b2 w3 b3 w4 b4
};

extern template class Workspace<float>;
extern template class Workspace<double>;
extern template class Network<float>;
extern template class Network<double>;

}  // namespace fcmnet
