#pragma once

#include <cstdint>
#include <string>

#include "retherm/engine/engine_config.h"

namespace retherm::engine {

/// A request to treat one site (see lcmtypes/retherm/shot_request_t.lcm).
struct ShotRequest {
  std::int64_t shot_id = 1;
  double aim_c = 40.0;               ///< absolute aim temperature, degC
  double duration_ms = 100.0;        ///< closed-loop time after calibration, ms
  double max_irradiation_ms = 0.0;   ///< cap; 0 = the config's limit
  double start_temperature_c = 0.0;  ///< 0 or NaN = the config's default
  /// The thermal dose Omega at which the irradiation ends (laser off in the
  /// step nearest to where the measured Omega reaches it: DoseAccumulator::
  /// Reached), or at max_irradiation_ms;
  /// duration_ms is then not used. 0: none (a fixed-time shot).
  double dose_target = 0.0;
  static constexpr double kDoseTargetMax = 1e6;
};

/// Checks a request against the config. Returns an empty string when it is
/// acceptable, else a message naming the field, its value and the allowed
/// range; a dose target that the aim held for the whole max_irradiation_ms
/// would not reach is refused with what it would reach. (Runs at the edge,
/// not in the 1 kHz step: it may allocate.)
std::string ValidateShotRequest(const ShotRequest& request, const EngineConfig& config);

/// The request with its defaults resolved from the config (0/NaN fields).
ShotRequest ResolveShotRequest(const ShotRequest& request, const EngineConfig& config);

/// The paper's metrics of one shot (Sec. 4), computed online.
struct ShotMetrics {
  double t_rise_ms = 0.0;      ///< loop start until T first >= aim (interpolated); NaN if never
  double overshoot_pct = 0.0;  ///< (max T - aim)/aim * 100, absolute degC
  double t_ratio_pct = 0.0;    ///< mean T after t_rise / aim * 100; NaN if never reached
  double peak_temperature_c = 0.0;
  double peak_power_mw = 0.0;
  double energy_mj = 0.0;  ///< sum of P * Ts
  int samples = 0;         ///< controlled samples
};

/// Online computation of ShotMetrics; Add() is O(1) and allocation-free.
/// Sample k (k = 0 at loop start) is at time k * Ts.
class ShotMetricsAccumulator {
 public:
  void Begin(double aim_c, double ts_s);
  void Add(double temperature_c, double power_mw) noexcept;
  ShotMetrics Finish() const noexcept;

 private:
  double aim_c_ = 0.0, ts_s_ = 1e-3;
  int k_ = 0;
  double prev_c_ = 0.0;
  double t_rise_ms_ = 0.0;
  bool risen_ = false;
  double sum_after_ = 0.0;
  int n_after_ = 0;
  double max_c_ = 0.0;
  double peak_power_mw_ = 0.0;
  double energy_mj_ = 0.0;
};

}  // namespace retherm::engine
