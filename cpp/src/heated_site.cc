#include "retherm/plant/heated_site.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "validation.h"

namespace retherm::plant {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The fast mode carries (1 - f) of the gain, the slow one f at r tau (unused if f = 0).
ThermalSiteParams Fast(const ThermalSiteParams& site, double f) {
  ThermalSiteParams p = site;
  if (f > 0.0) p.kappa_c_per_mw = site.kappa_c_per_mw * (1.0 - f);
  return p;
}

ThermalSiteParams Slow(const ThermalSiteParams& site, double f, double r) {
  ThermalSiteParams p = site;
  p.kappa_c_per_mw = site.kappa_c_per_mw * (f > 0.0 ? f : 1.0);
  p.tau_ms = f > 0.0 ? site.tau_ms * r : site.tau_ms;
  p.start_temperature_c = 0.0;
  return p;
}

}  // namespace

void SiteDeviation::Validate(const std::string& prefix) const {
  internal::RequireRange(prefix + "slow_mode_fraction", slow_mode_fraction, 0.0, 1.0, false, true);
  internal::RequireRange(prefix + "slow_mode_tau_factor", slow_mode_tau_factor, 1.0, 1000.0);
  internal::RequireRange(prefix + "power_scale", power_scale, 0.0, 10.0, true);
  internal::RequireRange(prefix + "kappa_drift_rel", kappa_drift_rel, -0.9, 10.0);
  internal::RequireRange(prefix + "drift_over_s", drift_over_s, 0.0, 1e4, true);
}

HeatedSite::HeatedSite(const ThermalSiteParams& site, double watchdog_ms, const SiteDeviation& deviation,
                       double start_s)
    : dev_((deviation.Validate("deviation."), deviation)),  // before the modes are built from it
      watchdog_s_(watchdog_ms > 0.0 ? watchdog_ms * 1e-3 : 0.0),
      fast_(Fast(site, deviation.slow_mode_fraction)),
      slow_(Slow(site, deviation.slow_mode_fraction, deviation.slow_mode_tau_factor)),
      t_s_(start_s),
      lease_end_s_(std::numeric_limits<double>::infinity()),
      drift_start_s_(kNaN),
      last_trip_s_(kNaN),
      last_expiry_s_(kNaN),
      last_expired_applied_s_(kNaN),
      peak_c_(temperature_c()),
      max_c_(peak_c_) {}

double HeatedSite::temperature_c() const noexcept {
  return dev_.slow_mode_fraction > 0.0 ? fast_.temperature_c() + slow_.rise_c() : fast_.temperature_c();
}

// One segment [t_s_, t_s] at the held power: the AOM's scale and the gain's
// drift (from StartDrift, evaluated at the segment's start).
void HeatedSite::Integrate(double t_s) noexcept {
  const double dt = t_s - t_s_;
  if (!(dt > 0.0)) return;
  double delivered = power_mw_ * dev_.power_scale;
  if (dev_.kappa_drift_rel != 0.0 && t_s_ >= drift_start_s_) {
    delivered *= 1.0 + dev_.kappa_drift_rel * std::min((t_s_ - drift_start_s_) / dev_.drift_over_s, 1.0);
  }
  fast_.Advance(delivered, dt);
  if (dev_.slow_mode_fraction > 0.0) slow_.Advance(delivered, dt);
  t_s_ = t_s;
  peak_c_ = std::max(peak_c_, temperature_c());
}

void HeatedSite::AdvanceTo(double t_s) noexcept {
  if (std::isnan(t_s_)) {
    t_s_ = t_s;
    return;
  }
  if (!(t_s > t_s_)) return;
  if (power_mw_ > 0.0) {
    // The command's lease, then the watchdog: the first to expire on the way switches the laser off.
    const double watchdog_off_s = watchdog_s_ > 0.0 ? applied_s_ + watchdog_s_ : lease_end_s_;
    const bool lease_first = lease_end_s_ <= watchdog_off_s;
    const double off_s = lease_first ? lease_end_s_ : watchdog_off_s;
    if (t_s > off_s) {
      Integrate(std::max(off_s, t_s_));
      power_mw_ = 0.0;
      if (lease_first) {
        ++lease_expiries_;
        last_expiry_s_ = off_s;
        last_expired_applied_s_ = applied_s_;
      } else {
        ++watchdog_trips_;
        last_trip_s_ = off_s;
      }
    }
  }
  Integrate(t_s);
}

void HeatedSite::Apply(double power_mw, double t_s, double lease_s) noexcept {
  AdvanceTo(t_s);
  power_mw_ = power_mw;
  applied_s_ = t_s;
  lease_end_s_ = lease_s > 0.0 ? t_s + lease_s : std::numeric_limits<double>::infinity();
}

double HeatedSite::TakePeakC() noexcept {
  const double p = peak_c_;
  max_c_ = std::max(max_c_, p);
  peak_c_ = temperature_c();
  return p;
}

}  // namespace retherm::plant
