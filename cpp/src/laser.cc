#include "retherm/plant/laser.h"

#include "validation.h"

namespace retherm::plant {

void LaserParams::Validate() const {
  aom.Validate();
  internal::RequireRange("laser.watchdog_ms", watchdog_ms, 0.5, 1000.0);
}

}  // namespace retherm::plant
