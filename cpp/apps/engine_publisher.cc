#include "engine_publisher.h"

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
                 static_cast<long long>(r.request.shot_id), r.fault == engine::Fault::kNone ? "DONE" : "FAULT",
                 r.metrics.t_rise_ms, r.metrics.overshoot_pct, r.metrics.t_ratio_pct, r.metrics.peak_power_mw,
                 r.reason[0] ? ": " : "", r.reason.data());
  } else {
    std::fprintf(log, "retherm-engine: shot %lld rejected: %s\n", static_cast<long long>(o.shot_id), o.reason);
  }
  std::fflush(log);
}

}  // namespace

int DrainOutbox(Outbox* outbox, lcm::LCM* lcm, std::FILE* log) {
  int published = 0;
  while (const Outgoing* o = outbox->Front()) {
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

void RunPublisher(Outbox* outbox, lcm::LCM* lcm, const std::atomic<bool>* stop) {
  MakeTimeShared();  // results and status are not time-critical
  while (true) {
    // Read the flag before draining: everything pushed before it was set is
    // then seen by this drain, so the last status is never left behind.
    const bool stopping = stop->load();
    const bool did = DrainOutbox(outbox, lcm, stdout) > 0;
    if (stopping && !did) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

}  // namespace retherm::apps
