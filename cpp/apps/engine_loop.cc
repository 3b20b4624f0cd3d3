#include "engine_loop.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "channels.h"
#include "lcm_translate.h"

namespace retherm::apps {

ControlLoop::ControlLoop(engine::Engine* eng, EngineReceiver* rx, OaQueue* oa, CommandQueue* commands, Outbox* outbox,
                         Doorbell* bell, lcm::LCM* tx, const ControlLoopOptions& options, TelemetryTap* telemetry)
    : eng_(eng),
      rx_(rx),
      oa_(oa),
      commands_(commands),
      outbox_(outbox),
      bell_(bell),
      tx_(tx),
      telemetry_(telemetry),
      options_(options),
      status_every_(std::max<std::int64_t>(1, std::llround(1.0 / (options.status_hz * eng->config().ts_s)))),
      oa_timeout_ns_(std::llround(eng->config().supervisor.oa_timeout_ms * 1e6)),
      window_(eng->config().calibration.average_window),
      lock_(window_, std::llround(eng->config().ts_s * 1e9), options.slack_ns, options.start_ns, options.follow_probe),
      last_state_(eng->state()),
      aom_channel_(kAomCommandChannel) {
  cmd_.source_id = options.source_id;
}

void ControlLoop::Run(std::atomic<bool>* stop) {
  while (!stop->load()) {
    const StepTrigger trigger = WaitForStep(*stop);
    if (trigger == StepTrigger::kNone) break;
    const std::int64_t woke_ns = RunStep(trigger);
    if (options_.stop_ns && woke_ns >= options_.stop_ns) stop->store(true);
  }
}

// Sleeps until a step is due: the last pulse of the next millisecond's group
// has arrived (the receive thread rings), or the backstop deadline. The OA
// timeout is watched meanwhile: the thread also wakes at the instant it
// passes, and a silent probe turns the laser off then, not at the next step.
StepTrigger ControlLoop::WaitForStep(const std::atomic<bool>& stop) {
  while (true) {
    const std::uint32_t rung = bell_->Peek();
    DrainInterlocks();
    DrainSamples();
    const std::int64_t now_ns = MonotonicNs();
    DrainMonitor(now_ns / 1000);
    const StepTrigger trigger = lock_.Due(now_ns);
    if (trigger != StepTrigger::kNone) return trigger;
    if (stop.load()) return StepTrigger::kNone;
    std::int64_t wake_ns = lock_.deadline_ns();
    const engine::EngineState st = eng_->state();
    if (st == engine::EngineState::kCalibrating || st == engine::EngineState::kControlling) {
      const std::int64_t timeout_at_ns = std::max(last_arrival_ns_, shot_started_ns_) + oa_timeout_ns_ + 1000;
      if (now_ns >= timeout_at_ns) {
        if (eng_->CheckOaTimeout(now_ns / 1000, last_arrival_ns_ / 1000)) {
          PublishOffNow();  // the laser off now; the next step reports the shot's end
          PushStatus(now_ns / 1000);
          continue;
        }
      } else {
        wake_ns = std::min(wake_ns, timeout_at_ns);
      }
      // A stale interlock turns the laser off the moment it goes stale, not at the next step.
      const std::int64_t stale_at_us = eng_->interlock_stale_at_us();
      if (stale_at_us >= 0 && eng_->state() != engine::EngineState::kFault) {
        const std::int64_t stale_ns = stale_at_us * 1000 + 1000;
        if (now_ns >= stale_ns) {
          if (eng_->CheckInterlockTimeout(now_ns / 1000)) {
            PublishOffNow();
            PushStatus(now_ns / 1000);
            continue;
          }
        } else {
          wake_ns = std::min(wake_ns, stale_ns);
        }
      }
    }
    bell_->WaitUntil(rung, wake_ns);
  }
}

// The samples received so far into the lock; an invalid one turns the laser
// off at once (the next step reports the shot's end).
void ControlLoop::DrainSamples() {
  ReceivedSample r;
  bool off_now = false;
  while (oa_->Pop(&r)) {
    off_now = eng_->CheckSampleNow(r.sample) || off_now;
    lock_.Add(r);
    last_arrival_ns_ = std::max(last_arrival_ns_, r.receipt_ns);
  }
  if (off_now) {
    PublishOffNow();
    PushStatus(MonotonicNs() / 1000);
  }
}

void ControlLoop::DrainInterlocks() {
  if (interlocks_ == nullptr) return;
  InterlockReport r;
  bool off_now = false;
  while (interlocks_->Pop(&r)) off_now = eng_->PushInterlock(r.reading, r.receipt_ns / 1000) || off_now;
  if (off_now) {
    PublishOffNow();
    PushStatus(MonotonicNs() / 1000);
  }
}

void ControlLoop::DrainMonitor(std::int64_t now_us) {
  if (monitor_ == nullptr) return;
  MonitorReport r;
  while (monitor_->Pop(&r)) {
    const LedgerEntry& e = ledger_[static_cast<std::size_t>(r.seq) % kLedger];
    if (r.seq < 0 || e.seq != r.seq) continue;  // too old, or not a command of ours
    const std::int64_t actuation_us = r.applied_us - e.published_us;
    if (actuation_us > -1000000 && actuation_us < 1000000) actuation_.Add(actuation_us * 1000);
    if (e.reference_us < 0) continue;  // a step not on a sample: no step instant to time from
    const std::int64_t d_us = r.applied_us - e.reference_us;
    if (d_us <= -1000000 || d_us >= 1000000) continue;  // not this host's clock
    eng_->ObserveDeadTime(static_cast<double>(d_us), now_us, e.step_index);
  }
}

// One control step; returns when it woke, ns.
std::int64_t ControlLoop::RunStep(StepTrigger trigger) {
  const std::int64_t woke_ns = MonotonicNs();
  const std::int64_t deadline_ns = lock_.deadline_ns();
  const int n = lock_.Take(trigger, woke_ns, taken_.data());
  CountWakeUp(trigger, woke_ns, deadline_ns);
  const std::int64_t now_us = woke_ns / 1000;

  if (result_pending_) PushResult(now_us);
  // Operator commands act in this step; a shot starts after it, so that its
  // calibration begins with the next millisecond's group of pulses.
  engine::ShotRequest request;
  const bool start_shot = TakeCommands(now_us, &request);
  for (int i = 0; i < n; ++i) eng_->PushOaSample(taken_[static_cast<std::size_t>(i)].sample);
  const std::int64_t foreign = rx_->foreign_commands.load(std::memory_order_relaxed);
  if (foreign != foreign_seen_) {  // another engine drives the laser: stop our shot
    foreign_seen_ = foreign;
    eng_->ReportForeignCommand();
  }

  DrainInterlocks();                              // the latest word of the interlocks before the step
  const std::int64_t control_ns = MonotonicNs();  // the control instant
  DrainMonitor(control_ns / 1000);                // the previous command's report, if it came
  const engine::StepOutput out = eng_->Step(control_ns / 1000);
  cmd_.shot_id = eng_->state() == engine::EngineState::kIdle ? 0 : eng_->record().request.shot_id;
  const std::int64_t publish_ns = MonotonicNs();
  const std::int64_t seq = PublishAom(out.power_mw, out.drive_level, out.state, publish_ns / 1000, out.valid_for_us);
  LedgerEntry& entry = ledger_[static_cast<std::size_t>(seq) % kLedger];
  entry.seq = seq;
  entry.step_index = out.step_index;
  entry.reference_us = lock_.has_trigger_sample() ? lock_.trigger_sample().probe_us : -1;
  entry.published_us = publish_ns / 1000;
  RecordTiming(trigger, n, out.state == engine::EngineState::kControlling, control_ns, publish_ns);

  // The step's trace rows before the result: the publisher sends a shot's
  // telemetry before its result.
  if (telemetry_) telemetry_->Follow(eng_->record(), eng_->state());
  if (out.shot_ended) PushResult(now_us);
  if (start_shot) StartShot(request, woke_ns, now_us);
  if (eng_->state() != last_state_ || cycle_ % status_every_ == 0) PushStatus(now_us);
  last_state_ = eng_->state();
  ++cycle_;
  return woke_ns;
}

// Wake-up latency (from the arrival that made the step due, or from the
// deadline) and host stalls (a wake-up over 0.5 ms late, or periods without
// a step), kept for the exit report.
void ControlLoop::CountWakeUp(StepTrigger trigger, std::int64_t woke_ns, std::int64_t deadline_ns) {
  std::int64_t wake_ns = -1;
  if (lock_.has_trigger_sample()) {
    wake_ns = woke_ns - lock_.trigger_sample().receipt_ns;
  } else if (trigger == StepTrigger::kClock) {
    wake_ns = woke_ns - deadline_ns;
  }
  if (wake_ns >= 0) stats_.Add(wake_ns);
  const std::int64_t missed_now = lock_.missed_periods();
  if ((wake_ns > 500000 || missed_now != missed_before_) && stall_count_ < stalls_.size()) {
    stalls_[stall_count_] = {woke_ns / 1000, std::max<std::int64_t>(wake_ns, 0) / 1000, missed_now - missed_before_};
    ++stall_count_;
  }
  missed_before_ = missed_now;
}

// Applies abort and reset now; returns whether a shot was requested (the
// first of a period wins, later ones are refused as busy).
bool ControlLoop::TakeCommands(std::int64_t now_us, engine::ShotRequest* request) {
  Command c;
  bool start_shot = false;
  while (commands_->Pop(&c)) {
    if (c.kind == Command::kShot) {
      if (start_shot) {
        RejectBusy(c.request, now_us);
      } else {
        start_shot = true;
        *request = c.request;
      }
    } else if (c.kind == Command::kAbort) {
      eng_->Abort();
    } else {
      (void)eng_->Reset();
    }
  }
  return start_shot;
}

// The age of the samples the engine averaged (the newest `window` of this
// step) at the control instant, and the latency from the pulse that
// completed the group to the command.
void ControlLoop::RecordTiming(StepTrigger trigger, int n, bool in_shot, std::int64_t control_ns,
                               std::int64_t publish_ns) {
  run_timing_.CountStep(trigger);
  if (in_shot) shot_timing_.CountStep(trigger);
  for (int i = std::max(0, n - window_); i < n; ++i) {
    const std::int64_t age_ns = SinceUsStampNs(control_ns, taken_[static_cast<std::size_t>(i)].probe_us);
    if (age_ns <= -1000000000 || age_ns >= 1000000000) continue;  // not the engine's clock
    run_timing_.AddSampleAge(age_ns);
    if (in_shot) shot_timing_.AddSampleAge(age_ns);
  }
  if (!lock_.has_trigger_sample()) return;
  const ReceivedSample& t = lock_.trigger_sample();
  const std::int64_t s2c_ns = SinceUsStampNs(publish_ns, t.probe_us);
  const std::int64_t a2c_ns = publish_ns - t.receipt_ns;
  if (s2c_ns > -1000000000 && s2c_ns < 1000000000) {
    run_timing_.AddSampleToCommand(s2c_ns);
    if (in_shot) shot_timing_.AddSampleToCommand(s2c_ns);
  }
  run_timing_.AddArrivalToCommand(a2c_ns);
  if (in_shot) shot_timing_.AddArrivalToCommand(a2c_ns);
}

void ControlLoop::StartShot(const engine::ShotRequest& request, std::int64_t woke_ns, std::int64_t now_us) {
  if (result_pending_) {  // the previous result never left: it is lost with the new shot
    ++results_dropped_;
    result_pending_ = false;
  }
  if (eng_->StartShot(request, now_us)) {
    if (telemetry_) telemetry_->Begin(eng_->record().request.shot_id);
    shot_timing_.Reset();
    shot_started_ns_ = woke_ns;
  } else if (eng_->start_refusal()[0] != '\0') {
    Reject(request, now_us, eng_->start_refusal());  // the interlocks or the dead-time policy refused it
  } else {
    RejectBusy(request, now_us);
  }
}

std::int64_t ControlLoop::PublishAom(double power_mw, double drive_level, engine::EngineState state, std::int64_t utime,
                                     double valid_for_us) {
  const std::int64_t seq = aom_seq_++;
  if (!(valid_for_us > 0.0)) valid_for_us = eng_->config().limits.command_lease_max_ms * 1e3;  // an off command
  SetAomCommand(seq, cmd_.shot_id, power_mw, drive_level, state, utime, valid_for_us, &cmd_);
  const int len = cmd_.encode(buf_.data(), 0, static_cast<int>(buf_.size()));
  if (len > 0) tx_->publish(aom_channel_, buf_.data(), static_cast<unsigned int>(len));
  return seq;
}

void ControlLoop::PublishOffNow() {
  const std::int64_t now_us = MonotonicUs();
  const std::int64_t seq = PublishAom(0.0, 0.0, eng_->state(), now_us);
  ledger_[static_cast<std::size_t>(seq) % kLedger] = LedgerEntry{seq, -1, -1, now_us};  // not a step's
}

void ControlLoop::PushResult(std::int64_t now_us) {
  Outgoing* o = outbox_->BeginPush();
  if (!o) {
    result_pending_ = true;  // retried next period
    return;
  }
  o->kind = Outgoing::kResult;
  o->record = eng_->record();  // reuses the slot's reserved trace capacity
  o->utime = now_us;
  o->timing = shot_timing_.Summary();
  outbox_->CommitPush();
  result_pending_ = false;
}

void ControlLoop::PushStatus(std::int64_t now_us) {
  if (outbox_->FreeSlots() <= kOutboxSlotsKeptFromStatus) return;
  Outgoing* o = outbox_->BeginPush();
  if (!o) return;
  o->kind = Outgoing::kStatus;
  StatusSnapshot& s = o->status;
  s.utime = now_us;
  s.state = eng_->state();
  s.shot_id = eng_->record().request.shot_id;
  s.fault = eng_->fault();
  CopyReason(s.fault_reason, sizeof s.fault_reason, eng_->fault_reason());
  s.cycles = stats_.count();
  s.p50_us = stats_.QuantileUs(0.5);
  s.p99_us = stats_.QuantileUs(0.99);
  s.max_us = stats_.max_us();
  s.overruns = lock_.missed_periods();
  s.oa_samples = eng_->oa_samples_received();
  s.oa_lost = eng_->oa_samples_lost();
  s.oa_duplicates = eng_->oa_duplicates();
  s.oa_rejected = eng_->oa_samples_rejected();
  s.foreign_commands = rx_->foreign_commands.load(std::memory_order_relaxed);
  s.undecodable = rx_->undecodable.load(std::memory_order_relaxed);
  s.source_id = options_.source_id;
  s.realtime = options_.realtime;
  s.timing = run_timing_.Summary();
  s.dead_time = eng_->dead_time();
  s.interlock = eng_->interlock(now_us);
  s.dose = eng_->record().dose;
  outbox_->CommitPush();
}

void ControlLoop::RejectBusy(const engine::ShotRequest& request, std::int64_t now_us) {
  char why[256];
  std::snprintf(why, sizeof why, "engine busy or faulted (state %s%s%s); send RESET first",
                engine::ToString(eng_->state()), eng_->fault_reason()[0] ? ": " : "", eng_->fault_reason());
  Reject(request, now_us, why);
}

void ControlLoop::Reject(const engine::ShotRequest& request, std::int64_t now_us, const char* why) {
  Outgoing* o = outbox_->BeginPush();
  if (!o) {
    ++results_dropped_;
    return;
  }
  o->kind = Outgoing::kRejected;
  o->shot_id = request.shot_id;
  o->aim_c = request.aim_c;
  o->utime = now_us;
  CopyReason(o->reason, sizeof o->reason, why);
  outbox_->CommitPush();
}

void ControlLoop::Finish() {
  // Leave the laser off: a last zero command, then the hardware watchdog.
  PublishAom(0.0, 0.0, engine::EngineState::kIdle, MonotonicUs());
  // A shot still running ends as a fault with its result; then a last status.
  if (eng_->state() == engine::EngineState::kCalibrating || eng_->state() == engine::EngineState::kControlling) {
    eng_->Abort("engine stopped during the shot");
    const bool ended = eng_->Step(MonotonicUs()).shot_ended;
    if (telemetry_) telemetry_->Follow(eng_->record(), eng_->state());
    if (ended) PushResult(MonotonicUs());
  }
  for (int i = 0; i < 100 && result_pending_; ++i) {  // up to 100 ms for the outbox to drain
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    PushResult(MonotonicUs());
  }
  if (result_pending_) ++results_dropped_;
  PushStatus(MonotonicUs());
}

void ControlLoop::Report(const char* tick) const {
  if (results_dropped_ > 0) {
    std::fprintf(stderr, "retherm-engine: %lld shot results or rejections could not be published (outbox full)\n",
                 static_cast<long long>(results_dropped_));
  }
  const retherm::loop_timing_t tm = run_timing_.Summary();
  std::printf(
      "retherm-engine: tick %s: %lld steps on the last OA pulse of their millisecond, %lld on a lost pulse, "
      "%lld on the backstop clock; sample age at the control instant mean %.1f us, p50 %.0f us, p99 %.0f us, "
      "max %.0f us; OA publication -> AOM publication p50 %.0f us, p99 %.0f us, max %.0f us; "
      "OA arrival -> AOM publication p50 %.0f us, p99 %.0f us, max %.0f us\n",
      tick, static_cast<long long>(tm.steps_on_sample), static_cast<long long>(tm.steps_on_lost_pulse),
      static_cast<long long>(tm.steps_on_clock), tm.sample_age_mean_us, tm.sample_age_p50_us, tm.sample_age_p99_us,
      tm.sample_age_max_us, tm.sample_to_command_p50_us, tm.sample_to_command_p99_us, tm.sample_to_command_max_us,
      tm.arrival_to_command_p50_us, tm.arrival_to_command_p99_us, tm.arrival_to_command_max_us);
  const engine::DeadTimeEstimate dt = eng_->dead_time();
  std::printf(
      "retherm-engine: dead time (probe stamp of a step's last sample -> laser applied its command, from %lld "
      "laser-monitor reports): last %d mean %.0f us, p50 %.0f us, p99 %.0f us, max %.0f us; command publication -> "
      "applied p50 %.0f us, p99 %.0f us\n",
      static_cast<long long>(dt.total), dt.observations, dt.mean_us, dt.p50_us, dt.p99_us, dt.max_us,
      actuation_.QuantileUs(0.5), actuation_.QuantileUs(0.99));
  for (std::size_t i = 0; i < stall_count_; ++i) {
    std::printf("retherm-engine: stall at %lld us (CLOCK_MONOTONIC): wake-up %lld us late, %lld periods missed\n",
                static_cast<long long>(stalls_[i][0]), static_cast<long long>(stalls_[i][1]),
                static_cast<long long>(stalls_[i][2]));
  }
  std::printf(
      "retherm-engine: stopped after %lld cycles; wake-up latency p50 %.0f us, p99 %.0f us, p99.9 %.0f us, "
      "max %.0f us, %lld missed periods; OA samples %lld (lost %lld, queue overflow %lld); "
      "OA one-way LCM latency p50 %.0f us, p99 %.0f us, max %.0f us\n",
      static_cast<long long>(stats_.count()), stats_.QuantileUs(0.5), stats_.QuantileUs(0.99), stats_.QuantileUs(0.999),
      stats_.max_us(), static_cast<long long>(lock_.missed_periods()),
      static_cast<long long>(eng_->oa_samples_received()), static_cast<long long>(eng_->oa_samples_lost()),
      static_cast<long long>(rx_->oa_overflow.load()), rx_->transit.QuantileUs(0.5), rx_->transit.QuantileUs(0.99),
      rx_->transit.max_us());
}

}  // namespace retherm::apps
