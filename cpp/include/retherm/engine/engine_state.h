#pragma once

#include <cstdint>

namespace retherm::engine {

/// Engine states; the values equal aom_command_t's STATE_* constants.
enum class EngineState : std::int8_t {
  kIdle = 0,         ///< laser off, waiting for a shot
  kCalibrating = 1,  ///< laser off, collecting OA samples at the start temperature
  kControlling = 2,  ///< closed loop
  kDone = 3,         ///< shot finished, laser off, result available
  kFault = 4,        ///< latched, laser off until Reset()
};

/// Latched faults; the values equal engine_status_t's FAULT_* constants.
enum class Fault : std::int16_t {
  kNone = 0,
  kOaTimeout = 1,           ///< no OA sample for longer than the configured time
  kNonFinite = 2,           ///< a non-finite or invalid OA sample or value
  kOverTemperature = 3,     ///< measured temperature above the hard limit
  kIrradiationTime = 4,     ///< irradiation longer than the shot's cap
  kCalibration = 5,         ///< calibration samples unusable
  kDeadline = 6,            ///< control step late by more than the configured gap
  kAborted = 7,             ///< operator abort (or the engine stopped)
  kOaSequence = 8,          ///< OA sequence number repeated or went back (two probes, or a restarted one)
  kForeignCommand = 9,      ///< another engine commands the laser on the same transport
  kImplausibleSample = 10,  ///< OA samples impossible for tissue, repeatedly (a probe that lies)
  kInterlock = 11,          ///< the emergency stop pressed, or no fresh interlock message ([interlock] required)
};

const char* ToString(EngineState state);
const char* ToString(Fault fault);

}  // namespace retherm::engine
