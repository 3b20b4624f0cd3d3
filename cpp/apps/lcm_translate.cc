#include "lcm_translate.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace retherm::apps {

std::int64_t SinceUsStampNs(std::int64_t now_ns, std::int64_t stamp_us) noexcept {
  constexpr std::int64_t kLimitUs = std::numeric_limits<std::int64_t>::max() / 2000;
  if (stamp_us <= -kLimitUs || stamp_us >= kLimitUs) return std::numeric_limits<std::int64_t>::max();
  return now_ns - stamp_us * 1000;
}

ReceivedSample ToReceivedSample(const retherm::oa_sample_t& m, std::int64_t receipt_ns) noexcept {
  ReceivedSample r;
  r.receipt_ns = receipt_ns;
  r.probe_us = m.utime;
  r.sample.seq = m.seq;
  r.sample.amplitude = m.amplitude;
  r.sample.pulse_energy_uj = m.pulse_energy_uj;
  r.sample.receipt_us = receipt_ns / 1000;
  return r;
}

engine::ShotRequest ToShotRequest(const retherm::shot_request_t& m) noexcept {
  engine::ShotRequest r;
  r.shot_id = m.shot_id;
  r.aim_c = m.aim_c;
  r.duration_ms = m.duration_ms;
  r.max_irradiation_ms = m.max_irradiation_ms;
  r.start_temperature_c = m.start_temperature_c;
  r.dose_target = m.dose_target;
  return r;
}

std::optional<Command> ToCommand(const retherm::engine_command_t& m) noexcept {
  Command c;
  if (m.command == retherm::engine_command_t::COMMAND_ABORT) {
    c.kind = Command::kAbort;
  } else if (m.command == retherm::engine_command_t::COMMAND_RESET) {
    c.kind = Command::kReset;
  } else {
    return std::nullopt;
  }
  return c;
}

retherm::dead_time_t ToDeadTime(const engine::DeadTimeEstimate& e) noexcept {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  retherm::dead_time_t m{};
  m.observations = e.observations;
  m.total = e.total;
  m.late = e.late;
  const bool any = e.observations > 0;
  m.mean_us = any ? e.mean_us : nan;
  m.p50_us = any ? e.p50_us : nan;
  m.p99_us = any ? e.p99_us : nan;
  m.min_us = any ? e.min_us : nan;
  m.max_us = any ? e.max_us : nan;
  m.planned_us = m.planned_lo_us = m.planned_hi_us = nan;
  return m;
}

retherm::shot_result_t ToShotResult(const engine::ShotRecord& r, const retherm::loop_timing_t& timing,
                                    std::int64_t utime) {
  retherm::shot_result_t m{};
  m.utime = utime;
  m.shot_id = r.request.shot_id;
  m.outcome = r.fault != engine::Fault::kNone ? retherm::shot_result_t::OUTCOME_FAULT
              : r.stopped                     ? retherm::shot_result_t::OUTCOME_STOPPED
                                              : retherm::shot_result_t::OUTCOME_DONE;
  m.aim_c = r.request.aim_c;
  m.t_rise_ms = r.metrics.t_rise_ms;
  m.overshoot_pct = r.metrics.overshoot_pct;
  m.t_ratio_pct = r.metrics.t_ratio_pct;
  m.peak_temperature_c = r.metrics.peak_temperature_c;
  m.peak_power_mw = r.metrics.peak_power_mw;
  m.energy_mj = r.metrics.energy_mj;
  m.fault = static_cast<int16_t>(r.fault);
  m.reason = r.reason.data();
  m.dose = r.dose;
  m.dose_target = r.request.dose_target;
  m.dose_reached = r.dose_reached;
  m.t_dose_ms = r.t_dose_ms;
  m.dose_rel_sd = r.dose_rel_sd;
  m.controller_used = static_cast<int8_t>(r.controller_used);
  m.controller_reason = r.controller_reason.data();
  m.fallback_ms = r.fallback_ms;
  m.estimated_tau_ms = r.estimated_tau_ms;
  m.estimated_kappa_c_per_mw = r.estimated_kappa_c_per_mw;
  m.timing = timing;
  m.dead_time = ToDeadTime(r.dead_time_at_end);
  m.dead_time.planned_us = r.planned_dead_time_us;
  m.dead_time.planned_lo_us = r.planned_dead_time_lo_us;
  m.dead_time.planned_hi_us = r.planned_dead_time_hi_us;
  if (r.trace_truncated) m.reason += std::string(m.reason.empty() ? "" : "; ") + "trace truncated";
  m.n = static_cast<int32_t>(r.trace.size());
  m.t_ms.reserve(r.trace.size());
  m.temperature_c.reserve(r.trace.size());
  m.reference_c.reserve(r.trace.size());
  m.power_mw.reserve(r.trace.size());
  m.state.reserve(r.trace.size());
  m.omega.reserve(r.trace.size());
  for (const engine::TracePoint& p : r.trace) {
    m.t_ms.push_back(p.t_ms);
    m.temperature_c.push_back(p.temperature_c);
    m.reference_c.push_back(p.reference_c);
    m.power_mw.push_back(p.power_mw);
    m.state.push_back(static_cast<int8_t>(p.state));
    m.omega.push_back(p.dose);
  }
  return m;
}

retherm::shot_result_t ToRejection(std::int64_t shot_id, double aim_c, const char* reason, std::int64_t utime) {
  retherm::shot_result_t m{};
  const double nan = std::numeric_limits<double>::quiet_NaN();
  m.utime = utime;
  m.shot_id = shot_id;
  m.outcome = retherm::shot_result_t::OUTCOME_REJECTED;
  m.aim_c = aim_c;
  m.t_rise_ms = m.overshoot_pct = m.t_ratio_pct = m.peak_temperature_c = nan;
  m.peak_power_mw = m.energy_mj = 0.0;
  m.t_dose_ms = m.dose_rel_sd = nan;  // no dose given
  m.fault = 0;
  m.reason = reason;
  m.controller_used = 0;
  m.fallback_ms = m.estimated_tau_ms = m.estimated_kappa_c_per_mw = nan;
  m.dead_time = ToDeadTime(engine::DeadTimeEstimate{});
  m.n = 0;
  return m;
}

retherm::shot_result_t ToShotResult(const Outgoing& o) {
  if (o.kind == Outgoing::kRejected) return ToRejection(o.shot_id, o.aim_c, o.reason, o.utime);
  return ToShotResult(o.record, o.timing, o.utime);
}

retherm::engine_status_t ToEngineStatus(const StatusSnapshot& s) {
  retherm::engine_status_t m{};
  m.utime = s.utime;
  m.state = static_cast<int8_t>(s.state);
  m.shot_id = s.shot_id;
  m.fault = static_cast<int16_t>(s.fault);
  m.fault_reason = s.fault_reason;
  m.cycles = s.cycles;
  m.latency_p50_us = s.p50_us;
  m.latency_p99_us = s.p99_us;
  m.latency_max_us = s.max_us;
  m.overruns = s.overruns;
  m.oa_samples = s.oa_samples;
  m.oa_lost = s.oa_lost;
  m.oa_duplicates = s.oa_duplicates;
  m.oa_rejected = s.oa_rejected;
  m.foreign_commands = s.foreign_commands;
  m.undecodable = s.undecodable;
  m.source_id = s.source_id;
  m.realtime = s.realtime;
  m.timing = s.timing;
  m.dead_time = ToDeadTime(s.dead_time);
  const engine::InterlockView& v = s.interlock;
  m.interlock_required = v.required;
  m.readiness = static_cast<int8_t>(v.readiness);
  m.key_on = v.key_on;
  m.key_armed = v.armed;
  m.estop_released = v.estop_released;
  m.foot_switch = v.foot_switch;
  m.interlock_age_ms = v.received ? v.age_ms : -1.0;
  m.dose = s.dose;
  return m;
}

engine::InterlockReading ToInterlockReading(const retherm::interlock_t& m) noexcept {
  engine::InterlockReading r;
  r.utime_us = m.utime;
  r.seq = m.seq;
  r.key_on = m.key_on;
  r.estop_released = m.estop_released;
  r.foot_switch = m.foot_switch;
  return r;
}

void SetAomCommand(std::int64_t seq, std::int64_t shot_id, double power_mw, double drive_level,
                   engine::EngineState state, std::int64_t utime, double valid_for_us,
                   retherm::aom_command_t* m) noexcept {
  m->seq = seq;
  m->valid_for_us = static_cast<int32_t>(std::clamp(std::llround(valid_for_us), 1LL, 1000000LL));
  m->shot_id = shot_id;
  m->power_mw = power_mw;
  m->drive_level = drive_level;
  m->state = static_cast<int8_t>(state);
  m->utime = utime;
}

AomEvent ToAomEvent(const retherm::aom_command_t& m, std::int64_t receipt_us) noexcept {
  return AomEvent{receipt_us, m.drive_level, m.source_id, m.state, m.seq, m.utime, m.valid_for_us};
}

}  // namespace retherm::apps
