#include "engine_publisher.h"

#include <algorithm>
#include <chrono>
#include <thread>

#include "channels.h"
#include "lcm_translate.h"
#include "realtime.h"

namespace retherm::apps {
namespace {

void PrintShotLine(const Outgoing& o, std::FILE* log) {
  if (o.kind == Outgoing::kResult) {
    const engine::ShotRecord& r = o.record;
    std::fprintf(log, "retherm-engine: shot %lld %s: rise %.2f ms, M %.2f %%, T_ratio %.2f %%, peak %.1f mW%s%s\n",
                 static_cast<long long>(r.request.shot_id),
                 r.fault != engine::Fault::kNone ? "FAULT"
                 : r.stopped                     ? "STOPPED"
                                                 : "DONE",
                 r.metrics.t_rise_ms, r.metrics.overshoot_pct, r.metrics.t_ratio_pct, r.metrics.peak_power_mw,
                 r.reason[0] ? ": " : "", r.reason.data());
  } else {
    std::fprintf(log, "retherm-engine: shot %lld rejected: %s\n", static_cast<long long>(o.shot_id), o.reason);
  }
  std::fflush(log);
}

}  // namespace

int PublishTelemetry(const TelemetrySource& telemetry, lcm::LCM* lcm, std::int64_t now_us) {
  if (telemetry.tap == nullptr) return 0;
  int published = 0;
  retherm::engine_telemetry_t m{};
  m.source_id = telemetry.source_id;
  while (telemetry.tap->Take(&m) > 0) {
    m.utime = now_us;
    lcm->publish(kEngineTelemetryChannel, &m);
    ++published;
  }
  return published;
}

int DrainOutbox(Outbox* outbox, lcm::LCM* lcm, std::FILE* log, const TelemetrySource* telemetry) {
  int published = 0;
  while (const Outgoing* o = outbox->Front()) {
    if (o->kind != Outgoing::kStatus && telemetry != nullptr) {
      // Every row of the shot was queued before its result (engine_loop.cc).
      PublishTelemetry(*telemetry, lcm, MonotonicUs());
    }
    if (o->kind == Outgoing::kStatus) {
      const retherm::engine_status_t m = ToEngineStatus(o->status);
      lcm->publish(kEngineStatusChannel, &m);
    } else {
      const retherm::shot_result_t m = ToShotResult(*o);
      lcm->publish(kShotResultChannel, &m);
      if (log != nullptr) PrintShotLine(*o, log);
    }
    outbox->PopFront();
    ++published;
  }
  return published;
}

void RunPublisher(Outbox* outbox, lcm::LCM* lcm, const std::atomic<bool>* stop, const TelemetrySource& telemetry) {
  MakeTimeShared();  // results, status and telemetry are not time-critical
  std::int64_t telemetry_due_ns = MonotonicNs();
  while (true) {
    // Read the flag before draining: everything pushed before it was set is
    // then seen by this drain, so the last status is never left behind.
    const bool stopping = stop->load();
    bool did = false;
    const std::int64_t now_ns = MonotonicNs();
    if (now_ns >= telemetry_due_ns || stopping) {
      did = PublishTelemetry(telemetry, lcm, now_ns / 1000) > 0;
      telemetry_due_ns = std::max(telemetry_due_ns + telemetry.period_ns, now_ns);
    }
    did = DrainOutbox(outbox, lcm, stdout, &telemetry) > 0 || did;
    if (stopping && !did) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

}  // namespace retherm::apps
