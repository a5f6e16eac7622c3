#include "fcmnet/core/wire_message.h"

#include <cmath>

namespace fcmnet {

void packBits(const float* pm1, int n, uint8_t* out) {
  for (int i = 0; i < (n + 7) / 8; ++i) out[i] = 0;
  for (int j = 0; j < n; ++j)
    if (pm1[j] >= 0.f) out[j / 8] = static_cast<uint8_t>(out[j / 8] | (1u << (j % 8)));
}

void unpackBits(const uint8_t* in, int n, float* pm1_out) {
  for (int j = 0; j < n; ++j) pm1_out[j] = (in[j / 8] >> (j % 8)) & 1u ? 1.f : -1.f;
}

std::string wireMessageError(const WireMessage& w, int hidden, int bits) {
  if (bits > 0) {
    const size_t bytes = static_cast<size_t>((bits + 7) / 8);
    if (w.bits.size() != bytes || !w.h.empty() || !w.c.empty())
      return "binarized message needs " + std::to_string(bytes) +
             " bytes of bits and no h/c (got " + std::to_string(w.bits.size()) + " bytes, " +
             std::to_string(w.h.size()) + "+" + std::to_string(w.c.size()) + " floats)";
    return "";
  }
  if (w.h.size() != static_cast<size_t>(hidden) || w.c.size() != static_cast<size_t>(hidden) ||
      !w.bits.empty())
    return "h and c need " + std::to_string(hidden) + " floats each (got " +
           std::to_string(w.h.size()) + " and " + std::to_string(w.c.size()) + ", " +
           std::to_string(w.bits.size()) + " bytes of bits)";
  for (size_t k = 0; k < w.h.size(); ++k)
    if (!std::isfinite(w.h[k]) || !std::isfinite(w.c[k]))
      return "non-finite value at index " + std::to_string(k);
  return "";
}

}  // namespace fcmnet
