#pragma once

// The checks of command-line values that both processes give CLI11, for what
// its own validators let through: CLI::Range compares with < and >, which are
// false for NaN, so "--status-hz nan" passed a [0.1, 100] range; and an
// unsigned option reads "-1" as 2^64 - 1. A refused value is a CLI11
// ValidationError ("--option: ..."), hence exit status 2 through
// ParseCommandLine(). The --lcm-url check is the transport policy of
// lcm_url.h, so that a refused URL stops the command line, --check included.

#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>

#include "lcm_url.h"

namespace retherm::apps {

namespace internal {

inline std::string FormatBound(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

/// A floating-point value that is a finite number in [lo, hi] (neither NaN
/// nor +-inf, whatever the bounds); `rule` says so in the message.
inline CLI::Validator FiniteBetween(double lo, double hi, const std::string& rule, const std::string& description) {
  return CLI::Validator(
      [lo, hi, rule](std::string& input) -> std::string {
        double v = 0.0;
        if (!CLI::detail::lexical_cast(input, v) || !std::isfinite(v) || v < lo || v > hi) {
          return "value " + input + " is invalid: must be " + rule;
        }
        return {};
      },
      description);
}

}  // namespace internal

/// A floating-point option's value: a finite number in [lo, hi].
inline CLI::Validator FiniteRange(double lo, double hi) {
  const std::string range = "[" + internal::FormatBound(lo) + ", " + internal::FormatBound(hi) + "]";
  return internal::FiniteBetween(lo, hi, "a finite number in " + range, "finite in " + range);
}

/// A floating-point option whose range the core's own validation gives: any
/// finite number here.
inline CLI::Validator Finite() {
  return internal::FiniteBetween(std::numeric_limits<double>::lowest(), std::numeric_limits<double>::max(),
                                 "a finite number", "finite");
}

/// An unsigned integer option: refuses a sign, which CLI11 would otherwise
/// wrap ("-1" read as 2^64 - 1).
inline CLI::Validator UnsignedInteger() {
  return CLI::Validator(
      [](std::string& input) -> std::string {
        if (input.empty() || input.find_first_not_of("0123456789") != std::string::npos) {
          return "value " + input + " is invalid: must be an integer in [0, " +
                 std::to_string(std::numeric_limits<std::uint64_t>::max()) + "]";
        }
        return {};
      },
      "");
}

/// The --lcm-url option: the transport policy of lcm_url.h, checked while the
/// command line is parsed (so that --check refuses it too).
inline CLI::Validator AllowedLcmUrl() {
  return CLI::Validator([](std::string& input) { return CheckLcmUrl(input); }, "");
}

}  // namespace retherm::apps
