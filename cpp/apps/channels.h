#pragma once

// LCM channel names of retherm (all start with RETHERM_).
namespace retherm::apps {
inline constexpr const char* kOaSampleChannel = "RETHERM_OA_SAMPLE";
inline constexpr const char* kAomCommandChannel = "RETHERM_AOM_COMMAND";
inline constexpr const char* kShotRequestChannel = "RETHERM_SHOT_REQUEST";
inline constexpr const char* kShotResultChannel = "RETHERM_SHOT_RESULT";
inline constexpr const char* kEngineStatusChannel = "RETHERM_ENGINE_STATUS";
inline constexpr const char* kEngineCommandChannel = "RETHERM_ENGINE_COMMAND";
inline constexpr const char* kEngineTelemetryChannel = "RETHERM_ENGINE_TELEMETRY";
inline constexpr const char* kLaserMonitorChannel = "RETHERM_LASER_MONITOR";
inline constexpr const char* kPlantTruthChannel = "RETHERM_PLANT_TRUTH";
inline constexpr const char* kInterlockChannel = "RETHERM_INTERLOCK";
}  // namespace retherm::apps
