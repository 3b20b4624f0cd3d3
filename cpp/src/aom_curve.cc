#include "retherm/engine/aom_curve.h"

#include <algorithm>
#include <cmath>

#include "validation.h"

namespace retherm::engine {

void AomCurve::Validate() const {
  internal::RequireRange("aom.power_full_drive_mw", power_full_drive_mw, 0.0, 1e4, true);
}

double AomCurve::PowerMw(double drive_level) const noexcept {
  if (!std::isfinite(drive_level)) return 0.0;
  const double v = std::clamp(drive_level, 0.0, 1.0);
  const double s = std::sin(M_PI / 2.0 * v);
  return power_full_drive_mw * s * s;
}

double AomCurve::DriveLevel(double power_mw) const noexcept {
  if (!std::isfinite(power_mw)) return 0.0;
  const double r = std::clamp(power_mw / power_full_drive_mw, 0.0, 1.0);
  return std::clamp(2.0 / M_PI * std::asin(std::sqrt(r)), 0.0, 1.0);
}

}  // namespace retherm::engine
