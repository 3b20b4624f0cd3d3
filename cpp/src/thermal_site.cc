#include "retherm/plant/thermal_site.h"

#include <cmath>

#include "validation.h"

namespace retherm::plant {

void ThermalSiteParams::Validate() const {
  internal::RequireRange("site.tau_ms", tau_ms, 0.1, 10000.0);
  internal::RequireRange("site.kappa_c_per_mw", kappa_c_per_mw, 0.0, 100.0, true);
  internal::RequireRange("site.start_temperature_c", start_temperature_c, -10.0, 60.0);
}

ThermalSite::ThermalSite(const ThermalSiteParams& params) : params_(params) { params_.Validate(); }

void ThermalSite::Advance(double power_mw, double dt_s) noexcept {
  if (!(dt_s > 0.0)) return;
  const double a = std::exp(-dt_s * 1e3 / params_.tau_ms);
  rise_c_ = a * rise_c_ + (1.0 - a) * params_.kappa_c_per_mw * power_mw;
}

}  // namespace retherm::plant
