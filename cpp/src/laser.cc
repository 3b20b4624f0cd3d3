#include "retherm/plant/laser.h"

#include "validation.h"

namespace retherm::plant {

void LaserParams::Validate() const {
  aom.Validate();
  internal::RequireRange("laser.watchdog_ms", watchdog_ms, 0.5, 1000.0);
}

Laser::Laser(const LaserParams& params) : params_(params) { params_.Validate(); }

void Laser::Command(double drive_level, std::int64_t now_us) noexcept {
  power_mw_ = params_.aom.PowerMw(drive_level);
  last_us_ = now_us;
  tripped_ = false;
}

double Laser::PowerMw(std::int64_t now_us) noexcept {
  if (last_us_ < 0) return 0.0;
  if (now_us - last_us_ > static_cast<std::int64_t>(params_.watchdog_ms * 1e3)) {
    if (!tripped_) ++trips_;
    tripped_ = true;
    power_mw_ = 0.0;
  }
  return tripped_ ? 0.0 : power_mw_;
}

}  // namespace retherm::plant
