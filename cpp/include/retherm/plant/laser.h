#pragma once

#include "retherm/engine/aom_curve.h"

namespace retherm::plant {

/// The treatment laser behind its AOM, as the hardware behaves: it converts
/// the commanded drive level to power through its own AOM curve (which may
/// differ from the engine's), holds the last command, and has its own
/// watchdog: with no command for longer than `watchdog_ms` the laser goes
/// off until the next command. Simulated by SitePlant.
struct LaserParams {
  engine::AomCurve aom;
  double watchdog_ms = 5.0;
  void Validate() const;
};

}  // namespace retherm::plant
