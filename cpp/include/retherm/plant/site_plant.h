#pragma once

#include <cmath>
#include <cstdint>

#include "retherm/plant/heated_site.h"
#include "retherm/plant/laser.h"
#include "retherm/plant/oa_probe.h"
#include "retherm/plant/thermal_site.h"

namespace retherm::plant {

/// The simulated eye, laser and probe together, as retherm-plant runs them:
/// the treatment laser (its AOM curve and watchdog) heats the site
/// (HeatedSite, the simulation's too), which the OA probe reads.
///
/// Time advances only through Command() and Pulse(), in us on the caller's
/// clock; between those events the site is integrated exactly, piecewise,
/// with the laser power held at the latest command, and switched off at the
/// exact instant the watchdog expires (last command + watchdog_ms). Calls
/// must come in time order.
class SitePlant {
 public:
  SitePlant(const ThermalSiteParams& site, const LaserParams& laser, const OaProbeParams& probe,
            const SiteDeviation& deviation = {});

  /// An AOM command with `drive_level` takes effect at `now_us`, for at most
  /// `valid_for_us` (its lease; 0: none, the watchdog only).
  void Command(double drive_level, std::int64_t now_us, std::int64_t valid_for_us = 0) noexcept;

  /// A probe pulse at `now_us`: advances the site to then and reads it.
  OaReading Pulse(std::int64_t now_us);

  /// The gain's drift (SiteDeviation::kappa_drift_rel) starts at `now_us`.
  void StartDrift(std::int64_t now_us) noexcept { site_.StartDrift(now_us * 1e-6); }

  double temperature_c() const { return site_.temperature_c(); }
  /// The power the laser applies now, as commanded (before the deviation's scale), mW.
  double power_mw() const { return site_.power_mw(); }
  std::int64_t watchdog_trips() const { return site_.watchdog_trips(); }
  /// The instant the watchdog last switched the laser off, us (-1: never).
  std::int64_t last_watchdog_trip_us() const {
    const double t = site_.last_watchdog_trip_s();
    return t == t ? std::llround(t * 1e6) : -1;
  }
  bool laser_on() const { return site_.power_mw() > 0.0; }
  /// Commands whose lease expired with the laser on.
  std::int64_t lease_expiries() const { return site_.lease_expiries(); }
  /// The instant the last lease expired with the laser on, us (-1: never).
  std::int64_t last_lease_expiry_us() const {
    const double t = site_.last_lease_expiry_s();
    return t == t ? std::llround(t * 1e6) : -1;
  }
  /// When the laser had applied the command whose lease expired last, us (-1: none).
  std::int64_t last_expired_command_us() const {
    const double t = site_.last_expired_command_s();
    return t == t ? std::llround(t * 1e6) : -1;
  }
  /// The highest temperature since the last call (or construction), exact;
  /// starts again from the present temperature.
  double TakePeakC() noexcept { return site_.TakePeakC(); }
  /// The highest temperature so far, exact (as TakePeakC(), never reset).
  double max_temperature_c() const { return site_.max_temperature_c(); }

 private:
  HeatedSite site_;
  LaserParams laser_;
  OaProbe probe_;
};

}  // namespace retherm::plant
