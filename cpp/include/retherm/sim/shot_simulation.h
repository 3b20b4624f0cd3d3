#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "retherm/engine/engine.h"
#include "retherm/plant/oa_probe.h"
#include "retherm/plant/probe_fault.h"
#include "retherm/plant/thermal_site.h"

namespace retherm::sim {

/// How the jitter of a delay is drawn, per step or per sample.
enum class JitterKind : std::int8_t {
  kUniform = 0,      ///< uniform on [0, jitter]
  kExponential = 1,  ///< exponential with mean `jitter` (a loaded host's long tail), capped at 10x
};

/// What a host stall holds up.
enum class StallKind : std::int8_t {
  kEngine = 0,   ///< the engine process: its steps wait and the samples it receives meanwhile arrive at the end
  kSamples = 1,  ///< the probe's transport: the samples fired meanwhile arrive in a burst at the end
  kEither = 2,   ///< each stall one of the two, at random
};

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
  // How the site deviates from the first-order model: plant::SiteDeviation
  // (plant/heated_site.h), the physics retherm-plant treats too (its
  // --slow-mode-fraction, --slow-mode-tau-factor, --power-scale,
  // --kappa-drift-rel; the drift runs over the shot's duration here, from the
  // first CONTROLLING command the laser applies).
  /// A second, slow thermal mode: the site's rise is
  /// (1 - f) kappa/(tau s + 1) + f kappa/(r tau s + 1) times P, f this
  /// fraction of the gain and r = slow_mode_tau_factor (0: first order).
  double slow_mode_fraction = 0.0;
  double slow_mode_tau_factor = 10.0;
  /// Delivered power / commanded power (the laser's AOM curve off by this
  /// factor against the engine's; 1: as calibrated).
  double power_scale = 1.0;
  /// kappa drifts linearly from its value at the first heating command by
  /// this fraction over the requested duration (0: constant), e.g. 0.2 = +20 %
  /// at the end.
  double kappa_drift_rel = 0.0;
  /// Multiply every measured temperature rise (OA temperature - start) by
  /// this factor from loop start on: a probe that lies (1: honest).
  double probe_gain = 1.0;

  // The loop's timing. All zero: the lock-step convention of the design
  // model (and of the paper's identified model): each OA sample reaches the
  // engine the instant it fires, the engine steps on the last sample of each
  // period and the laser applies its command at once.

  /// OA sample transit, probe -> engine, us: the shortest, plus a jitter
  /// drawn per sample (`jitter_kind`). Samples arrive in the order they fired.
  double sample_latency_us = 0.0;
  double sample_jitter_us = 0.0;
  /// Actuation delay, engine step -> laser applies the command, us (the
  /// command's transit and the laser bridge's own delay): the shortest, plus
  /// a jitter drawn per command. Commands apply in the order they were sent.
  double actuation_delay_us = 0.0;
  double actuation_jitter_us = 0.0;
  JitterKind jitter_kind = JitterKind::kUniform;
  /// Each OA pulse is lost in transit with this probability.
  double pulse_loss = 0.0;
  /// Host stalls: a Poisson process of this rate (per second of simulated
  /// time), each stall lasting a duration uniform on [stall_min_ms,
  /// stall_max_ms], holding up what `stall_kind` says.
  double stall_rate_hz = 0.0;
  double stall_min_ms = 1.0;
  double stall_max_ms = 10.0;
  StallKind stall_kind = StallKind::kEither;
  /// One engine stall placed by the caller, besides the drawn ones: the
  /// engine holds from `engine_stall_at_ms` (simulated time from the start:
  /// the request comes at idle_ms_before, the loop starts after the
  /// calibration's samples) for `engine_stall_ms` (-1 or 0: none), as an
  /// engine stopped by SIGSTOP and continued.
  double engine_stall_at_ms = -1.0;
  double engine_stall_ms = 0.0;
  /// Seeds the draws of the timing (jitters, losses, stalls).
  std::uint64_t timing_seed = 1;
  /// The laser's own watchdog: off after this long without a new command, ms
  /// (as retherm-plant's --watchdog-ms; only a stall can trip it).
  double watchdog_ms = 5.0;
  /// The laser bridge ignores the command lease (aom_command_t valid_for_us)
  /// and holds each command until the next one or its watchdog, as
  /// retherm-plant --ignore-lease: to measure what the lease is worth.
  bool ignore_lease = false;
  /// The laser bridge reports when it applied each command (its power
  /// monitor), so the engine measures the dead time; false: it learns nothing
  /// (a bridge without a monitor). The engine starts the shot with a full
  /// window of such reports, as one that has been running against this bridge.
  bool report_dead_time = true;
  /// The bridge's report is this far off, us (what the engine is told minus
  /// what happened): e.g. -400 with a 400 us actuation delay tells the engine
  /// the lock-step timing its plan then wrongly assumes. 0: the truth.
  double reported_dead_time_error_us = 0.0;
  /// The backstop of a step whose last sample is lost: its expected arrival
  /// plus this slack, us (the engine app's --slack-us).
  double backstop_slack_us = 400.0;
  /// A fault of the probe, as retherm-plant --inject injects it (plant/probe_fault.h, the same injector):
  /// armed by the first command the laser applies in CONTROLLING, at the instant it applies it; from
  /// `at_ms` after that the samples the probe fires are withheld, sent twice (one behind the other) or
  /// altered, before their transit. It acts on every pulse fired: one lost in transit or dropped
  /// (drop_pulse, stop_pulses_at) still counts against its `count`, as with retherm-plant's --drop-every;
  /// the samples it withholds are not counted in lost_pulses. Default: none (the shot unchanged).
  plant::ProbeFaultPlan probe_fault;
};

/// The outcome of a simulated shot: the engine's record and the true state.
struct ShotSimulationResult {
  engine::ShotRecord record;
  std::vector<double> t_ms;  ///< per control step, ms from loop start
  std::vector<double> true_temperature_c;
  std::vector<double> measured_temperature_c;
  std::vector<double> power_mw;
  std::vector<int> state;
  /// The highest true temperature from loop start until the end of the
  /// simulation, exact (the site is tracked through every command and pulse,
  /// between which it moves monotonically): with a dead time the peak falls
  /// between the control instants. NaN when the loop never started.
  double true_peak_c = 0.0;
  /// Per step: the dead time of its command (probe stamp of the step's newest
  /// sample -> applied), us; NaN for a step whose last sample was lost.
  std::vector<double> dead_time_us;
  /// Per step: when it ran, ms from loop start (its nominal instant is t_ms).
  std::vector<double> step_ms;
  /// Why the engine refused to start the shot (Engine::start_refusal(), the
  /// dead-time policy "reject"); empty when it started.
  std::string refused;
  int stalls = 0;          ///< host stalls that began during the simulation
  int lost_pulses = 0;     ///< OA pulses lost in transit (pulse_loss) or dropped (drop_pulse, stop_pulses_at)
  int watchdog_trips = 0;  ///< times the laser's watchdog switched it off
  int lease_expiries = 0;  ///< commands whose lease expired with the laser on (switched off then)
  /// The probe fault (options.probe_fault), on the step_ms clock (ms from the loop start step's instant):
  /// when it armed (the first command applied in CONTROLLING) and when the probe fired the first sample
  /// it acted on (withheld, sent twice or altered); NaN: never.
  double probe_fault_armed_ms = std::numeric_limits<double>::quiet_NaN();
  double probe_fault_first_ms = std::numeric_limits<double>::quiet_NaN();
  int probe_fault_samples = 0;  ///< samples the fault acted on (silence: those withheld)
};

/// Runs one shot through exactly the engine code on a simulated site, in
/// simulated time. The OA probe fires `oa_per_step` times per period (at the
/// end of each n-th of it); each sample reaches the engine after its transit;
/// the engine's steps are scheduled by the engine app's own probe lock
/// (engine/probe_lock.h: on the last sample of each period, on a later
/// period's sample when it was lost, or on the backstop deadline), its OA
/// timeout is watched between steps and each sample judged on arrival
/// (Engine::CheckSampleNow) as the app does, and each command
/// reaches the laser after the actuation delay and holds until the next one
/// (or the laser's watchdog). The site is integrated exactly from event to
/// event. The laser bridge's reports of each applied command feed the
/// engine's dead-time estimate. With the default options this is the timing
/// convention of the paper's identified model (lock-step). Deterministic for
/// a given probe seed and timing seed. The engine averages the config's
/// calibration.average_window samples per step: with a window other than 3,
/// set `oa_per_step` to it for a probe that fires one window per period (as
/// SimulateShotMetrics() does). SimulateShotBatch() runs this loop;
/// SimulateShotMetrics() has a lock-step loop of its own, 2.7 times faster
/// for the PID (design searches run it millions of times), held to this one
/// by shot_simulation_test.cc.
ShotSimulationResult SimulateShot(const engine::EngineConfig& config, const plant::ThermalSiteParams& site,
                                  const plant::OaProbeParams& probe, const engine::ShotRequest& request,
                                  const ShotSimulationOptions& options = {});

/// The fraction of the rise that t99 is the time to (kBatchT99Ms); the same
/// as retherm.campaign.figures.T99_FRACTION.
constexpr double kT99Fraction = 0.99;

/// The first time a sampled trace (t_ms[k], y[k]) reaches `level`: with k the
/// first sample at or above it, the crossing interpolated linearly between
/// samples k - 1 and k,
///
///   t_ms[k-1] + (level - y[k-1]) / (y[k] - y[k-1]) (t_ms[k] - t_ms[k-1]),
///
/// or t_ms[k] when k is the first sample or y[k-1] is not finite; inf when
/// no sample reaches it. The rule of retherm.campaign.figures.first_crossing_ms
/// (which says NaN for never), on the same trace. Throws
/// std::invalid_argument when the lengths differ.
double FirstCrossingMs(const std::vector<double>& t_ms, const std::vector<double>& y, double level);

/// Columns of SimulateShotBatch(), all from the true site temperature at the
/// control instants unless marked measured.
enum ShotBatchColumn {
  /// When the true temperature reaches start + kT99Fraction (aim - start),
  /// ms from loop start: FirstCrossingMs() of the control steps' true
  /// temperature (interpolated between the control instants); inf: never.
  kBatchT99Ms = 0,
  kBatchPeakOverC,             ///< highest true rise - aim rise, degC, exact (ShotSimulationResult::true_peak_c)
  kBatchRatioAfterT99Pct,      ///< mean true T (absolute) of the control instants from t99 on / aim * 100 (NaN: never)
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
  kBatchDeadTimeMeanUs,       ///< mean dead time of the shot's commands, us
  kBatchPlannedDeadTimeHiUs,  ///< the upper dead time the model-based controller planned with (NaN: it did not run)
  kBatchRefused,              ///< 1 when the engine refused to start the shot (the dead-time policy), else 0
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
/// triple) through one engine, for design searches, in lock-step (no dead
/// time, the laser reporting each command applied at once; the config's
/// averaging window of pulses per period); rows of ShotMetricsColumn. The
/// same metrics as SimulateShot() in lock-step with `oa_per_step` the
/// config's window (shot_simulation_test.cc), in a loop of its own that skips
/// the event machinery.
std::vector<std::array<double, kNumShotMetricsColumns>> SimulateShotMetrics(const engine::EngineConfig& config,
                                                                            const std::vector<double>& tau_ms,
                                                                            const std::vector<double>& kappa_c_per_mw,
                                                                            const std::vector<double>& aim_c,
                                                                            double duration_ms);

}  // namespace retherm::sim
