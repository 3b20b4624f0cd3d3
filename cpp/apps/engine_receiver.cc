#include "engine_receiver.h"

#include <cstdio>
#include <string>

#include "channels.h"
#include "lcm_translate.h"
#include "retherm/engine/probe_lock.h"
#include "retherm/engine/shot.h"

namespace retherm::apps {

using engine::ProbeLock;
using engine::ReceivedSample;
using engine::StepTrigger;

void EngineReceiver::SubscribeAll(lcm::LCM& lcm) {
  using R = EngineReceiver;
  SubscribeRaw<R, &R::OnRaw<retherm::oa_sample_t, &R::OnOa>>(lcm, kOaSampleChannel, this);
  SubscribeRaw<R, &R::OnRaw<retherm::shot_request_t, &R::OnShot>>(lcm, kShotRequestChannel, this);
  SubscribeRaw<R, &R::OnRaw<retherm::engine_command_t, &R::OnCommand>>(lcm, kEngineCommandChannel, this);
  SubscribeRaw<R, &R::OnRaw<retherm::aom_command_t, &R::OnAom>>(lcm, kAomCommandChannel, this);
  SubscribeRaw<R, &R::OnRaw<retherm::engine_status_t, &R::OnStatus>>(lcm, kEngineStatusChannel, this);
  SubscribeRaw<R, &R::OnRaw<retherm::laser_monitor_t, &R::OnMonitor>>(lcm, kLaserMonitorChannel, this);
  SubscribeRaw<R, &R::OnRaw<retherm::interlock_t, &R::OnInterlock>>(lcm, kInterlockChannel, this);
}

void EngineReceiver::OnInterlockAt(const retherm::interlock_t* msg, std::int64_t receipt_ns) {
  if (interlocks == nullptr) return;
  if (!interlocks->Push(InterlockReport{ToInterlockReading(*msg), receipt_ns})) {
    interlock_overflow.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  interlock_messages.fetch_add(1, std::memory_order_relaxed);
  bell_->Ring();
}

void EngineReceiver::OnMonitor(const retherm::laser_monitor_t* msg) {
  if (msg->source_id != source_id || monitor == nullptr) return;  // another engine's command: not ours to time
  if (!monitor->Push(MonitorReport{msg->command_seq, msg->applied_utime})) {
    monitor_overflow.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  monitor_reports.fetch_add(1, std::memory_order_relaxed);
}

void EngineReceiver::OnOaAt(const retherm::oa_sample_t* msg, std::int64_t receipt_ns) {
  if (!ProbeLock::PlausibleSeq(msg->seq)) {  // not a probe's pulse counter: dropped, counted
    undecodable.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  const ReceivedSample r = ToReceivedSample(*msg, receipt_ns);
  const std::int64_t transit_ns = SinceUsStampNs(receipt_ns, msg->utime);  // same host, same CLOCK_MONOTONIC
  if (transit_ns > -1000000000 && transit_ns < 1000000000) transit.Add(transit_ns);
  if (!oa_->Push(r)) oa_overflow.fetch_add(1, std::memory_order_relaxed);
  // Wake the control thread when this pulse makes a step due, or at once
  // for an invalid one (the laser goes off without waiting for the step).
  if (ProbeLock::Rings(msg->seq, last_seq_, config_->calibration.average_window) || !oa::IsValid(r.sample)) {
    bell_->Ring();
  }
  last_seq_ = msg->seq;
}

void EngineReceiver::OnShot(const retherm::shot_request_t* msg) {
  Command c;
  c.kind = Command::kShot;
  c.request = ToShotRequest(*msg);
  std::string why = engine::ValidateShotRequest(c.request, *config_);
  if (why.empty() && !commands_->Push(c)) why = "engine command queue full";
  if (why.empty()) return;
  std::fprintf(stderr, "retherm-engine: shot %lld rejected: %s\n", static_cast<long long>(msg->shot_id), why.c_str());
  const retherm::shot_result_t m = ToRejection(msg->shot_id, msg->aim_c, why.c_str(), MonotonicUs());
  lcm_->publish(kShotResultChannel, &m);
}

void EngineReceiver::OnCommand(const retherm::engine_command_t* msg) {
  const std::optional<Command> c = ToCommand(*msg);
  if (!c) {
    std::fprintf(stderr, "retherm-engine: ignoring unknown engine command %d\n", msg->command);
    return;
  }
  if (!commands_->Push(*c)) std::fprintf(stderr, "retherm-engine: command queue full, command dropped\n");
}

void EngineReceiver::OnAom(const retherm::aom_command_t* msg) {
  if (msg->source_id != source_id) {
    foreign_source.store(msg->source_id);
    ++foreign_commands;
  }
}

void EngineReceiver::OnStatus(const retherm::engine_status_t* msg) {
  if (msg->source_id != source_id) {
    foreign_source.store(msg->source_id);
    ++foreign_status;
  }
}

}  // namespace retherm::apps
