#pragma once

// One source of truth for the protocol: the core's enums and the messages'
// constants must agree, and the build fails where they do not (the .lcm
// files are the wire's definition; engine_state.h and engine.h the core's).

#include "retherm/aom_command_t.hpp"
#include "retherm/engine/engine.h"
#include "retherm/engine/engine_state.h"
#include "retherm/engine_status_t.hpp"
#include "retherm/shot_result_t.hpp"

namespace retherm::apps::protocol {

template <typename Enum>
constexpr int V(Enum e) {
  return static_cast<int>(e);
}

using engine::ControllerUsed;
using engine::EngineState;
using engine::Fault;

static_assert(V(EngineState::kIdle) == aom_command_t::STATE_IDLE);
static_assert(V(EngineState::kCalibrating) == aom_command_t::STATE_CALIBRATING);
static_assert(V(EngineState::kControlling) == aom_command_t::STATE_CONTROLLING);
static_assert(V(EngineState::kDone) == aom_command_t::STATE_DONE);
static_assert(V(EngineState::kFault) == aom_command_t::STATE_FAULT);

static_assert(V(Fault::kNone) == engine_status_t::FAULT_NONE);
static_assert(V(Fault::kOaTimeout) == engine_status_t::FAULT_OA_TIMEOUT);
static_assert(V(Fault::kNonFinite) == engine_status_t::FAULT_NON_FINITE);
static_assert(V(Fault::kOverTemperature) == engine_status_t::FAULT_OVER_TEMPERATURE);
static_assert(V(Fault::kIrradiationTime) == engine_status_t::FAULT_IRRADIATION_TIME);
static_assert(V(Fault::kCalibration) == engine_status_t::FAULT_CALIBRATION);
static_assert(V(Fault::kDeadline) == engine_status_t::FAULT_DEADLINE);
static_assert(V(Fault::kAborted) == engine_status_t::FAULT_ABORTED);
static_assert(V(Fault::kOaSequence) == engine_status_t::FAULT_OA_SEQUENCE);
static_assert(V(Fault::kForeignCommand) == engine_status_t::FAULT_FOREIGN_COMMAND);
static_assert(V(Fault::kImplausibleSample) == engine_status_t::FAULT_IMPLAUSIBLE_SAMPLE);
static_assert(V(Fault::kInterlock) == engine_status_t::FAULT_INTERLOCK);
static_assert(V(engine::Readiness::kStandby) == engine_status_t::READINESS_STANDBY);
static_assert(V(engine::Readiness::kReady) == engine_status_t::READINESS_READY);

static_assert(V(ControllerUsed::kPid) == shot_result_t::CONTROLLER_PID);
static_assert(V(ControllerUsed::kModelBased) == shot_result_t::CONTROLLER_MODEL_BASED);
static_assert(V(ControllerUsed::kModelBasedThenPid) == shot_result_t::CONTROLLER_MODEL_BASED_THEN_PID);
static_assert(V(ControllerUsed::kPidDeadTime) == shot_result_t::CONTROLLER_PID_DEAD_TIME);

}  // namespace retherm::apps::protocol
