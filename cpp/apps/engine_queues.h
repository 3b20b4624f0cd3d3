#pragma once

// What the engine's threads hand each other, and the queues they use:
//
//   receive thread -> control thread: OA samples (OaQueue) and operator
//     commands (CommandQueue);
//   control thread -> publisher thread: shot results, rejections and status
//     snapshots (Outbox), built in place in preallocated slots so that the
//     control thread neither allocates nor encodes a message.
//
// All are the one SPSC queue (spsc_queue.h).

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "retherm/engine/engine.h"
#include "retherm/engine/probe_lock.h"
#include "retherm/loop_timing_t.hpp"
#include "spsc_queue.h"

namespace retherm::apps {

using engine::ProbeLock;
using engine::ReceivedSample;
using engine::StepTrigger;

/// An operator's request, decoded by the receive thread.
struct Command {
  enum Kind : int { kShot, kAbort, kReset } kind = kShot;
  engine::ShotRequest request;  ///< kShot only, validated against the config
};

/// A laser-monitor report of one of our commands, decoded by the receive thread.
struct MonitorReport {
  std::int64_t seq = 0;         ///< the command's counter (aom_command_t seq)
  std::int64_t applied_us = 0;  ///< when the laser applied it, us on CLOCK_MONOTONIC
};

/// The engine's status at one step, as engine_status_t carries it.
struct StatusSnapshot {
  std::int64_t utime = 0;
  engine::EngineState state = engine::EngineState::kIdle;
  std::int64_t shot_id = 0;
  engine::Fault fault = engine::Fault::kNone;
  char fault_reason[256] = {0};
  std::int64_t cycles = 0;
  double p50_us = 0, p99_us = 0, max_us = 0;
  std::int64_t overruns = 0;
  std::int64_t oa_samples = 0, oa_lost = 0, oa_duplicates = 0, oa_rejected = 0;
  std::int64_t foreign_commands = 0;
  std::int64_t undecodable = 0;
  std::int64_t source_id = 0;
  bool realtime = false;
  retherm::loop_timing_t timing{};
  engine::DeadTimeEstimate dead_time{};
  engine::InterlockView interlock{};
  double dose = 0.0;  ///< Omega of the current or last shot
};

/// An interlock message with its receipt time, decoded by the receive thread.
struct InterlockReport {
  engine::InterlockReading reading;
  std::int64_t receipt_ns = 0;
};

/// One item of the outbox: a status, a shot's result or a rejected request.
struct Outgoing {
  enum Kind : int { kStatus, kResult, kRejected } kind = kStatus;
  engine::ShotRecord record;        ///< kResult (its trace keeps the capacity reserved at start)
  std::int64_t shot_id = 0;         ///< kRejected
  double aim_c = 0.0;               ///< kRejected
  char reason[256] = {0};           ///< kRejected
  std::int64_t utime = 0;           ///< kResult, kRejected
  StatusSnapshot status;            ///< kStatus
  retherm::loop_timing_t timing{};  ///< kResult: of the shot
};

using OaQueue = SpscQueue<ReceivedSample, 512>;
using CommandQueue = SpscQueue<Command, 16>;
using MonitorQueue = SpscQueue<MonitorReport, 256>;
using InterlockQueue = SpscQueue<InterlockReport, 64>;
using Outbox = SpscQueue<Outgoing, 8>;

/// Status snapshots leave this many outbox slots free, for results and rejections.
inline constexpr std::size_t kOutboxSlotsKeptFromStatus = 2;

/// Copies the C string `src` into `dst` of `n` bytes, truncated and always terminated.
inline void CopyReason(char* dst, std::size_t n, const char* src) noexcept {
  const std::size_t len = strnlen(src, n - 1);
  std::memcpy(dst, src, len);
  dst[len] = '\0';
}

}  // namespace retherm::apps
