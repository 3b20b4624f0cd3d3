#include "retherm/engine/supervisor.h"

#include <cstdio>

namespace retherm::engine {

void FormatSequenceReason(char* out, std::size_t size, std::int64_t from, std::int64_t to) noexcept {
  std::snprintf(out, size,
                "OA sequence number went from %lld to %lld: two probes on one transport, or the probe restarted",
                static_cast<long long>(from), static_cast<long long>(to));
}

Supervisor::Supervisor(const SupervisorConfig& supervisor, const LimitsConfig& limits)
    : supervisor_(supervisor), limits_(limits) {
  supervisor_.Validate();
  limits_.Validate();
}

Fault Supervisor::Check(const SupervisorInput& in) noexcept {
  if (!in.values_finite) {
    std::snprintf(reason_, sizeof reason_, "invalid OA sample or value (non-finite, or pulse energy <= 0)");
    return Fault::kNonFinite;
  }
  if (in.check_temperature && in.max_sample_temperature_c > limits_.temperature_max_c) {
    std::snprintf(reason_, sizeof reason_, "measured temperature %.2f degC above the hard limit %.2f degC",
                  in.max_sample_temperature_c, limits_.temperature_max_c);
    return Fault::kOverTemperature;
  }
  if (!in.sequence_ok) {
    FormatSequenceReason(reason_, sizeof reason_, in.sequence_from, in.sequence_to);
    return Fault::kOaSequence;
  }
  if (in.implausible) {
    std::snprintf(reason_, sizeof reason_,
                  "%d OA samples within 10 ms impossible for tissue (changing faster than physics allows, or "
                  "colder than the start): the probe cannot be trusted",
                  in.implausible_count);
    return Fault::kImplausibleSample;
  }
  const std::int64_t since_us = in.now_us - (in.last_sample_us >= in.armed_us ? in.last_sample_us : in.armed_us);
  if (since_us > static_cast<std::int64_t>(supervisor_.oa_timeout_ms * 1e3)) {
    std::snprintf(reason_, sizeof reason_, "no OA sample for %.3f ms (limit %.3f ms)", since_us * 1e-3,
                  supervisor_.oa_timeout_ms);
    return Fault::kOaTimeout;
  }
  if (in.previous_step_us >= 0) {
    const std::int64_t gap_us = in.now_us - in.previous_step_us;
    if (gap_us < 0) {
      std::snprintf(reason_, sizeof reason_, "the clock went back %.3f ms between control steps", -gap_us * 1e-3);
      return Fault::kDeadline;
    }
    if (gap_us > static_cast<std::int64_t>(supervisor_.step_gap_max_ms * 1e3)) {
      std::snprintf(reason_, sizeof reason_, "control steps %.3f ms apart (limit %.3f ms)", gap_us * 1e-3,
                    supervisor_.step_gap_max_ms);
      return Fault::kDeadline;
    }
    if (in.previous_lease_us > 0.0 && static_cast<double>(gap_us) > in.previous_lease_us) {
      std::snprintf(reason_, sizeof reason_,
                    "control steps %.3f ms apart: the last command's lease of %.3f ms expired between them (the "
                    "laser bridge switched the laser off)",
                    gap_us * 1e-3, in.previous_lease_us * 1e-3);
      return Fault::kDeadline;
    }
  }
  if (in.irradiation_ms > in.irradiation_cap_ms + 1e-9) {
    std::snprintf(reason_, sizeof reason_, "irradiation time %.3f ms exceeds the shot's cap %.3f ms", in.irradiation_ms,
                  in.irradiation_cap_ms);
    return Fault::kIrradiationTime;
  }
  reason_[0] = '\0';
  return Fault::kNone;
}

}  // namespace retherm::engine
