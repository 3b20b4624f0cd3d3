#pragma once

#include <cstddef>
#include <cstdint>

#include "retherm/engine/engine_config.h"
#include "retherm/engine/engine_state.h"

namespace retherm::engine {

/// What the supervisor looks at in one control step of an active shot.
struct SupervisorInput {
  std::int64_t now_us = 0;             ///< this step's time, us
  std::int64_t last_sample_us = -1;    ///< receipt time of the newest OA sample, -1 if none
  std::int64_t armed_us = 0;           ///< when the shot started (counts as a sample for the timeout)
  std::int64_t previous_step_us = -1;  ///< the previous step's time, -1 if none
  /// The lease of the previous step's command when it had power, us (0: none):
  /// a step later than that found the laser switched off by the bridge.
  double previous_lease_us = 0.0;
  double max_sample_temperature_c = 0.0;  ///< hottest single OA temperature of this step
  bool values_finite = true;              ///< every sample and computed value finite and valid
  double irradiation_ms = 0.0;            ///< treatment time so far including this step, ms
  double irradiation_cap_ms = 0.0;        ///< this shot's cap, ms
  bool check_temperature = false;         ///< whether temperatures exist yet (after calibration)
  bool sequence_ok = true;                ///< OA sequence numbers only went up since the shot started
  std::int64_t sequence_from = 0;         ///< if not: the sequence number before ...
  std::int64_t sequence_to = 0;           ///< ... and the one after
  bool implausible = false;               ///< implausible_count samples impossible for tissue within 10 ms
  int implausible_count = 0;              ///< (for the reason)
};

/// The reason of a kOaSequence fault (one wording for the step's check and
/// the engine's check between steps), into `out` of `size` bytes.
void FormatSequenceReason(char* out, std::size_t size, std::int64_t from, std::int64_t to) noexcept;

/// The safety supervisor: decides whether a step of an active shot is a
/// fault, and why. Check() is allocation- and exception-free; the reason is
/// formatted into a fixed buffer. The engine latches the first fault.
class Supervisor {
 public:
  Supervisor(const SupervisorConfig& supervisor, const LimitsConfig& limits);

  /// Fault::kNone, or the first fault found (in the order: non-finite,
  /// over-temperature, OA sequence, implausible samples, OA timeout, step
  /// gap, irradiation time; a second probe shows as a sequence going back
  /// rather than as the impossible temperatures its other site scale gives).
  [[nodiscard]] Fault Check(const SupervisorInput& input) noexcept;

  /// Readable reason of the last fault Check() returned.
  const char* reason() const { return reason_; }

 private:
  SupervisorConfig supervisor_;
  LimitsConfig limits_;
  char reason_[192] = {0};
};

}  // namespace retherm::engine
