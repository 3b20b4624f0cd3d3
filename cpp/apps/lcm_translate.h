#pragma once

// Translation between the LCM messages (lcmtypes/retherm/*.lcm) and the
// types of the core and of the apps' queues, in one place for both
// processes. Pure functions: no transport, no clock, no thread. The enums'
// numeric agreement with the messages' constants is checked at compile time
// (protocol_checks.h).

#include <cstdint>
#include <optional>

#include "engine_queues.h"
#include "plant_queues.h"
#include "retherm/aom_command_t.hpp"
#include "retherm/dead_time_t.hpp"
#include "retherm/engine/engine.h"
#include "retherm/engine/probe_lock.h"
#include "retherm/engine_command_t.hpp"
#include "retherm/engine_status_t.hpp"
#include "retherm/interlock_t.hpp"
#include "retherm/loop_timing_t.hpp"
#include "retherm/oa_sample_t.hpp"
#include "retherm/shot_request_t.hpp"
#include "retherm/shot_result_t.hpp"

namespace retherm::apps {

using engine::ProbeLock;
using engine::ReceivedSample;
using engine::StepTrigger;

/// `now_ns` minus a sender's microsecond stamp, in ns; a stamp that cannot
/// be on this host's monotonic clock (it would overflow) gives INT64_MAX.
std::int64_t SinceUsStampNs(std::int64_t now_ns, std::int64_t stamp_us) noexcept;

/// An OA sample as the engine's receive thread got it at `receipt_ns`
/// (CLOCK_MONOTONIC); the sample's receipt_us is that instant in us.
ReceivedSample ToReceivedSample(const retherm::oa_sample_t& m, std::int64_t receipt_ns) noexcept;

/// A shot request as the core takes it (not yet validated).
engine::ShotRequest ToShotRequest(const retherm::shot_request_t& m) noexcept;

/// The operator command (kAbort or kReset); nothing for an unknown code.
std::optional<Command> ToCommand(const retherm::engine_command_t& m) noexcept;

/// The dead-time estimate as dead_time_t carries it (NaN figures when there
/// is no observation; planned_*: NaN, the caller sets them).
retherm::dead_time_t ToDeadTime(const engine::DeadTimeEstimate& e) noexcept;

/// The result of a finished shot: metrics, fault, controller, timing and
/// the 1 kHz trace ("trace truncated" is appended to the reason when it was).
retherm::shot_result_t ToShotResult(const engine::ShotRecord& r, const retherm::loop_timing_t& timing,
                                    std::int64_t utime);

/// The result that refuses a shot request: outcome REJECTED with `reason`,
/// NaN metrics, no trace.
retherm::shot_result_t ToRejection(std::int64_t shot_id, double aim_c, const char* reason, std::int64_t utime);

/// The message of an outbox item of kind kResult or kRejected.
retherm::shot_result_t ToShotResult(const Outgoing& o);

retherm::engine_status_t ToEngineStatus(const StatusSnapshot& s);

/// An interlock message as the core reads it.
engine::InterlockReading ToInterlockReading(const retherm::interlock_t& m) noexcept;

/// Fills the fields of an AOM command that change per step (not source_id);
/// `valid_for_us` is its lease (StepOutput::valid_for_us), sent as whole us
/// in [1, 1e6].
void SetAomCommand(std::int64_t seq, std::int64_t shot_id, double power_mw, double drive_level,
                   engine::EngineState state, std::int64_t utime, double valid_for_us,
                   retherm::aom_command_t* m) noexcept;

/// An AOM command as the plant's receive thread got it at `receipt_us`.
AomEvent ToAomEvent(const retherm::aom_command_t& m, std::int64_t receipt_us) noexcept;

}  // namespace retherm::apps
