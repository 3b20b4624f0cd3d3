#include "retherm/engine/engine_config.h"

#include <stdexcept>

#include "retherm/control/discrete_filter.h"
#include "validation.h"

namespace retherm::engine {

using internal::RequireRange;

void PrefilterConfig::Validate() const {
  const control::DiscreteFilter f(num, den);  // throws on malformed coefficients
  if (!f.IsStable()) {
    throw std::invalid_argument("prefilter.den has a pole on or outside the unit circle: must be stable");
  }
  const double g = f.DcGain();
  if (!(g > 0.5 && g < 2.0)) internal::Invalid("prefilter DC gain", g, "in (0.5, 2) (a reference prefilter)");
}

void LimitsConfig::Validate() const {
  RequireRange("limits.power_max_mw", power_max_mw, 0.0, 1000.0, true);
  RequireRange("limits.temperature_max_c", temperature_max_c, 20.0, 100.0);
  RequireRange("limits.irradiation_max_ms", irradiation_max_ms, 1.0, 10000.0);
  RequireRange("limits.command_lease_max_ms", command_lease_max_ms, 0.5, 100.0);
  RequireRange("limits.lease_margin_c", lease_margin_c, 0.0, 50.0);
}

void CalibrationConfig::Validate() const {
  RequireRange("calibration.start_temperature_c", start_temperature_c, kStartTemperatureMinC, kStartTemperatureMaxC);
  RequireRange("calibration.samples", samples, kSamplesMin, kSamplesMax);
  RequireRange("calibration.max_relative_spread", max_relative_spread, 0.0, 10.0, true);
  RequireRange("calibration.average_window", average_window, kAverageWindowMin, kAverageWindowMax);
  grueneisen.Validate();
}

void SupervisorConfig::Validate() const {
  RequireRange("supervisor.oa_timeout_ms", oa_timeout_ms, 0.1, 100.0);
  RequireRange("supervisor.step_gap_max_ms", step_gap_max_ms, 1.0, 1000.0);
  RequireRange("supervisor.max_rate_c_per_ms", max_rate_c_per_ms, 0.1, 1000.0);
  RequireRange("supervisor.plausibility_margin_c", plausibility_margin_c, 0.1, 100.0);
  RequireRange("supervisor.implausible_fault_count", implausible_fault_count, kImplausibleFaultCountMin,
               kImplausibleFaultCountMax);
}

void InterlockConfig::Validate() const {
  RequireRange("interlock.timeout_ms", timeout_ms, 1.0, 1000.0);
  RequireRange("interlock.arming_delay_ms", arming_delay_ms, 0.0, 60000.0);
}

const char* ToString(ControllerType type) { return NameOf(kControllerTypeNames, type); }

void EngineConfig::Validate() {
  RequireRange("controller.ts_s", ts_s, 1e-4, 0.1);
  pid.ts_s = ts_s;
  limits.Validate();
  pid.u_min_mw = 0.0;
  pid.u_max_mw = limits.power_max_mw;
  pid.Validate();
  prefilter.Validate();
  calibration.Validate();
  aom.Validate();
  supervisor.Validate();
  interlock.Validate();
  dose.Validate();
  model_based.ts_s = ts_s;
  model_based.oa_per_step = calibration.average_window;
  model_based.power_max_mw = limits.power_max_mw;
  if (controller_type == ControllerType::kModelBased) {
    model_based.Validate();
  } else if (controller_type != ControllerType::kPid) {
    internal::Invalid("controller.type", static_cast<double>(controller_type), "pid (0) or model_based (1)");
  }
  if (aom.power_full_drive_mw < limits.power_max_mw) {
    throw std::invalid_argument("aom.power_full_drive_mw = " + internal::FormatValue(aom.power_full_drive_mw) +
                                " is invalid: must be >= limits.power_max_mw = " +
                                internal::FormatValue(limits.power_max_mw) + " (the AOM must reach the limit)");
  }
  if (limits.temperature_max_c <= calibration.start_temperature_c) {
    throw std::invalid_argument("limits.temperature_max_c = " + internal::FormatValue(limits.temperature_max_c) +
                                " is invalid: must be above calibration.start_temperature_c = " +
                                internal::FormatValue(calibration.start_temperature_c));
  }
  if (supervisor.step_gap_max_ms < 1.5 * ts_s * 1e3) {
    throw std::invalid_argument("supervisor.step_gap_max_ms = " + internal::FormatValue(supervisor.step_gap_max_ms) +
                                " is invalid: must be >= 1.5 sample periods");
  }
}

EngineConfig EngineConfig::Paper() {
  EngineConfig c;
  c.ts_s = 1e-3;
  c.pid.kp_mw_per_c = 2.0673;
  c.pid.ti_s = 9.1690e-5 * 60.0;
  c.pid.td_s = -8.3629e-6 * 60.0;
  c.pid.integrator = control::IntegratorForm::kTrapezoidal;
  c.pid.derivative = control::DerivativeForm::kBackwardDifference;
  c.pid.anti_windup = control::AntiWindup::kIntegralSumCorrection;
  c.prefilter.num = {0.0089, 0.0083};
  c.prefilter.den = {1.0, -1.7770, 0.7943};
  c.source = "EngineConfig::Paper()";
  c.Validate();
  return c;
}

}  // namespace retherm::engine
