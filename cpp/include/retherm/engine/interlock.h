#pragma once

#include <cstddef>
#include <cstdint>

#include "retherm/engine/engine_config.h"

namespace retherm::engine {

/// One interlock message from the hardware bridge (interlock_t).
struct InterlockReading {
  std::int64_t utime_us = 0;  ///< the bridge's stamp, us
  std::int64_t seq = 0;       ///< its counter: a reading that does not go up is ignored
  bool key_on = false;
  bool estop_released = false;
  bool foot_switch = false;  ///< pressed
};

/// STANDBY / READY (engine_status_t READINESS_*).
enum class Readiness : std::int8_t {
  kStandby = 0,  ///< no fresh message, the key off or not yet armed, or the E-stop pressed
  kReady = 1,    ///< fresh, the key on for the arming delay, the E-stop released: the foot switch fires
};

const char* ToString(Readiness readiness);

/// What the engine knows of the interlocks at one instant.
struct InterlockView {
  bool required = false;
  bool received = false;  ///< a reading has arrived
  double age_ms = -1.0;   ///< of the latest reading at that instant, ms (-1: none)
  bool fresh = false;     ///< age_ms <= timeout_ms
  bool key_on = false;    ///< of the latest reading (false without one)
  bool armed = false;     ///< the key on, continuously and fresh, for arming_delay_ms
  bool estop_released = false;
  bool foot_switch = false;
  Readiness readiness = Readiness::kStandby;
  std::int64_t ignored = 0;  ///< readings whose seq did not go up
};

/// What the interlocks say about emission now.
enum class InterlockVerdict : std::int8_t {
  kEmit = 0,   ///< nothing stops it (or the interlock is not required)
  kStop = 1,   ///< the foot switch released or the key off: the shot ends, laser off, not latched
  kFault = 2,  ///< the E-stop pressed or no fresh reading: Fault::kInterlock, latched
};

/// The interlock state machine of the engine (InterlockConfig). Times are the
/// engine's receipt times (its clock), not the bridge's stamps. Update(),
/// View(), PermitsStart() and Judge() neither allocate, lock, throw nor do I/O.
///
/// Arming: the key counts as armed once readings have said "on" for
/// arming_delay_ms without a reading saying "off" and without a gap longer
/// than timeout_ms between readings (the engine did not know meanwhile).
class Interlock {
 public:
  explicit Interlock(const InterlockConfig& config) : config_(config) {}

  /// A reading received at `receipt_us`.
  void Update(const InterlockReading& reading, std::int64_t receipt_us) noexcept;

  InterlockView View(std::int64_t now_us) const noexcept;

  /// Whether a shot may start at `now_us`: true when not required; else
  /// fresh, armed, the E-stop released and the foot switch pressed, and
  /// otherwise false with `why` naming the interlock(s) (`size` bytes).
  bool PermitsStart(std::int64_t now_us, char* why, std::size_t size) const noexcept;

  /// During a shot: kEmit, or what stops it and why (the first in the order:
  /// no fresh reading, E-stop, key, foot switch).
  InterlockVerdict Judge(std::int64_t now_us, char* why, std::size_t size) const noexcept;

  /// When the latest reading goes stale, us (its receipt + timeout_ms); -1
  /// before any. The caller wakes then during a shot (Engine::CheckInterlockTimeout).
  std::int64_t stale_at_us() const noexcept;

  const InterlockConfig& config() const noexcept { return config_; }

 private:
  InterlockConfig config_;
  InterlockReading last_{};
  std::int64_t last_receipt_us_ = -1;
  std::int64_t key_on_since_us_ = 0;  // receipt of the reading that began the key's current "on" ...
  bool key_armed_from_ = false;       // ... if it is on
  std::int64_t ignored_ = 0;
  bool have_ = false;
};

}  // namespace retherm::engine
