#pragma once

// The engine's publisher side: drains the outbox the control thread fills
// (engine_queues.h), encodes and publishes each item (status on
// RETHERM_ENGINE_STATUS, results and rejections on RETHERM_SHOT_RESULT), and
// prints one line per shot on stdout. Time-shared: encoding a shot's trace
// never delays a control period.

#include <atomic>
#include <cstdio>
#include <lcm/lcm-cpp.hpp>

#include "engine_queues.h"

namespace retherm::apps {

/// Publishes every item in `outbox` on `lcm`, writing the shot lines to
/// `log` (nullptr: none); returns how many items it published.
int DrainOutbox(Outbox* outbox, lcm::LCM* lcm, std::FILE* log);

/// The publisher thread's loop: drains every millisecond until `stop` is set
/// and the outbox is empty.
void RunPublisher(Outbox* outbox, lcm::LCM* lcm, const std::atomic<bool>* stop);

}  // namespace retherm::apps
