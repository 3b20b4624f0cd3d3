#include "retherm/engine/engine.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

namespace retherm::engine {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

EngineConfig ValidatedCopy(const EngineConfig& config) {
  EngineConfig c = config;
  c.Validate();
  return c;
}

// The model-based controller's config; a minimal valid one when the PID runs.
control::ModelBasedConfig ModelBasedFor(const EngineConfig& c) {
  if (c.controller_type == ControllerType::kModelBased) return c.model_based;
  control::ModelBasedConfig m;
  m.n_tau = 1;
  m.ts_s = c.ts_s;
  m.oa_per_step = c.calibration.average_window;
  m.power_max_mw = c.limits.power_max_mw;
  m.trim_time_ms = std::max(m.trim_time_ms, c.ts_s * 1e3);
  m.max_dead_time_us = 0.0;  // valid at any sample time
  m.dead_time_margin_us = 0.0;
  return m;
}

void CopyText(std::array<char, 160>* dst, const char* text) noexcept {
  std::snprintf(dst->data(), dst->size(), "%s", text);
}

}  // namespace

const char* ToString(ControllerUsed used) { return NameOf(kControllerUsedNames, used); }

Engine::Engine(const EngineConfig& config)
    : config_(ValidatedCopy(config)),
      pid_(config_.pid),
      model_based_(ModelBasedFor(config_)),
      prefilter_(config_.prefilter.num, config_.prefilter.den),
      calibration_(config_.calibration.grueneisen, config_.calibration.samples,
                   config_.calibration.max_relative_spread),
      averager_(config_.calibration.average_window),
      supervisor_(config_.supervisor, config_.limits),
      interlock_(config_.interlock) {
  // Calibration needs samples/3 periods at nominal rate; leave ample margin
  // for slow probes before the OA timeout, and the longest shot.
  const double ts_ms = config_.ts_s * 1e3;
  const size_t capacity = static_cast<size_t>(std::ceil(config_.limits.irradiation_max_ms / ts_ms)) +
                          static_cast<size_t>(std::max(config_.calibration.samples, config_.dose.calibration_samples)) +
                          64;
  record_.trace.reserve(capacity);
}

bool Engine::StartShot(const ShotRequest& request, std::int64_t now_us) noexcept {
  if (state_ != EngineState::kIdle && state_ != EngineState::kDone) return false;
  const ShotRequest r = ResolveShotRequest(request, config_);
  const double ts_ms = config_.ts_s * 1e3;
  const bool ok =
      r.shot_id > 0 && std::isfinite(r.aim_c) && std::isfinite(r.start_temperature_c) &&
      r.aim_c > r.start_temperature_c && r.aim_c < config_.limits.temperature_max_c && std::isfinite(r.duration_ms) &&
      r.duration_ms >= ts_ms && r.start_temperature_c >= CalibrationConfig::kStartTemperatureMinC &&
      r.start_temperature_c <= CalibrationConfig::kStartTemperatureMaxC && std::isfinite(r.max_irradiation_ms) &&
      r.duration_ms <= r.max_irradiation_ms && r.max_irradiation_ms <= config_.limits.irradiation_max_ms;
  refusal_[0] = '\0';
  if (!ok) return false;
  if (!interlock_.PermitsStart(now_us, refusal_.data(), refusal_.size())) return false;  // names the interlock
  DeadTimePlan plan;
  char dead_time_why[128] = "";  // fits refusal_ and controller_reason with the text around it
  const bool model_based = config_.controller_type == ControllerType::kModelBased;
  const bool plan_ok = !model_based || DeadTimeAllows(now_us, &plan, dead_time_why, sizeof dead_time_why);
  if (!plan_ok && config_.model_based.dead_time_policy == control::DeadTimePolicy::kReject) {
    std::snprintf(refusal_.data(), refusal_.size(), "%s: shot refused (model_based.dead_time_policy = \"reject\")",
                  dead_time_why);
    return false;
  }

  record_.request = r;
  record_.metrics = ShotMetrics{};
  record_.fault = Fault::kNone;
  record_.reason[0] = '\0';
  record_.trace.clear();  // keeps the reserved capacity
  record_.trace_truncated = false;
  record_.ended = false;
  record_.stopped = false;
  record_.dose = 0.0;
  record_.dose_reached = false;
  record_.t_dose_ms = kNaN;
  record_.dose_rel_sd = kNaN;
  record_.calibration_scale = 0.0;
  record_.calibration_spread = 0.0;
  model_based_active_ = model_based && plan_ok;
  record_.controller_used = model_based_active_ ? ControllerUsed::kModelBased
                            : model_based       ? ControllerUsed::kPidDeadTime
                                                : ControllerUsed::kPid;
  record_.fallback_ms = kNaN;
  if (model_based_active_) {
    CopyText(&record_.controller_reason, "model-based: every step explained by the candidate set");
  } else if (model_based) {
    char why[160];
    std::snprintf(why, sizeof why, "%s: the PID runs the shot", dead_time_why);
    CopyText(&record_.controller_reason, why);
  } else {
    CopyText(&record_.controller_reason, "pid: configured");
  }
  record_.estimated_tau_ms = kNaN;
  record_.estimated_kappa_c_per_mw = kNaN;
  record_.dead_time_at_start = dead_time_.Estimate();
  // Command k is applied at P_k + D_k (P_k: its samples' probe stamp, a period apart; D_k: the dead time), so
  // the next one comes at most a period + (max D - min D) after it: the window's spread, its late commands
  // included (a host that stalled gets longer leases, never a laser cut between healthy commands), plus
  // kLateUs for a command later than any in the window; without a measurement, 2 kLateUs.
  const DeadTimeEstimate& d0 = record_.dead_time_at_start;
  lease_floor_us_ =
      config_.ts_s * 1e6 + DeadTimeEstimate::kLateUs +
      (d0.observations >= kDeadTimeMinObservations ? std::max(d0.max_us - d0.min_us, 0.0) : DeadTimeEstimate::kLateUs);
  record_.dead_time_at_end = record_.dead_time_at_start;
  const int window = config_.calibration.average_window;
  record_.dose_lead_us = 0.5 * (window - 1) / window * config_.ts_s * 1e6 +
                         (d0.observations >= kDeadTimeMinObservations ? std::max(d0.p50_us, 0.0) : 0.0);
  record_.planned_dead_time_us = model_based_active_ ? plan.nominal_us : kNaN;
  record_.planned_dead_time_lo_us = model_based_active_ ? plan.lo_us : kNaN;
  record_.planned_dead_time_hi_us = model_based_active_ ? plan.hi_us : kNaN;
  if (model_based_active_) model_based_.SetDeadTime(plan.nominal_us, plan.lo_us, plan.hi_us);
  u_prev_mw_ = 0.0;
  u_prev2_mw_ = 0.0;
  last_lease_us_ = 0.0;
  controlled_step_ = -1;

  pid_.Reset();
  model_based_.Begin(r.aim_c - r.start_temperature_c);
  prefilter_.Reset();
  // A dose-guided shot may calibrate longer ([dose] calibration_samples): its dose's largest error term.
  const bool longer = r.dose_target > 0.0 && config_.dose.calibration_samples > 0;
  calibration_.Begin(r.start_temperature_c, longer ? config_.dose.calibration_samples : config_.calibration.samples);
  averager_.Reset();
  metrics_.Begin(r.aim_c, config_.ts_s);
  dose_.Begin(config_.dose, r.start_temperature_c, config_.ts_s,
              config_.calibration.grueneisen.offset / config_.calibration.grueneisen.slope_per_c);

  pending_count_ = 0;  // samples from before the request are not used
  reference_c_ = r.start_temperature_c;
  reference_seq_ = -1;
  rejected_count_ = 0;
  implausible_ = false;
  sequence_ok_ = true;
  last_seq_ = -1;  // a probe restarted between shots counts from anew
  checked_seq_ = -1;
  armed_us_ = now_us;
  previous_step_us_ = -1;
  steps_ = 0;
  loop_start_step_ = -1;
  time_origin_step_ = -1;
  k_ = 0;
  // Whole periods, rounded down: never more irradiation than requested. A dose-guided shot runs until its dose,
  // at most to the cap.
  steps_planned_ =
      static_cast<int>(std::floor((r.dose_target > 0.0 ? r.max_irradiation_ms : r.duration_ms) / ts_ms + 1e-9));
  irradiation_ms_ = 0.0;
  rise_c_ = r.aim_c - r.start_temperature_c;
  last_temperature_c_ = kNaN;
  ended_reported_ = false;
  state_ = EngineState::kCalibrating;
  return true;
}

void Engine::ObserveDeadTime(double dead_time_us, std::int64_t now_us, std::int64_t step_index) noexcept {
  dead_time_.Add(dead_time_us, now_us);
  if (step_index >= 0 && step_index == controlled_step_ && std::isfinite(dead_time_us)) {
    controlled_dead_time_us_ = dead_time_us;
  }
}

bool Engine::DeadTimeAllows(std::int64_t now_us, DeadTimePlan* plan, char* why, std::size_t why_size) const noexcept {
  const control::ModelBasedConfig& m = config_.model_based;
  const DeadTimeEstimate e = dead_time_.Estimate();
  *plan = PlanFor(e, m.dead_time_margin_us, kDeadTimeMinObservations, kDeadTimeMaxAgeUs, now_us);
  const bool measured =
      e.observations >= kDeadTimeMinObservations && e.last_us >= 0 && now_us - e.last_us <= kDeadTimeMaxAgeUs;
  if (!plan->valid && measured && e.p99_us + m.dead_time_margin_us > m.max_dead_time_us) {
    // Above the bound even without a host stall's late commands: that is the reason, whatever the stall.
    std::snprintf(why, why_size, "dead time %.0f us (p99 %.0f + margin %.0f) above model_based.max_dead_time_us %.0f",
                  e.p99_us + m.dead_time_margin_us, e.p99_us, m.dead_time_margin_us, m.max_dead_time_us);
    return false;
  }
  if (!plan->valid) {
    if (e.late > DeadTimeEstimate::kLateShareMax * e.observations) {
      std::snprintf(why, why_size, "dead time irregular: %d of the last %d commands over %.0f us late (host stalls)",
                    e.late, e.observations, DeadTimeEstimate::kLateUs);
    } else if (e.observations < kDeadTimeMinObservations) {
      std::snprintf(why, why_size, "dead time not measured (%d of %d laser-monitor reports)", e.observations,
                    kDeadTimeMinObservations);
    } else {
      std::snprintf(why, why_size, "dead time not measured (no laser-monitor report for %.0f ms)",
                    (now_us - e.last_us) * 1e-3);
    }
    return false;
  }
  if (plan->hi_us > m.max_dead_time_us) {
    std::snprintf(why, why_size, "dead time %.0f us (p99 %.0f + margin %.0f) above model_based.max_dead_time_us %.0f",
                  plan->hi_us, e.p99_us, m.dead_time_margin_us, m.max_dead_time_us);
    return false;
  }
  return true;
}

bool Engine::FollowDeadTime(std::int64_t now_us, char* why, std::size_t why_size) noexcept {
  // Mid-shot the admission bound (max_dead_time_us) no longer decides: handing a fast shot to the PID
  // would trade a plan that is a few us short for one that has no dead time at all (the PID overshoots
  // fast hot sites by tens of % of the rise). The plan follows a wider estimate up to the model's limit;
  // only a dead time beyond that, or no measurement any more, stops the controller. Late commands (a
  // host stall) are the stall's, not the plan's: they do not stop it either.
  const control::ModelBasedConfig& m = config_.model_based;
  const DeadTimeEstimate e = dead_time_.Estimate();
  const DeadTimePlan plan = PlanFor(e, m.dead_time_margin_us, kDeadTimeMinObservations, kDeadTimeMaxAgeUs, now_us);
  const double cap_us = control::ModelBasedController::kMaxDeadTimeRel * config_.ts_s * 1e6;
  if (e.last_us < 0 || now_us - e.last_us > kDeadTimeMaxAgeUs) {
    std::snprintf(why, why_size, "dead time no longer measured (no laser-monitor report for %.0f ms)",
                  (now_us - e.last_us) * 1e-3);
    return false;
  }
  if (plan.hi_us > cap_us) {
    std::snprintf(why, why_size, "dead time %.0f us (p99 %.0f + margin %.0f) beyond the model's %.0f us", plan.hi_us,
                  e.p99_us, m.dead_time_margin_us, cap_us);
    return false;
  }
  // Wider than planned (by more than a histogram bin): plan with the union from now on.
  const double lo = record_.planned_dead_time_lo_us, hi = record_.planned_dead_time_hi_us;
  if (plan.hi_us > hi + DeadTimeEstimator::kBinUs || plan.lo_us < lo - DeadTimeEstimator::kBinUs) {
    record_.planned_dead_time_lo_us = std::min(lo, plan.lo_us);
    record_.planned_dead_time_hi_us = std::max(hi, plan.hi_us);
    model_based_.SetDeadTime(record_.planned_dead_time_us, record_.planned_dead_time_lo_us,
                             record_.planned_dead_time_hi_us);
  }
  return true;
}

void Engine::FallBackToPid(const char* why, double error_c) noexcept {
  model_based_active_ = false;
  record_.controller_used = ControllerUsed::kModelBasedThenPid;
  record_.fallback_ms = k_ * config_.ts_s * 1e3;
  char text[160];
  std::snprintf(text, sizeof text, "fallback to the PID at %.0f ms: %s", k_ * config_.ts_s * 1e3, why);
  CopyText(&record_.controller_reason, text);
  pid_.Preset(u_prev_mw_, error_c);
}

void Engine::PushOaSample(const oa::OaSample& sample) noexcept {
  ++oa_received_;
  if (last_seq_ >= 0 && sample.seq == last_seq_) {  // the same pulse again: dropped, counted
    ++oa_duplicates_;
    return;
  }
  if (last_seq_ >= 0 && sample.seq > last_seq_ + 1) oa_lost_ += sample.seq - last_seq_ - 1;
  if (last_seq_ >= 0 && sample.seq <= last_seq_ && sequence_ok_) {  // judged by Step() if a shot is active
    sequence_ok_ = false;
    sequence_from_ = last_seq_;
    sequence_to_ = sample.seq;
  }
  last_seq_ = sample.seq;
  last_sample_us_ = sample.receipt_us;
  if (pending_count_ == kPendingCapacity) {  // drop the oldest
    pending_head_ = (pending_head_ + 1) % kPendingCapacity;
    --pending_count_;
    ++oa_dropped_;
  }
  pending_[(pending_head_ + pending_count_) % kPendingCapacity] = sample;
  ++pending_count_;
}

void Engine::ConvertPending(double* max_c, bool* finite) noexcept {
  for (int i = 0; i < pending_count_; ++i) {
    const oa::OaSample& s = pending_[(pending_head_ + i) % kPendingCapacity];
    const double t = calibration_.TemperatureC(s);
    // A negative pressure amplitude or a pulse energy <= 0 is an invalid
    // sample, as a non-finite one is. An amplitude of 0 (the probe saw no
    // signal) is a value, impossible for heated tissue: the plausibility check
    // rejects it.
    if (!std::isfinite(t) || !oa::IsValid(s)) {
      *finite = false;
      continue;
    }
    if (!Plausible(t, s.seq)) continue;  // rejected before the controller sees it
    *max_c = std::max(*max_c, t);
    averager_.Add(t);
  }
}

bool Engine::Plausible(double t_c, std::int64_t seq) noexcept {
  const SupervisorConfig& sc = config_.supervisor;
  const double start_c = record_.request.start_temperature_c;
  const double pulse_ms = config_.ts_s * 1e3 / config_.calibration.average_window;
  const double dt_ms = reference_seq_ >= 0 && seq > reference_seq_
                           ? static_cast<double>(std::min<std::int64_t>(seq - reference_seq_, 1000000)) * pulse_ms
                           : pulse_ms;
  const bool ok = std::fabs(t_c - reference_c_) <= sc.max_rate_c_per_ms * dt_ms + sc.plausibility_margin_c &&
                  t_c >= start_c - sc.plausibility_margin_c;
  if (ok) {
    reference_c_ = t_c;
    reference_seq_ = seq;
    return true;
  }
  ++oa_rejected_;
  rejected_seq_[static_cast<size_t>(rejected_count_ % kRejectRing)] = seq;
  ++rejected_count_;
  // implausible_fault_count rejections whose pulses span at most 10 ms.
  const int n = std::min(sc.implausible_fault_count, kRejectRing);
  if (rejected_count_ >= n) {
    const std::int64_t oldest = rejected_seq_[static_cast<size_t>((rejected_count_ - n) % kRejectRing)];
    if (static_cast<double>(seq - oldest) * pulse_ms <= 10.0) implausible_ = true;
  }
  return false;
}

bool Engine::CheckSampleNow(const oa::OaSample& s) noexcept {
  if (state_ != EngineState::kCalibrating && state_ != EngineState::kControlling) return false;
  // The pulse counter went back (the same pulse again is a duplicate, dropped
  // by the step): the step's rule, judged on arrival.
  const std::int64_t newest = std::max(last_seq_, checked_seq_);
  if (newest >= 0 && s.seq < newest) {
    char reason[160];
    FormatSequenceReason(reason, sizeof reason, newest, s.seq);
    LatchFault(Fault::kOaSequence, reason);
    return true;
  }
  checked_seq_ = std::max(checked_seq_, s.seq);
  if (oa::IsValid(s)) return false;
  char reason[160];
  std::snprintf(reason, sizeof reason,
                "invalid OA sample or value (non-finite, or pulse energy <= 0): seq %lld, amplitude %g, pulse "
                "energy %g uJ",
                static_cast<long long>(s.seq), s.amplitude, s.pulse_energy_uj);
  LatchFault(Fault::kNonFinite, reason);
  return true;
}

bool Engine::InterlockEnds(std::int64_t now_us) noexcept {
  if (state_ != EngineState::kCalibrating && state_ != EngineState::kControlling) return false;
  char why[160];
  const InterlockVerdict v = interlock_.Judge(now_us, why, sizeof why);
  if (v == InterlockVerdict::kEmit) return false;
  if (v == InterlockVerdict::kFault) {
    LatchFault(Fault::kInterlock, why);
  } else {
    record_.stopped = true;
    std::snprintf(record_.reason.data(), record_.reason.size(), "%s", why);
    EndShot();
  }
  return true;
}

bool Engine::PushInterlock(const InterlockReading& reading, std::int64_t receipt_us) noexcept {
  interlock_.Update(reading, receipt_us);
  return InterlockEnds(receipt_us);
}

bool Engine::CheckInterlockTimeout(std::int64_t now_us) noexcept {
  if (!config_.interlock.required) return false;
  return InterlockEnds(now_us);
}

bool Engine::CheckOaTimeout(std::int64_t now_us, std::int64_t last_arrival_us) noexcept {
  if (state_ != EngineState::kCalibrating && state_ != EngineState::kControlling) return false;
  const std::int64_t since = now_us - std::max({last_sample_us_, last_arrival_us, armed_us_});
  const std::int64_t limit_us = static_cast<std::int64_t>(config_.supervisor.oa_timeout_ms * 1e3);
  if (since <= limit_us) return false;
  char reason[96];
  std::snprintf(reason, sizeof reason, "no OA sample for %.3f ms (limit %.3f ms)", since * 1e-3,
                config_.supervisor.oa_timeout_ms);
  LatchFault(Fault::kOaTimeout, reason);
  return true;
}

StepOutput Engine::EndingStep(double temperature_c, int samples, std::int64_t now_us) noexcept {
  StepOutput out = Off(temperature_c);
  out.shot_ended = true;
  out.samples = samples;
  Record(out);
  ++steps_;
  previous_step_us_ = now_us;
  return out;
}

StepOutput Engine::Off(double temperature_c) const noexcept {
  StepOutput out;
  out.power_mw = 0.0;
  out.drive_level = 0.0;
  out.state = state_;
  out.temperature_c = temperature_c;
  out.reference_c = kNaN;
  return out;
}

void Engine::LatchFault(Fault fault, const char* reason) noexcept {
  record_.fault = fault;
  std::strncpy(record_.reason.data(), reason, record_.reason.size() - 1);
  record_.reason[record_.reason.size() - 1] = '\0';
  state_ = EngineState::kFault;
  EndShot();
}

void Engine::SetTimeOrigin(int step) noexcept {
  // Rows recorded before the origin was known carry their step index.
  time_origin_step_ = step;
  const double ts_ms = config_.ts_s * 1e3;
  for (size_t i = 0; i < record_.trace.size(); ++i) {
    record_.trace[i].t_ms = static_cast<float>((static_cast<int>(i) - step) * ts_ms);
  }
}

void Engine::EndShot() noexcept {
  record_.metrics = metrics_.Finish();
  if (record_.calibration_scale > 0.0) {  // the calibration completed: its standard error, through the dose
    record_.dose_rel_sd = record_.calibration_spread / std::sqrt(static_cast<double>(calibration_.samples_required())) *
                          dose_.CalibrationSensitivity();
  }
  record_.dead_time_at_end = dead_time_.Estimate();
  if (time_origin_step_ < 0) SetTimeOrigin(steps_);  // ended before the loop started
  record_.ended = true;
  if (state_ != EngineState::kFault) state_ = EngineState::kDone;
}

void Engine::Record(const StepOutput& out) noexcept {
  if (record_.trace.size() == record_.trace.capacity()) {
    record_.trace_truncated = true;
    return;
  }
  TracePoint p;
  p.t_ms = time_origin_step_ >= 0 ? static_cast<float>((steps_ - time_origin_step_) * config_.ts_s * 1e3)
                                  : static_cast<float>(steps_);  // fixed up by SetTimeOrigin()
  p.temperature_c = static_cast<float>(out.temperature_c);
  p.reference_c = static_cast<float>(out.reference_c);
  p.power_mw = static_cast<float>(out.power_mw);
  p.state = out.state;
  p.dose = static_cast<float>(record_.dose);
  record_.trace.push_back(p);
}

void Engine::ReportForeignCommand() noexcept {
  if (state_ == EngineState::kCalibrating || state_ == EngineState::kControlling) {
    LatchFault(Fault::kForeignCommand, "another engine publishes AOM commands on this transport");
  }
}

void Engine::Abort(const char* reason) noexcept {
  if (state_ == EngineState::kCalibrating || state_ == EngineState::kControlling) {
    LatchFault(Fault::kAborted, reason != nullptr ? reason : "aborted");
  }
}

bool Engine::Reset() noexcept {
  if (state_ == EngineState::kCalibrating || state_ == EngineState::kControlling) return false;
  state_ = EngineState::kIdle;
  return true;
}

StepOutput Engine::Step(std::int64_t now_us) noexcept {
  StepOutput out = StepImpl(now_us);
  out.step_index = step_index_++;
  if (!(out.valid_for_us > 0.0)) out.valid_for_us = config_.limits.command_lease_max_ms * 1e3;  // no power
  // Report each shot's end exactly once, also one that Abort() ended between steps.
  out.shot_ended = record_.ended && !ended_reported_;
  if (out.shot_ended) ended_reported_ = true;
  return out;
}

double Engine::CommandLeaseUs(double power_mw, double temperature_c, double slope_c_per_ms,
                              double power_increase_mw) const noexcept {
  const double max_us = config_.limits.command_lease_max_ms * 1e3;
  if (!(power_mw > 0.0)) return max_us;
  const double per_mw = config_.supervisor.max_rate_c_per_ms / config_.limits.power_max_mw;
  const double slope =
      std::isfinite(slope_c_per_ms) ? std::max(slope_c_per_ms, 0.0) : config_.supervisor.max_rate_c_per_ms;
  const double c_per_ms = slope + kLeaseSlopeMarginCPerMs + per_mw * std::max(power_increase_mw, 0.0);
  const double limit_c =
      std::min(config_.limits.temperature_max_c, record_.request.aim_c + config_.limits.lease_margin_c);
  const double to_limit_ms =
      std::isfinite(temperature_c) ? (limit_c - temperature_c) / c_per_ms - 0.5 * config_.ts_s * 1e3 : 0.0;
  return std::clamp(to_limit_ms * 1e3, std::min(lease_floor_us_, max_us), max_us);
}

StepOutput Engine::StepImpl(std::int64_t now_us) noexcept {
  if (state_ != EngineState::kCalibrating && state_ != EngineState::kControlling) {
    pending_count_ = 0;
    previous_step_us_ = now_us;
    sequence_ok_ = true;  // a probe restarted between shots is fine
    return Off(kNaN);
  }
  SupervisorInput in = SupervisedNow(now_us);
  const int samples = pending_count_;
  if (InterlockEnds(now_us)) {  // a stale interlock the caller did not check between steps
    pending_count_ = 0;
    return EndingStep(kNaN, samples, now_us);
  }
  if (state_ == EngineState::kCalibrating) {
    StepOutput out;
    if (!CalibrationStep(&in, samples, now_us, &out)) return out;  // still calibrating, or it failed
  }
  return ControlStep(&in, samples, now_us);
}

SupervisorInput Engine::SupervisedNow(std::int64_t now_us) const noexcept {
  SupervisorInput in;
  in.sequence_ok = sequence_ok_;
  in.sequence_from = sequence_from_;
  in.sequence_to = sequence_to_;
  in.now_us = now_us;
  in.last_sample_us = last_sample_us_;
  in.armed_us = armed_us_;
  in.previous_step_us = previous_step_us_;
  in.previous_lease_us =
      state_ == EngineState::kControlling && config_.supervisor.expired_lease_is_fault ? last_lease_us_ : 0.0;
  in.irradiation_cap_ms = record_.request.max_irradiation_ms;
  in.irradiation_ms = irradiation_ms_;
  in.max_sample_temperature_c = -std::numeric_limits<double>::infinity();
  return in;
}

bool Engine::CalibrationStep(SupervisorInput* in, int samples, std::int64_t now_us, StepOutput* out) noexcept {
  for (int i = 0; i < pending_count_ && !calibration_.complete(); ++i) {
    const oa::CalibrationStatus st = calibration_.Add(pending_[(pending_head_ + i) % kPendingCapacity]);
    if (st == oa::CalibrationStatus::kInvalidSample) {
      in->values_finite = false;
      break;
    }
    if (st == oa::CalibrationStatus::kTooScattered || st == oa::CalibrationStatus::kNonPositive) {
      char reason[160];
      if (st == oa::CalibrationStatus::kTooScattered) {
        std::snprintf(reason, sizeof reason, "OA calibration failed: %s (relative spread %.3f, limit %.3f)",
                      oa::ToString(st), calibration_.relative_spread(), config_.calibration.max_relative_spread);
      } else {
        std::snprintf(reason, sizeof reason, "OA calibration failed: %s", oa::ToString(st));
      }
      pending_count_ = 0;
      LatchFault(Fault::kCalibration, reason);
      *out = Off(kNaN);
      out->shot_ended = true;
      out->samples = samples;
      Record(*out);
      previous_step_us_ = now_us;
      return false;
    }
  }
  if (in->values_finite && calibration_.complete()) {
    record_.calibration_scale = calibration_.scale();
    record_.calibration_spread = calibration_.relative_spread();
    state_ = EngineState::kControlling;
    loop_start_step_ = steps_;
    SetTimeOrigin(steps_);
    k_ = 0;
    return true;  // the loop starts in this step, on the newest samples (read at T0)
  }
  const Fault f = supervisor_.Check(*in);
  *out = Off(kNaN);
  if (f != Fault::kNone) {
    pending_count_ = 0;
    LatchFault(f, supervisor_.reason());
    *out = Off(kNaN);
    out->shot_ended = true;
  }
  out->samples = samples;
  pending_count_ = 0;
  Record(*out);
  ++steps_;
  previous_step_us_ = now_us;
  return false;
}

StepOutput Engine::ControlStep(SupervisorInput* in, int samples, std::int64_t now_us) noexcept {
  const double ts_ms = config_.ts_s * 1e3;
  double max_c = -std::numeric_limits<double>::infinity();
  bool finite = in->values_finite;
  ConvertPending(&max_c, &finite);
  pending_count_ = 0;
  const oa::OaAverager::Measurement m = averager_.Take();
  in->values_finite = finite && std::isfinite(m.temperature_c);
  in->max_sample_temperature_c = max_c;
  in->check_temperature = true;
  in->implausible = implausible_;
  in->implausible_count = config_.supervisor.implausible_fault_count;
  dose_.Add(m.temperature_c);  // this step's measurement, the faulting or the last one included
  record_.dose = dose_.omega();

  // The last step (planned time elapsed) is supervised like every other; it
  // irradiates no more, so it does not add to the irradiation time.
  const bool last = k_ >= steps_planned_;
  in->irradiation_ms = last ? irradiation_ms_ : irradiation_ms_ + ts_ms;
  const Fault f = supervisor_.Check(*in);
  if (f != Fault::kNone || last) {
    if (f != Fault::kNone) {
      // The faulting measurement counts (e.g. in the peak temperature).
      if (std::isfinite(m.temperature_c)) metrics_.Add(m.temperature_c, 0.0);
      LatchFault(f, supervisor_.reason());
    } else {
      EndShot();
    }
    return EndingStep(m.temperature_c, samples, now_us);
  }
  if (record_.request.dose_target > 0.0 && dose_.Reached(record_.request.dose_target, record_.dose_lead_us * 1e-6)) {
    record_.dose_reached = true;  // the laser off in this step: the dose is given
    record_.t_dose_ms = k_ * ts_ms;
    EndShot();
    return EndingStep(m.temperature_c, samples, now_us);
  }

  double shown_reference_c = kNaN;
  double u = ControlLaw(m.temperature_c, now_us, &shown_reference_c);
  if (!std::isfinite(u)) {  // a controller that produced NaN or inf cannot be trusted: laser off, latched
    LatchFault(Fault::kNonFinite, "controller output not finite");
    return EndingStep(m.temperature_c, samples, now_us);
  }
  u = std::clamp(u, 0.0, config_.limits.power_max_mw);  // the last word on the limit

  StepOutput out;
  out.power_mw = u;
  out.drive_level = config_.aom.DriveLevel(u);
  out.state = state_;
  out.temperature_c = m.temperature_c;
  out.reference_c = shown_reference_c;
  out.samples = samples;
  const double slope_c_per_ms = (m.temperature_c - last_temperature_c_) / ts_ms;  // NaN in the loop's first step
  out.valid_for_us = CommandLeaseUs(u, m.temperature_c, slope_c_per_ms, u - std::min(u_prev_mw_, u_prev2_mw_));
  last_lease_us_ = u > 0.0 ? out.valid_for_us : 0.0;
  u_prev2_mw_ = u_prev_mw_;
  u_prev_mw_ = u;
  metrics_.Add(m.temperature_c, u);
  irradiation_ms_ += ts_ms;
  last_temperature_c_ = m.temperature_c;
  ++k_;
  Record(out);
  ++steps_;
  previous_step_us_ = now_us;
  return out;
}

double Engine::ControlLaw(double temperature_c, std::int64_t now_us, double* shown_reference_c) noexcept {
  const double t0 = record_.request.start_temperature_c;
  const double reference_rise_c = prefilter_.Step(rise_c_);  // runs for the fallback too
  const double error_c = reference_rise_c - (temperature_c - t0);
  *shown_reference_c = t0 + reference_rise_c;
  if (!model_based_active_) return pid_.Step(error_c).u_mw;
  char why[140];
  if (!FollowDeadTime(now_us, why, sizeof why)) {
    FallBackToPid(why, error_c);  // bumpless: the PID continues from the previous command
    return pid_.Step(error_c).u_mw;
  }
  // The previous command's reported switch instant (NaN if its report has not come).
  const double previous_us = controlled_step_ == step_index_ - 1 ? controlled_dead_time_us_ : kNaN;
  const control::ModelBasedOutput mb = model_based_.Step(temperature_c - t0, previous_us);
  controlled_step_ = step_index_;  // this step's index (Step() numbers it after StepImpl())
  controlled_dead_time_us_ = kNaN;
  if (!mb.explained) {
    std::snprintf(why, sizeof why, "%s (J_min %.1f, offset %.2f degC)", control::ToString(model_based_.verdict()),
                  mb.cost_min, model_based_.offset_c());
    FallBackToPid(why, error_c);  // bumpless: the PID continues from the previous command
    return pid_.Step(error_c).u_mw;
  }
  *shown_reference_c = t0 + rise_c_;
  record_.estimated_tau_ms = mb.tau_ms;
  record_.estimated_kappa_c_per_mw = mb.kappa_c_per_mw;
  return mb.u_mw;
}

}  // namespace retherm::engine
