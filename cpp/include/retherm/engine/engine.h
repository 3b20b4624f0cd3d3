#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "retherm/control/discrete_filter.h"
#include "retherm/control/model_based.h"
#include "retherm/control/pid.h"
#include "retherm/engine/dead_time.h"
#include "retherm/engine/engine_config.h"
#include "retherm/engine/engine_state.h"
#include "retherm/engine/interlock.h"
#include "retherm/engine/shot.h"
#include "retherm/engine/supervisor.h"
#include "retherm/enum_names.h"
#include "retherm/oa/oa_averager.h"
#include "retherm/oa/oa_calibration.h"
#include "retherm/oa/oa_sample.h"

namespace retherm::engine {

/// The command of one control step.
struct StepOutput {
  double power_mw = 0.0;     ///< treatment power, always in [0, power_max_mw]
  double drive_level = 0.0;  ///< AOM drive for power_mw, [0, 1]
  EngineState state = EngineState::kIdle;
  double temperature_c = 0.0;   ///< this step's measurement (NaN before calibration)
  double reference_c = 0.0;     ///< prefiltered reference, absolute degC (NaN if none)
  int samples = 0;              ///< OA samples processed in this step
  bool shot_ended = false;      ///< the shot ended (DONE or FAULT) in or since the previous step
  std::int64_t step_index = 0;  ///< this step's number, counted over the engine's life (ObserveDeadTime())
  /// How long the laser may apply this command, us (the command lease,
  /// LimitsConfig::command_lease_max_ms; Engine::CommandLeaseUs).
  double valid_for_us = 0.0;
};

/// One row of a shot's 1 kHz trace.
struct TracePoint {
  float t_ms = 0.0f;  ///< ms from loop start (negative while calibrating)
  float temperature_c = 0.0f;
  float reference_c = 0.0f;
  float power_mw = 0.0f;
  EngineState state = EngineState::kIdle;
  float dose = 0.0f;  ///< Omega so far, from loop start to this step (ShotRecord::dose; 0 while calibrating)
};

/// Which control law ran a shot.
enum class ControllerUsed : std::int8_t {
  kPid = 0,                ///< the PID all along ([controller] type = "pid")
  kModelBased = 1,         ///< the model-based controller all along
  kModelBasedThenPid = 2,  ///< model-based, then the PID took over (see controller_reason)
  kPidDeadTime = 3,        ///< model-based configured, but the dead time was above its bound (or not measured)
};

/// The names of the control laws as shot results and reports spell them.
inline constexpr EnumName<ControllerUsed> kControllerUsedNames[] = {
    {ControllerUsed::kPid, "pid"},
    {ControllerUsed::kModelBased, "model_based"},
    {ControllerUsed::kModelBasedThenPid, "model_based_then_pid"},
    {ControllerUsed::kPidDeadTime, "pid_dead_time"},
};

const char* ToString(ControllerUsed used);

/// Everything about the current or last shot.
struct ShotRecord {
  ShotRequest request;  ///< with defaults resolved
  ShotMetrics metrics;  ///< valid once ended
  /// The thermal dose Omega of the measured temperature since the loop
  /// started (thermal_dose.h; kept up to date while the shot runs), whether
  /// the request's dose target ended the irradiation, and when, ms from loop
  /// start (NaN: it did not).
  double dose = 0.0;
  bool dose_reached = false;
  double t_dose_ms = 0.0;
  /// The dose's relative standard deviation from the calibration's standard error (its relative spread /
  /// sqrt(samples)) through DoseAccumulator::CalibrationSensitivity(); NaN before a calibration completed.
  double dose_rel_sd = 0.0;
  /// How long after the instant its last measurement stands for the laser goes off, us, as a dose target's
  /// stop rule counts it (DoseAccumulator::Reached(target, lead)): the samples' mean lags the step by half the
  /// averaging window, and the command reaches the laser the loop's dead time later (its median at the
  /// request; 0 while not measured).
  double dose_lead_us = 0.0;
  Fault fault = Fault::kNone;
  std::array<char, 192> reason{};  ///< fault reason, NUL-terminated
  std::vector<TracePoint> trace;   ///< capacity reserved at construction
  bool trace_truncated = false;
  bool ended = false;
  /// Ended by the interlocks without a fault (the foot switch released, the
  /// key turned off): the laser off, not latched, `reason` says which.
  bool stopped = false;
  double calibration_scale = 0.0;
  double calibration_spread = 0.0;
  ControllerUsed controller_used = ControllerUsed::kPid;
  double fallback_ms = 0.0;                   ///< ms from loop start when the PID took over (NaN: it did not)
  std::array<char, 160> controller_reason{};  ///< why the controller ran / fell back, NUL-terminated
  double estimated_tau_ms = 0.0;              ///< model-based: last estimate of tau (NaN for the PID)
  double estimated_kappa_c_per_mw = 0.0;      ///< model-based: last estimate of kappa (NaN for the PID)
  /// The loop's dead time as the engine knew it when the shot started and when it ended.
  DeadTimeEstimate dead_time_at_start;
  DeadTimeEstimate dead_time_at_end;
  /// What the model-based controller planned with, us: the nominal and the
  /// interval its safety bound held for (NaN when it did not run).
  double planned_dead_time_us = 0.0;
  double planned_dead_time_lo_us = 0.0;
  double planned_dead_time_hi_us = 0.0;
};

/// The 1 kHz closed-loop engine: OA ingestion, per-site calibration,
/// averaging, reference prefilter, PID with anti-windup (or the model-based
/// controller with the PID as its bumpless fallback), power clamp, AOM
/// drive, and the safety supervisor, as one state machine
///
///   IDLE -> CALIBRATING -> CONTROLLING -> DONE,  any active state -> FAULT.
///
/// The engine knows no clock, thread or transport: the caller pushes OA
/// samples (stamped with their receipt time) and calls Step() once per
/// sample period with the current time. PushOaSample(), StartShot(), Step(),
/// Abort() and Reset() neither allocate, lock, throw nor do I/O.
///
/// Timing: the samples pushed since the previous step are processed in
/// Step(); while calibrating they calibrate the site (laser off); once the
/// calibration is complete the loop starts in that same step (k = 0, the
/// measurement being the mean of the newest samples) and the command of step
/// k is meant to be applied at once and held until step k + 1.
class Engine {
 public:
  static constexpr int kPendingCapacity = 64;

  /// Validates a copy of `config` (throws std::invalid_argument).
  explicit Engine(const EngineConfig& config);

  /// Observations of a dead time below this many, or none for this long,
  /// are no measurement: the model-based controller does not run.
  static constexpr int kDeadTimeMinObservations = 32;
  static constexpr std::int64_t kDeadTimeMaxAgeUs = 200000;

  /// Start a shot. `request` must have passed ValidateShotRequest(); the
  /// engine re-checks the essentials and returns false (and does nothing)
  /// if the request is unusable or the engine is not IDLE or DONE, or when
  /// the interlocks do not permit a start (interlock.required: start_refusal()
  /// names the interlock), or when
  /// the config runs the model-based controller, the dead time is above
  /// model_based.max_dead_time_us (or not measured) and its policy is
  /// kReject: start_refusal() then says why.
  [[nodiscard]] bool StartShot(const ShotRequest& request, std::int64_t now_us) noexcept;

  /// Why the last StartShot() that returned false refused the shot, when it
  /// was not the request or the state: the interlocks or the dead time (else
  /// empty).
  const char* start_refusal() const { return refusal_.data(); }

  /// One observation of the loop's dead time (see dead_time.h), made at
  /// `now_us`: the instant the laser applied the command of step
  /// `step_index` (StepOutput::step_index; -1: not known) minus the probe's
  /// stamp of the newest sample that step averaged, us. Fed by the transport
  /// from the laser bridge's reports (or by the simulation). The observation
  /// of the previous step's command also tells the model-based controller
  /// when that command took over.
  void ObserveDeadTime(double dead_time_us, std::int64_t now_us, std::int64_t step_index = -1) noexcept;

  /// The running estimate of the dead time.
  DeadTimeEstimate dead_time() const noexcept { return dead_time_.Estimate(); }

  /// Queue one received OA sample for the next Step(). A sample whose
  /// sequence number repeats the previous one is a duplicate: dropped and
  /// counted; one that goes back is judged by the next Step() (a fault while
  /// a shot is active).
  void PushOaSample(const oa::OaSample& sample) noexcept;

  /// Between steps: latches the OA timeout the moment it passes, without a
  /// control step, when no sample has arrived for longer than
  /// supervisor.oa_timeout_ms (counted from the newest of the samples pushed,
  /// `last_arrival_us` (a sample received but not yet pushed) and the shot's
  /// start). Returns true when it latched the fault now; the caller then
  /// commands the laser off at once. The next Step() reports the shot's end.
  [[nodiscard]] bool CheckOaTimeout(std::int64_t now_us, std::int64_t last_arrival_us) noexcept;

  /// Between steps, on each received sample in arrival order: latches at once,
  /// without waiting for the step of its millisecond, kOaSequence for a pulse
  /// counter below the newest seen in this shot (the step's rule) and
  /// kNonFinite for a sample that is not valid (oa::IsValid). Returns true when
  /// it latched the fault now; the caller then commands the laser off at once.
  [[nodiscard]] bool CheckSampleNow(const oa::OaSample& sample) noexcept;

  /// An interlock message received at `receipt_us` ([interlock]). Judged at
  /// once during a shot: a released foot switch or key ends it (DONE, the
  /// record `stopped`), a pressed E-stop latches Fault::kInterlock. Returns
  /// true when the shot ended now; the caller then commands the laser off at
  /// once. The next Step() reports the shot's end.
  [[nodiscard]] bool PushInterlock(const InterlockReading& reading, std::int64_t receipt_us) noexcept;

  /// Between steps: latches Fault::kInterlock the moment the latest interlock
  /// message goes stale during a shot (interlock_stale_at_us(); only when
  /// interlock.required). Returns true when it latched now.
  [[nodiscard]] bool CheckInterlockTimeout(std::int64_t now_us) noexcept;

  /// When the latest interlock message goes stale, us (-1: none received or
  /// not required): the caller wakes then during a shot.
  std::int64_t interlock_stale_at_us() const noexcept {
    return config_.interlock.required ? interlock_.stale_at_us() : -1;
  }

  /// The interlocks as the engine knows them at `now_us` (status, console).
  InterlockView interlock(std::int64_t now_us) const noexcept { return interlock_.View(now_us); }

  /// One control period at time `now_us`.
  [[nodiscard]] StepOutput Step(std::int64_t now_us) noexcept;

  /// The lease of a command of `power_mw` sent on a measured `temperature_c`,
  /// us (StepOutput::valid_for_us): the time in which the site, heating at
  /// the rate measured over the last step (`slope_c_per_ms`, at least 0)
  /// plus kLeaseSlopeMarginCPerMs plus what the hottest plausible site
  /// (supervisor.max_rate_c_per_ms at limits.power_max_mw, in proportion)
  /// gains from `power_increase_mw` (the command's rise over the last two),
  /// would pass the lower of the aim + limits.lease_margin_c and
  /// limits.temperature_max_c, less half a period (the measurement's age).
  /// At least a period plus the dead time's spread at the shot's start (max
  /// - min of the window, late commands included; DeadTimeEstimate::kLateUs
  /// without a measurement) plus kLateUs, so that a healthy loop's next
  /// command comes first (a cut between healthy commands would disturb the
  /// control: seen with p99 - min under ThreadSanitizer); at most
  /// limits.command_lease_max_ms, also the lease of a command of no power.
  /// A step later than the last command's lease is a fault (kDeadline): the
  /// bridge switched the laser off, and the loop does not resume from a site
  /// that cooled meanwhile.
  double CommandLeaseUs(double power_mw, double temperature_c, double slope_c_per_ms,
                        double power_increase_mw) const noexcept;
  /// The measured slope's noise the lease allows for, degC/ms (3 sd of the
  /// slope of two 3-sample means at 0.5 degC probe noise: ~0.6).
  static constexpr double kLeaseSlopeMarginCPerMs = 1.0;

  /// Operator abort: an active shot ends in FAULT (kAborted), laser off,
  /// with `reason` (copied, truncated to the record's reason size).
  void Abort(const char* reason = "aborted by the operator") noexcept;

  /// The transport saw an AOM command from another engine: an active shot
  /// ends in FAULT (kForeignCommand), laser off.
  void ReportForeignCommand() noexcept;

  /// Clear a latched fault or a finished shot: back to IDLE. Returns false
  /// (and does nothing) while a shot is active.
  bool Reset() noexcept;

  EngineState state() const { return state_; }
  /// The latched fault while in FAULT, else Fault::kNone.
  Fault fault() const { return state_ == EngineState::kFault ? record_.fault : Fault::kNone; }
  const char* fault_reason() const { return state_ == EngineState::kFault ? record_.reason.data() : ""; }
  const ShotRecord& record() const { return record_; }
  const EngineConfig& config() const { return config_; }
  std::int64_t oa_samples_received() const { return oa_received_; }
  std::int64_t oa_samples_lost() const { return oa_lost_; }
  std::int64_t oa_samples_dropped() const { return oa_dropped_; }
  /// Samples dropped because their sequence number repeated the previous one.
  std::int64_t oa_duplicates() const { return oa_duplicates_; }
  /// Samples rejected as impossible for tissue before they reached the controller.
  std::int64_t oa_samples_rejected() const { return oa_rejected_; }

 private:
  StepOutput StepImpl(std::int64_t now_us) noexcept;
  double lease_floor_us_ = 0.0;  // a period + kLateUs + the dead time's spread at the shot's start
  double last_lease_us_ = 0.0;   // the lease of the last command with power (0: none)
  /// What the supervisor sees of the shot now (the samples' part is added by the phase's step).
  SupervisorInput SupervisedNow(std::int64_t now_us) const noexcept;
  /// A CALIBRATING step: false (and `out` the step's output) while the calibration goes on or when it
  /// failed; true when it completed in this step and the loop starts in it (ControlStep follows).
  bool CalibrationStep(SupervisorInput* in, int samples, std::int64_t now_us, StepOutput* out) noexcept;
  /// A CONTROLLING step: the step's samples averaged, supervised, the control law, the limit.
  StepOutput ControlStep(SupervisorInput* in, int samples, std::int64_t now_us) noexcept;
  /// The control law of this step on the averaged temperature: the model-based controller while it runs
  /// (handing over to the PID, bumplessly, when it must stop), else the PID. Returns the command (mW,
  /// before the limit) and the reference the trace shows (absolute degC).
  double ControlLaw(double temperature_c, std::int64_t now_us, double* shown_reference_c) noexcept;
  void LatchFault(Fault fault, const char* reason) noexcept;
  /// Ends the active shot by the interlocks now, if they say so (latched or
  /// stopped); returns whether it did.
  bool InterlockEnds(std::int64_t now_us) noexcept;
  void EndShot() noexcept;
  void SetTimeOrigin(int step) noexcept;
  void Record(const StepOutput& out) noexcept;
  StepOutput Off(double temperature_c) const noexcept;
  /// The laser-off output of the step in which the shot ended (DONE or a
  /// latched fault), recorded.
  StepOutput EndingStep(double temperature_c, int samples, std::int64_t now_us) noexcept;
  /// Convert this step's samples to temperatures into the averager.
  void ConvertPending(double* max_c, bool* finite) noexcept;

  EngineConfig config_;
  control::Pid pid_;
  control::ModelBasedController model_based_;
  bool model_based_active_ = false;  // this shot is (still) run by model_based_
  DeadTimeEstimator dead_time_;
  std::int64_t step_index_ = 0;           // Step() calls so far
  std::int64_t controlled_step_ = -1;     // index of the last step the model-based controller commanded
  double controlled_dead_time_us_ = 0.0;  // its reported dead time (NaN: not yet)
  std::array<char, 192> refusal_{};
  /// The model-based controller's dead-time plan for a shot starting at
  /// `now_us`; false (and `why` filled) when it must not run.
  bool DeadTimeAllows(std::int64_t now_us, DeadTimePlan* plan, char* why, std::size_t why_size) const noexcept;
  /// Mid-shot: whether the model-based controller may go on with the dead
  /// time measured now: it follows a wider estimate up to the model's limit
  /// (kMaxDeadTimeRel Ts), the admission bound aside; false (a dead time
  /// beyond that limit, or no report for kDeadTimeMaxAgeUs) fills `why`.
  bool FollowDeadTime(std::int64_t now_us, char* why, std::size_t why_size) noexcept;
  /// Bumpless hand-over to the PID within the shot, with the reason.
  void FallBackToPid(const char* why, double error_c) noexcept;
  double u_prev_mw_ = 0.0;   // previous command
  double u_prev2_mw_ = 0.0;  // the one before
  control::DiscreteFilter prefilter_;
  oa::OaCalibration calibration_;
  oa::OaAverager averager_;
  Supervisor supervisor_;
  Interlock interlock_;
  ShotMetricsAccumulator metrics_;
  DoseAccumulator dose_;

  EngineState state_ = EngineState::kIdle;
  ShotRecord record_;
  std::array<oa::OaSample, kPendingCapacity> pending_{};
  int pending_head_ = 0, pending_count_ = 0;
  std::int64_t last_seq_ = -1;
  std::int64_t checked_seq_ = -1;  // the newest pulse counter CheckSampleNow saw in this shot
  std::int64_t last_sample_us_ = -1;
  std::int64_t previous_step_us_ = -1;
  std::int64_t armed_us_ = 0;
  int steps_ = 0;              // steps since the shot started
  int loop_start_step_ = -1;   // value of steps_ at loop start
  int time_origin_step_ = -1;  // step of trace time 0 (loop start), -1 until known
  int k_ = 0;                  // control step index since loop start
  int steps_planned_ = 0;
  double irradiation_ms_ = 0.0;
  double rise_c_ = 0.0;  // aim - start, degC
  double last_temperature_c_ = 0.0;
  bool sequence_ok_ = true;  // OA seq only went up since the shot started
  std::int64_t sequence_from_ = 0, sequence_to_ = 0;
  bool ended_reported_ = true;  // the end of the last shot was reported by a Step()
  std::int64_t oa_received_ = 0, oa_lost_ = 0, oa_dropped_ = 0, oa_duplicates_ = 0, oa_rejected_ = 0;
  // Plausibility: the last accepted temperature and its pulse counter, and the
  // counters of the latest rejections (a ring of implausible_fault_count).
  double reference_c_ = 0.0;
  std::int64_t reference_seq_ = -1;
  static constexpr int kRejectRing = 16;
  std::array<std::int64_t, kRejectRing> rejected_seq_{};
  int rejected_count_ = 0;
  bool implausible_ = false;  // too many rejections: judged by Step()
  /// Whether temperature `t_c` of pulse `seq` is possible for tissue given
  /// the last accepted one; updates the reference when it is.
  bool Plausible(double t_c, std::int64_t seq) noexcept;
};

}  // namespace retherm::engine
