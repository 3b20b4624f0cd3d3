#pragma once

// The irradiated site as both plants treat it: retherm-plant (SitePlant, over
// LCM) and the simulation (sim/shot_simulation.h). The laser's power is held
// from one event to the next and switched off at the exact instant its
// watchdog expires; between events the site is integrated exactly.
//
// Beyond the paper's first-order model (ThermalSite) a site may deviate as a
// real one does (SiteDeviation): a second, slow thermal mode, a delivered
// power off by a factor from the commanded one, a gain that drifts while the
// loop runs. One owner for that physics, so that a campaign in simulation and
// one over LCM treat the same sites.
//
// Pure: no clock, thread or transport; time in seconds on the caller's clock.
// Nothing here allocates or throws after construction.

#include <cstdint>
#include <string>

#include "retherm/plant/thermal_site.h"

namespace retherm::plant {

/// How a site deviates from the first-order model. All defaults: none.
struct SiteDeviation {
  /// A second, slow thermal mode: the site's rise is
  /// (1 - f) kappa/(tau s + 1) + f kappa/(r tau s + 1) times P, f this
  /// fraction of the gain and r = slow_mode_tau_factor (0: first order).
  double slow_mode_fraction = 0.0;
  double slow_mode_tau_factor = 10.0;
  /// Delivered power / commanded power (the laser's AOM curve off by this
  /// factor against the engine's; 1: as calibrated).
  double power_scale = 1.0;
  /// kappa drifts linearly from its value at StartDrift() by this fraction
  /// over `drift_over_s` (0: constant), e.g. 0.2 = +20 % at the end.
  double kappa_drift_rel = 0.0;
  double drift_over_s = 0.2;

  /// Throws std::invalid_argument naming the field (after `prefix`, e.g.
  /// "options.") and its range when one is out of it.
  void Validate(const std::string& prefix = "") const;
};

class HeatedSite {
 public:
  /// Throws std::invalid_argument on a bad site or deviation (its fields
  /// named "site." and "deviation."). `watchdog_ms` <= 0: no watchdog. `start_s`: the instant the site is at
  /// (NaN: the first AdvanceTo()/Apply() sets it, integrating nothing).
  HeatedSite(const ThermalSiteParams& site, double watchdog_ms, const SiteDeviation& deviation = {},
             double start_s = 0.0);

  /// Advances to `t_s` with the laser held (off at the watchdog's instant);
  /// an instant not after the present one changes nothing.
  void AdvanceTo(double t_s) noexcept;
  /// The laser applies `power_mw` (as commanded) from `t_s` on, for at most
  /// `lease_s` (the command's lease; <= 0 or infinite: none): it is off at
  /// the exact instant the lease expires without a successor.
  void Apply(double power_mw, double t_s, double lease_s = 0.0) noexcept;
  /// The gain's drift starts at `t_s` (the loop's start).
  void StartDrift(double t_s) noexcept { drift_start_s_ = t_s; }

  double temperature_c() const noexcept;
  /// The power the laser applies now (as commanded, 0 when off), mW.
  double power_mw() const noexcept { return power_mw_; }
  std::int64_t watchdog_trips() const noexcept { return watchdog_trips_; }
  /// The instant the watchdog last switched the laser off, s (NaN: never).
  double last_watchdog_trip_s() const noexcept { return last_trip_s_; }
  /// Commands whose lease expired with the laser on (switched off then).
  std::int64_t lease_expiries() const noexcept { return lease_expiries_; }
  /// The instant the last lease expired with the laser on, s (NaN: never),
  /// and when the laser had applied that command, s.
  double last_lease_expiry_s() const noexcept { return last_expiry_s_; }
  double last_expired_command_s() const noexcept { return last_expired_applied_s_; }
  /// The highest temperature since the last TakePeakC() (or construction),
  /// exact: the site moves monotonically between events, so the largest
  /// value is at one of them. Starts again from the present temperature.
  double TakePeakC() noexcept;
  /// The highest temperature since the last TakePeakC(), not restarting.
  double peak_c() const noexcept { return peak_c_; }
  /// The highest temperature so far, exact (never restarted).
  double max_temperature_c() const noexcept { return max_c_ > peak_c_ ? max_c_ : peak_c_; }

 private:
  void Integrate(double t_s) noexcept;

  SiteDeviation dev_;
  double watchdog_s_;
  ThermalSite fast_, slow_;
  double t_s_;
  double power_mw_ = 0.0, applied_s_ = 0.0, lease_end_s_, drift_start_s_;
  std::int64_t watchdog_trips_ = 0, lease_expiries_ = 0;
  double last_trip_s_, last_expiry_s_, last_expired_applied_s_;
  double peak_c_, max_c_;
};

}  // namespace retherm::plant
