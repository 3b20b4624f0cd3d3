#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "retherm/control/model_based.h"
#include "retherm/control/pid.h"
#include "retherm/engine/aom_curve.h"
#include "retherm/engine/thermal_dose.h"
#include "retherm/enum_names.h"
#include "retherm/oa/grueneisen.h"
#include "retherm/oa/oa_calibration.h"

namespace retherm::engine {

/// [prefilter]: the reference prefilter W_R(z) (descending powers of z).
/// num = [1], den = [1] is no prefilter.
struct PrefilterConfig {
  std::vector<double> num{1.0};
  std::vector<double> den{1.0};
  void Validate() const;
};

/// [limits]: the hard safety limits.
struct LimitsConfig {
  double power_max_mw = 120.0;         ///< never commanded above this
  double temperature_max_c = 70.0;     ///< measured T above this is a fault
  double irradiation_max_ms = 1000.0;  ///< no shot irradiates longer
  /// The command lease: each AOM command may be applied this long at most,
  /// ms; the laser bridge switches the laser off when it expires without a
  /// successor (its watchdog, 5 ms, stays the last line). The engine sets
  /// each command's lease from physics (Engine::CommandLeaseUs): no longer
  /// than the hottest plausible site (supervisor.max_rate_c_per_ms at
  /// power_max_mw) would take at this power to pass the aim plus
  /// lease_margin_c or temperature_max_c, whichever is lower; never shorter
  /// than a period plus 0.5 ms plus the dead time's spread, so that a
  /// healthy loop's next command always comes first. Below the bridge's 5 ms
  /// watchdog.
  double command_lease_max_ms = 4.0;
  double lease_margin_c = 5.0;
  void Validate() const;
};

/// [calibration]: the per-site OA calibration.
struct CalibrationConfig {
  double start_temperature_c = 20.0;  ///< default known start temperature
  int samples = 9;                    ///< OA samples with the laser off (9 = 3 ms)
  double max_relative_spread = 0.2;   ///< std/mean of normalised amplitudes
  oa::GrueneisenModel grueneisen;     ///< Gamma(T) = offset + slope_per_c T
  int average_window = 3;             ///< OA samples averaged per control step
  /// The range of a known start temperature, degC (the config's default and
  /// every shot's own; above 45 degC the site is not at rest).
  static constexpr double kStartTemperatureMinC = 0.0;
  static constexpr double kStartTemperatureMaxC = 45.0;
  // The integer fields' ranges (Validate() and the TOML reader refuse others).
  static constexpr int kSamplesMin = oa::OaCalibration::kSamplesMin;
  static constexpr int kSamplesMax = oa::OaCalibration::kSamplesMax;
  static constexpr int kAverageWindowMin = 1;
  static constexpr int kAverageWindowMax = 8;
  void Validate() const;
};

/// [supervisor]: fault detection thresholds.
struct SupervisorConfig {
  double oa_timeout_ms = 2.0;    ///< no OA sample for longer than this: fault
  double step_gap_max_ms = 5.0;  ///< control steps further apart than this: fault
  /// A control step later than the last command's lease (the bridge switched
  /// the laser off meanwhile) is a fault (kDeadline): the loop does not
  /// resume from a site that cooled unseen. Off only where a host's stalls
  /// are tolerated on purpose (the test suite's relaxed timeouts).
  bool expired_lease_is_fault = true;
  /// Plausibility of each OA temperature against the last accepted one, dt
  /// (from the pulse counters) apart: |T - T_ref| <= rate * dt + margin, and
  /// T >= T_start - margin while heated. At 120 mW the fastest site of the
  /// band heats by ~11 degC/ms; the margin covers the probe's noise.
  double max_rate_c_per_ms = 12.0;
  double plausibility_margin_c = 4.0;
  /// This many rejected samples within 10 ms is a fault (a probe that lies).
  int implausible_fault_count = 3;
  static constexpr int kImplausibleFaultCountMin = 1;  ///< its range
  static constexpr int kImplausibleFaultCountMax = 1000;
  void Validate() const;
};

/// [interlock]: the treatment laser's interlocks (interlock_t from the
/// hardware bridge, IEC 60601-2-22 practice): a key switch, an emergency
/// stop and a foot switch. With `required`, emission starts only while the
/// latest message is fresher than timeout_ms, the key has been on for
/// arming_delay_ms (READY), the E-stop is released and the foot switch is
/// pressed; during a shot a released foot switch or key ends the shot (laser
/// off), a pressed E-stop or a stale message latches Fault::kInterlock. Off
/// by default (a bench without the hardware); a lab config sets it true
/// (config/lab_pid.toml).
struct InterlockConfig {
  bool required = false;
  double timeout_ms = 20.0;         ///< the bridge publishes at >= 100 Hz: two messages lost and a margin
  double arming_delay_ms = 1000.0;  ///< STANDBY -> READY this long after the key is turned on
  void Validate() const;
};

/// [controller] type: which control law runs the shot.
enum class ControllerType : std::int8_t {
  kPid = 0,         ///< the PID with its reference prefilter (the paper's structure)
  kModelBased = 1,  ///< control::ModelBasedController, the PID as its fallback
};

/// The names of the types as config files spell them ([controller] type).
inline constexpr EnumName<ControllerType> kControllerTypeNames[] = {
    {ControllerType::kPid, "pid"},
    {ControllerType::kModelBased, "model_based"},
};

const char* ToString(ControllerType type);

/// The whole engine configuration ([controller], [pid], [prefilter],
/// [limits], [calibration], [aom], [supervisor], [interlock]).
struct EngineConfig {
  double ts_s = 1e-3;                                     ///< [controller] sample time, s
  ControllerType controller_type = ControllerType::kPid;  ///< [controller] type
  control::PidConfig pid;                 ///< [pid]; its ts_s and limits follow the above (the fallback of model_based)
  control::ModelBasedConfig model_based;  ///< [model_based]; ts_s, oa_per_step, power_max_mw follow the above
  PrefilterConfig prefilter;
  LimitsConfig limits;
  CalibrationConfig calibration;
  AomCurve aom;
  SupervisorConfig supervisor;
  InterlockConfig interlock;
  DoseConfig dose;         ///< [dose]: the Arrhenius constants of the thermal dose (thermal_dose.h)
  std::string source;      ///< where it was loaded from (for messages)
  std::string provenance;  ///< the [provenance] table as TOML text (with its header), informational

  /// Copies ts_s and [0, power_max_mw] into `pid` (and ts_s, average_window,
  /// power_max_mw into `model_based`, validated only for that type), then validates every
  /// section and the cross-field rules (e.g. the AOM must reach power_max_mw).
  /// Throws std::invalid_argument naming the field, its value and the range.
  void Validate();

  /// The paper's controller (Sec. 3): Kp = 2.0673 mW/degC, Ti = 9.1690e-5 min,
  /// Td = -8.3629e-6 min, trapezoidal integrator, backward-difference
  /// derivative, integral sum correction, W_R as prefilter, 120 mW, 1 ms.
  static EngineConfig Paper();
};

}  // namespace retherm::engine
