#pragma once
/// @file network_index.h
/// The flat indices into Network's arrays, each named for the array and the axes it indexes, so
/// that network*.cpp say `plan(b, k, p)` and `gate(row, k)` where they said
/// `(size_t(b) * n + k) * n + p` and `size_t(row) * ldg + size_t(k) * G`. The same integers as
/// before: naming them changes no arithmetic. Private to fcmnet_model (src/model, not installed).
///
/// Rows of a batch are sample-major, robot-minor: robot i of sample b is row b·n + i.

#include <cstddef>

namespace fcmnet::index {

/// The row of robot i of sample b in a [B·n][...] array (inputs, gates, head input, memory).
inline int row(int n, int b, int i) {
  return b * n + i;
}

/// A communication-plan array [B][n channels][n positions]: Workspace::chain_ (the robot at each
/// position of each channel's chain), Workspace::lost_ and ForwardArgs::lost (the message into
/// each position lost). plan(b, k, p) is the entry of sample b, channel k, position p.
struct Plan {
  int n;
  size_t operator()(int b, int k, int p) const { return (size_t(b) * n + k) * n + p; }
};

/// The row of the robot at position p of channel k of sample b, read from a plan's chains.
inline int chainRow(const Plan& plan, const int* chain, int b, int k, int p) {
  return row(plan.n, b, chain[plan(b, k, p)]);
}

/// The arrays kept per hop of every chain, [n channels][n positions][max_batch][width], compact
/// over the batch: the cells' input states and c' (Workspace::hin_, cin_, cout_) and the codec's
/// buffers (msg_, e1_, e2_, bits_, noise_, dropped_, d1_; position p: the message from p to p+1).
/// first(k, p) is the row of sample 0 of channel k, position p: times the array's width, the
/// offset of its [B][width] block.
struct Hops {
  int n, max_batch;
  size_t first(int k, int p) const { return (size_t(k) * n + p) * size_t(max_batch); }
};

/// A [rows][blocks][width] array with rows `ld` apart: the gates [R][cells·4H] (a 4H block per
/// cell) and the head input [R][headIn()] (an H block per channel). (r, c) is the offset of
/// block c of row r.
struct RowBlocks {
  size_t ld, width;
  size_t operator()(int r, int c) const { return size_t(r) * ld + size_t(c) * width; }
};

}  // namespace fcmnet::index
