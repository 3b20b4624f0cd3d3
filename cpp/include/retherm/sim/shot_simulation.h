#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "retherm/engine/engine.h"
#include "retherm/plant/oa_probe.h"
#include "retherm/plant/thermal_site.h"

namespace retherm::sim {

/// Options of a simulated shot.
struct ShotSimulationOptions {
  int oa_per_step = 3;            ///< OA pulses per control period (3 kHz / 1 kHz)
  double idle_ms_before = 0.0;    ///< laser-off time before the shot request
  double extra_ms_after = 0.0;    ///< time simulated after the shot ends
  /// Drop the OA pulse with this index (0-based, counted from the start), to
  /// test loss; -1 drops none.
  std::int64_t drop_pulse = -1;
  /// Stop delivering OA pulses from this pulse index on (-1: never).
  std::int64_t stop_pulses_at = -1;
};

/// The outcome of a simulated shot: the engine's record and the true state.
struct ShotSimulationResult {
  engine::ShotRecord record;
  std::vector<double> t_ms;            ///< per control step, ms from loop start
  std::vector<double> true_temperature_c;
  std::vector<double> measured_temperature_c;
  std::vector<double> power_mw;
  std::vector<int> state;
};

/// Runs one shot through exactly the engine code on a simulated site, in
/// simulated time, with the timing convention of the paper's identified
/// model: the OA probe fires `oa_per_step` times per period (at the end of
/// each third of it), the engine steps at the end of each period on the
/// samples of that period, and its command is applied at once and held for
/// the next period; the site is integrated exactly between pulses.
/// Deterministic for a given probe seed.
ShotSimulationResult SimulateShot(const engine::EngineConfig& config,
                                  const plant::ThermalSiteParams& site,
                                  const plant::OaProbeParams& probe,
                                  const engine::ShotRequest& request,
                                  const ShotSimulationOptions& options = {});

/// Columns of SimulateShotMetrics().
enum ShotMetricsColumn {
  kRiseMs = 0,        ///< t_rise of the measured (averaged OA) temperature, ms
  kOvershootPct,      ///< M of the measured temperature, %
  kRatioPct,          ///< T_ratio of the measured temperature, %
  kPeakPowerMw,       ///< highest command, mW
  kFaultCode,         ///< engine::Fault as a number (0 = none)
  kTrueRiseMs,        ///< t_rise of the true site temperature at the control instants, ms
  kTrueOvershootPct,  ///< M of the true temperature, %
  kTrueRatioPct,      ///< T_ratio of the true temperature, %
  kTrueT95Ms,         ///< first control instant at which the true temperature covers 95 % of the rise, ms (inf: never)
  kNumShotMetricsColumns
};

/// The metrics of many noise-free shots at once (one per (tau, kappa, aim)
/// triple) through one engine, for design searches; rows of ShotMetricsColumn.
std::vector<std::array<double, kNumShotMetricsColumns>> SimulateShotMetrics(
    const engine::EngineConfig& config, const std::vector<double>& tau_ms,
    const std::vector<double>& kappa_c_per_mw, const std::vector<double>& aim_c,
    double duration_ms);

}  // namespace retherm::sim
