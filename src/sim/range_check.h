#pragma once
/// @file range_check.h
/// Private to fcmnet_sim: the range check behind the options' validate() (ArenaOptions,
/// DeployMappingOptions), so every option error reads the same way.

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace fcmnet::sim::detail {

/// A double with every digit it needs to round-trip.
inline std::string fmt(double v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}

/// Checks lo (<|<=) value (<|<=) hi; NaN fails every comparison. @throw std::invalid_argument
/// "<owner>.<field> = <value>: must be in [lo, hi]" (brackets as open or closed).
inline void checkRange(const char* owner, const char* field, double value, double lo, bool lo_open,
                       double hi, bool hi_open) {
  const bool ok = std::isfinite(value) && (lo_open ? value > lo : value >= lo) &&
                  (hi_open ? value < hi : value <= hi);
  if (!ok)
    throw std::invalid_argument(std::string(owner) + "." + field + " = " + fmt(value) +
                                ": must be in " + (lo_open ? "(" : "[") + fmt(lo) + ", " + fmt(hi) +
                                (hi_open ? ")" : "]"));
}

}  // namespace fcmnet::sim::detail
