#pragma once
/// @file lstm_kernels.h
/// Row kernels and GEMM wrappers shared by the batched network and the per-robot step, so both
/// compute the same arithmetic. Private to fcmnet_model (src/model, not installed); the model's
/// tests and bench_model include it to test and time the kernels themselves.
///
/// The kernels live in four headers: kernel_base.h (ISA, maps, register pin), gemm_kernels.h
/// (C += A·W^T and A·W), gemm_tn_kernels.h (G += D^T·X) and lstm_row_kernels.h (the row and
/// LSTM cell kernels). Include this one.
#include "gemm_kernels.h"
#include "gemm_tn_kernels.h"
#include "kernel_base.h"
#include "lstm_row_kernels.h"

// The register pin is for the kernels above only.
#undef FCMNET_IN_REGISTER
