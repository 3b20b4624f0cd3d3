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
  int oa_per_step = 3;          ///< OA pulses per control period (3 kHz / 1 kHz)
  double idle_ms_before = 0.0;  ///< laser-off time before the shot request
  double extra_ms_after = 0.0;  ///< time simulated after the shot ends
  /// Drop the OA pulse with this index (0-based, counted from the start), to
  /// test loss; -1 drops none.
  std::int64_t drop_pulse = -1;
  /// Stop delivering OA pulses from this pulse index on (-1: never).
  std::int64_t stop_pulses_at = -1;
  /// The probe is noise-free until the loop starts (the calibration's own
  /// error left out), noisy from loop start on.
  bool calibration_noise_free = false;
  /// A second, slow thermal mode: the site's rise is
  /// (1 - f) kappa/(tau s + 1) + f kappa/(r tau s + 1) times P, f this
  /// fraction of the gain and r = slow_mode_tau_factor (0: first order).
  double slow_mode_fraction = 0.0;
  double slow_mode_tau_factor = 10.0;
  /// Delivered power / commanded power (the laser's AOM curve off by this
  /// factor against the engine's; 1: as calibrated).
  double power_scale = 1.0;
  /// kappa drifts linearly from its value at loop start by this fraction over
  /// the requested duration (0: constant), e.g. 0.2 = +20 % at the end.
  double kappa_drift_rel = 0.0;
  /// Multiply every measured temperature rise (OA temperature - start) by
  /// this factor from loop start on: a probe that lies (1: honest).
  double probe_gain = 1.0;
};

/// The outcome of a simulated shot: the engine's record and the true state.
struct ShotSimulationResult {
  engine::ShotRecord record;
  std::vector<double> t_ms;  ///< per control step, ms from loop start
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
ShotSimulationResult SimulateShot(const engine::EngineConfig& config, const plant::ThermalSiteParams& site,
                                  const plant::OaProbeParams& probe, const engine::ShotRequest& request,
                                  const ShotSimulationOptions& options = {});

/// Columns of SimulateShotBatch(), all from the true site temperature at the
/// control instants unless marked measured.
enum ShotBatchColumn {
  kBatchT99Ms = 0,             ///< first instant the true rise reaches 99 % of the aim rise, ms (inf: never)
  kBatchPeakOverC,             ///< highest true rise - aim rise, degC (negative: stayed below)
  kBatchRatioAfterT99Pct,      ///< mean true T (absolute) from t99 to the end / aim * 100 (NaN: never)
  kBatchTrueOvershootPct,      ///< the paper's M of the true temperature, %
  kBatchTrueRatioPct,          ///< the paper's T_ratio of the true temperature, %
  kBatchMeasuredRiseMs,        ///< the engine's t_rise (measured temperature), ms
  kBatchMeasuredOvershootPct,  ///< the engine's M, %
  kBatchMeasuredRatioPct,      ///< the engine's T_ratio, %
  kBatchPeakPowerMw,           ///< highest command, mW
  kBatchAboveLimit,            ///< commands above limits.power_max_mw
  kBatchFaultCode,             ///< engine::Fault as a number
  kBatchControllerUsed,        ///< engine::ControllerUsed as a number
  kBatchFallbackMs,            ///< when the PID took over, ms (NaN: never)
  kBatchEstimatedTauMs,        ///< the model-based estimate at the end (NaN for the PID)
  kBatchEstimatedKappa,
  kNumShotBatchColumns
};

/// Many shots through SimulateShot() (one engine per shot, as a real one),
/// shot i on site (tau_ms[i], kappa[i]) with aim aim_c[i] and probe seed
/// seed[i], probe noise noise_c, with `options`; rows of ShotBatchColumn.
std::vector<std::array<double, kNumShotBatchColumns>> SimulateShotBatch(
    const engine::EngineConfig& config, const std::vector<double>& tau_ms, const std::vector<double>& kappa_c_per_mw,
    const std::vector<double>& aim_c, const std::vector<std::uint64_t>& seed, double noise_c, double duration_ms,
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
std::vector<std::array<double, kNumShotMetricsColumns>> SimulateShotMetrics(const engine::EngineConfig& config,
                                                                            const std::vector<double>& tau_ms,
                                                                            const std::vector<double>& kappa_c_per_mw,
                                                                            const std::vector<double>& aim_c,
                                                                            double duration_ms);

}  // namespace retherm::sim
