#include "retherm/engine/engine_state.h"

namespace retherm::engine {

const char* ToString(EngineState state) {
  switch (state) {
    case EngineState::kIdle:
      return "IDLE";
    case EngineState::kCalibrating:
      return "CALIBRATING";
    case EngineState::kControlling:
      return "CONTROLLING";
    case EngineState::kDone:
      return "DONE";
    case EngineState::kFault:
      return "FAULT";
  }
  return "UNKNOWN";
}

const char* ToString(Fault fault) {
  switch (fault) {
    case Fault::kNone:
      return "none";
    case Fault::kOaTimeout:
      return "oa_timeout";
    case Fault::kNonFinite:
      return "non_finite";
    case Fault::kOverTemperature:
      return "over_temperature";
    case Fault::kIrradiationTime:
      return "irradiation_time";
    case Fault::kCalibration:
      return "calibration";
    case Fault::kDeadline:
      return "deadline";
    case Fault::kAborted:
      return "aborted";
    case Fault::kOaSequence:
      return "oa_sequence";
    case Fault::kForeignCommand:
      return "foreign_command";
    case Fault::kImplausibleSample:
      return "implausible_sample";
    case Fault::kInterlock:
      return "interlock";
  }
  return "unknown";
}

}  // namespace retherm::engine
