#include "retherm/plant/site_plant.h"

#include <limits>

namespace retherm::plant {

SitePlant::SitePlant(const ThermalSiteParams& site, const LaserParams& laser, const OaProbeParams& probe,
                     const SiteDeviation& deviation)
    : site_(site, laser.watchdog_ms, deviation, std::numeric_limits<double>::quiet_NaN()),
      laser_(laser),
      probe_(probe) {
  laser_.Validate();
}

void SitePlant::Command(double drive_level, std::int64_t now_us, std::int64_t valid_for_us) noexcept {
  site_.Apply(laser_.aom.PowerMw(drive_level), now_us * 1e-6, valid_for_us * 1e-6);
}

OaReading SitePlant::Pulse(std::int64_t now_us) {
  site_.AdvanceTo(now_us * 1e-6);
  return probe_.Fire(site_.temperature_c());
}

}  // namespace retherm::plant
