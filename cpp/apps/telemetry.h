#pragma once

// The engine's live telemetry: the rows of the running shot's 1 kHz trace,
// handed from the control thread to the publisher thread as they are
// recorded, and published in batches (engine_telemetry_t) about 50 times a
// second, so that an operator's console draws the shot as it happens.
//
//   control thread:   TelemetryTap::Begin() when a shot starts, Follow()
//                     after every step: the trace rows recorded since the
//                     last call into the queue (a full queue drops the rows
//                     and counts them; the step never waits);
//   publisher thread: TelemetryTap::Take() the queued rows into a message,
//                     one batch of consecutive rows of one shot at a time.
//
// The rows are the ShotRecord's own (engine.h), value for value, so the
// telemetry of a shot equals its result's trace. Rows recorded while the
// shot calibrates carry a provisional time until the loop starts
// (Engine::SetTimeOrigin()), so they are queued once the engine left
// CALIBRATING. Begin() and Follow() neither allocate, lock, throw nor do I/O.

#include <atomic>
#include <cstddef>
#include <cstdint>

#include "retherm/engine/engine.h"
#include "retherm/engine_telemetry_t.hpp"
#include "spsc_queue.h"

namespace retherm::apps {

/// One row of a shot's trace on its way to the publisher.
struct TelemetryRow {
  std::int64_t shot_id = 0;
  std::int32_t index = 0;  ///< the row's index in the shot's trace
  engine::TracePoint point;
};

/// 2048 rows: two seconds of control steps, far beyond a publisher stalled by the host.
using TelemetryQueue = SpscQueue<TelemetryRow, 2048>;

class TelemetryTap {
 public:
  /// Rows per message at most (Take()).
  static constexpr std::int32_t kMaxBatchRows = 500;

  /// `queue` is not owned; one thread produces (Begin, Follow), one consumes (Take).
  explicit TelemetryTap(TelemetryQueue* queue) noexcept : queue_(queue) {}

  // Control thread.

  /// A shot with `shot_id` started: its trace is followed from row 0.
  void Begin(std::int64_t shot_id) noexcept;

  /// Queues the rows of `record`'s trace recorded since the last call, once
  /// the engine (now in `state`) has left CALIBRATING.
  void Follow(const engine::ShotRecord& record, engine::EngineState state) noexcept;

  /// Rows dropped because the queue was full, since construction (any thread).
  std::int64_t dropped() const noexcept { return dropped_.load(std::memory_order_relaxed); }

  // Publisher thread.

  /// Moves the oldest queued rows into `m` (shot_id, first_index, n and the
  /// row arrays; dropped as now), at most `max_rows` (capped at
  /// kMaxBatchRows), all of one shot and consecutive. Returns how many (0:
  /// nothing queued; `m` untouched). Allocates (the message's arrays).
  std::int32_t Take(retherm::engine_telemetry_t* m, std::int32_t max_rows = kMaxBatchRows);

 private:
  TelemetryQueue* queue_;
  std::int64_t shot_id_ = 0;
  bool following_ = false;
  std::size_t next_ = 0;  // the next row of the trace to queue
  std::atomic<std::int64_t> dropped_{0};
};

}  // namespace retherm::apps
