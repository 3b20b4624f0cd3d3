#include "retherm/plant/site_plant.h"

#include <algorithm>

namespace retherm::plant {

SitePlant::SitePlant(const ThermalSiteParams& site, const LaserParams& laser, const OaProbeParams& probe)
    : site_(site), laser_(laser), probe_(probe), peak_c_(site_.temperature_c()), max_c_(peak_c_) {
  laser_.Validate();
}

void SitePlant::AdvanceTo(std::int64_t now_us) noexcept {
  if (t_us_ < 0) {
    t_us_ = now_us;
    return;
  }
  if (now_us <= t_us_) return;
  if (power_mw_ > 0.0 && last_command_us_ >= 0) {
    const std::int64_t expiry_us = last_command_us_ + static_cast<std::int64_t>(laser_.watchdog_ms * 1e3);
    if (expiry_us < now_us) {  // the watchdog switches the laser off on the way
      if (expiry_us > t_us_) site_.Advance(power_mw_, (expiry_us - t_us_) * 1e-6);
      peak_c_ = std::max(peak_c_, site_.temperature_c());
      t_us_ = std::max(t_us_, expiry_us);
      power_mw_ = 0.0;
      ++watchdog_trips_;
      last_trip_us_ = expiry_us;
    }
  }
  site_.Advance(power_mw_, (now_us - t_us_) * 1e-6);
  t_us_ = now_us;
  peak_c_ = std::max(peak_c_, site_.temperature_c());
}

void SitePlant::Command(double drive_level, std::int64_t now_us) noexcept {
  AdvanceTo(now_us);
  power_mw_ = laser_.aom.PowerMw(drive_level);
  last_command_us_ = now_us;
}

OaReading SitePlant::Pulse(std::int64_t now_us) {
  AdvanceTo(now_us);
  return probe_.Fire(site_.temperature_c());
}

}  // namespace retherm::plant
