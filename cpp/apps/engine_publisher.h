#pragma once

// The engine's publisher side: drains the outbox the control thread fills
// (engine_queues.h), encodes and publishes each item (status on
// RETHERM_ENGINE_STATUS, results and rejections on RETHERM_SHOT_RESULT), and
// prints one line per shot on stdout; sends the running shot's telemetry
// (telemetry.h) on RETHERM_ENGINE_TELEMETRY at its rate, and always before a
// shot's result, so that a listener has every row of a shot when its result
// arrives. Time-shared: encoding a shot's trace never delays a control period.

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <lcm/lcm-cpp.hpp>

#include "engine_queues.h"
#include "telemetry.h"

namespace retherm::apps {

/// The telemetry the publisher sends beside the outbox.
struct TelemetrySource {
  TelemetryTap* tap = nullptr;          ///< nullptr: no telemetry
  std::int64_t period_ns = 20'000'000;  ///< a round of batches this often (50 Hz)
  std::int64_t source_id = 0;           ///< the engine's, in every batch
};

/// Publishes every row queued in `telemetry` on `lcm`, in batches stamped
/// `now_us`; returns how many messages it published.
int PublishTelemetry(const TelemetrySource& telemetry, lcm::LCM* lcm, std::int64_t now_us);

/// Publishes every item in `outbox` on `lcm`, writing the shot lines to
/// `log` (nullptr: none), the queued telemetry first before each result or
/// rejection (`telemetry` nullptr or without a tap: none); returns how many
/// outbox items it published.
int DrainOutbox(Outbox* outbox, lcm::LCM* lcm, std::FILE* log, const TelemetrySource* telemetry = nullptr);

/// The publisher thread's loop: drains the outbox every millisecond and
/// sends the telemetry every telemetry.period_ns, until `stop` is set and
/// both are empty.
void RunPublisher(Outbox* outbox, lcm::LCM* lcm, const std::atomic<bool>* stop, const TelemetrySource& telemetry = {});

}  // namespace retherm::apps
