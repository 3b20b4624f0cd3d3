#pragma once

// Helpers that format the precise messages of std::invalid_argument thrown by
// the Validate() functions: "<field> = <value> is invalid: must be <rule>".

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace retherm::internal {

inline std::string FormatValue(double v) {
  std::ostringstream s;
  s.precision(10);
  s << v;
  return s.str();
}

[[noreturn]] inline void Invalid(const std::string& field, double value, const std::string& rule) {
  throw std::invalid_argument(field + " = " + FormatValue(value) + " is invalid: must be " + rule);
}

inline void RequireFinite(const std::string& field, double v) {
  if (!std::isfinite(v)) Invalid(field, v, "a finite number");
}

/// lo < v < hi (open) or lo <= v <= hi (closed) per flags.
inline void RequireRange(const std::string& field, double v, double lo, double hi, bool lo_open = false,
                         bool hi_open = false) {
  RequireFinite(field, v);
  const bool ok_lo = lo_open ? v > lo : v >= lo;
  const bool ok_hi = hi_open ? v < hi : v <= hi;
  if (!ok_lo || !ok_hi) {
    Invalid(
        field, v,
        std::string("in ") + (lo_open ? "(" : "[") + FormatValue(lo) + ", " + FormatValue(hi) + (hi_open ? ")" : "]"));
  }
}

}  // namespace retherm::internal
