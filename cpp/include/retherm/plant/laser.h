#pragma once

#include <cstdint>

#include "retherm/engine/aom_curve.h"

namespace retherm::plant {

/// The treatment laser behind its AOM, as the hardware behaves: it converts
/// the commanded drive level to power through its own AOM curve, holds the
/// last command, and has its own watchdog: with no command for longer than
/// `watchdog_ms` the laser goes off (and stays off until a new command).
struct LaserParams {
  engine::AomCurve aom;
  double watchdog_ms = 5.0;
  void Validate() const;
};

class Laser {
 public:
  explicit Laser(const LaserParams& params);

  /// A command with drive level `drive_level` arrives at `now_us`.
  void Command(double drive_level, std::int64_t now_us) noexcept;

  /// The optical power at `now_us`, mW (0 if the watchdog has tripped).
  double PowerMw(std::int64_t now_us) noexcept;

  bool watchdog_tripped() const { return tripped_; }
  std::int64_t watchdog_trips() const { return trips_; }

 private:
  LaserParams params_;
  double power_mw_ = 0.0;
  std::int64_t last_us_ = -1;
  bool tripped_ = false;
  std::int64_t trips_ = 0;
};

}  // namespace retherm::plant
