#pragma once
/// @file init.h
/// Fresh parameters (docs/design.md §2): dense layers orthogonal (gain 1; the actor head 0.01 so
/// the first policy is near uniform), zero bias; LSTM weights uniform in ±1/sqrt(H) (PyTorch's
/// default), b_ih = 0 except its forget-gate slice = 1, b_hh = 0.

#include <cstdint>

#include "fcmnet/core/network.h"

namespace fcmnet {

/// Fills `params` (laid out by spec.layout()) from `seed`; deterministic.
template <typename T>
void initParameters(const NetworkSpec& spec, Parameters<T>& params, uint64_t seed);

/// Fills an [rows][cols] row-major matrix with a (semi-)orthogonal matrix times `gain`.
void orthogonalInit(double* w, int rows, int cols, double gain, uint64_t seed);

}  // namespace fcmnet
