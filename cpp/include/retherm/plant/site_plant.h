#pragma once

#include <algorithm>
#include <cstdint>

#include "retherm/plant/laser.h"
#include "retherm/plant/oa_probe.h"
#include "retherm/plant/thermal_site.h"

namespace retherm::plant {

/// The simulated eye, laser and probe together: the treatment laser (its AOM
/// curve and watchdog) heats the thermal site, which the OA probe reads.
///
/// Time advances only through Command() and Pulse(); between those events
/// the site is integrated exactly, piecewise, with the laser power held at
/// the latest command, and switched off at the exact instant the watchdog
/// expires (last command + watchdog_ms). Calls must come in time order.
class SitePlant {
 public:
  SitePlant(const ThermalSiteParams& site, const LaserParams& laser, const OaProbeParams& probe);

  /// An AOM command with `drive_level` takes effect at `now_us`.
  void Command(double drive_level, std::int64_t now_us) noexcept;

  /// A probe pulse at `now_us`: advances the site to then and reads it.
  OaReading Pulse(std::int64_t now_us);

  double temperature_c() const { return site_.temperature_c(); }
  double power_mw() const { return power_mw_; }
  std::int64_t watchdog_trips() const { return watchdog_trips_; }
  /// The instant the watchdog last switched the laser off, us (-1: never).
  std::int64_t last_watchdog_trip_us() const { return last_trip_us_; }
  bool laser_on() const { return power_mw_ > 0.0; }
  /// The highest temperature since the last call (or construction), exact:
  /// the site moves monotonically between events, so the largest value is at
  /// one of them. Starts again from the present temperature.
  /// The highest temperature so far, exact (as TakePeakC(), never reset).
  double max_temperature_c() const { return std::max(max_c_, peak_c_); }
  double TakePeakC() noexcept {
    const double p = peak_c_;
    max_c_ = std::max(max_c_, p);
    peak_c_ = site_.temperature_c();
    return p;
  }

 private:
  void AdvanceTo(std::int64_t now_us) noexcept;

  ThermalSite site_;
  LaserParams laser_;
  OaProbe probe_;
  double power_mw_ = 0.0;
  std::int64_t t_us_ = -1;  // time the site is at
  std::int64_t last_command_us_ = -1;
  std::int64_t watchdog_trips_ = 0;
  std::int64_t last_trip_us_ = -1;
  double peak_c_, max_c_;
};

}  // namespace retherm::plant
