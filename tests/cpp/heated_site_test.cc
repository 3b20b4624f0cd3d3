// Tests of the site both plants treat (cpp/include/retherm/plant/heated_site.h):
// the exact response of the first-order and the two-mode site, the delivered
// power's scale, the gain's drift, the watchdog at its exact instant, the
// peaks, and the validation. And that retherm-plant's SitePlant treats
// exactly that site: the same events give the same temperatures.

#include "retherm/plant/heated_site.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>

#include "retherm/plant/site_plant.h"

namespace retherm::plant {
namespace {

using ::testing::HasSubstr;

constexpr double kTauMs = 20.0;
constexpr double kKappa = 0.5;
constexpr double kT0 = 37.0;

ThermalSiteParams Site() {
  ThermalSiteParams p;
  p.tau_ms = kTauMs;
  p.kappa_c_per_mw = kKappa;
  p.start_temperature_c = kT0;
  return p;
}

// The rise t ms after a power step from rest, of a mode with gain k and time constant tau.
double Mode(double k, double tau_ms, double p_mw, double t_ms) { return k * p_mw * (1.0 - std::exp(-t_ms / tau_ms)); }

TEST(HeatedSite, AFirstOrderSiteRisesExactlyAsThePapersModel) {
  HeatedSite s(Site(), 0.0);
  s.Apply(100.0, 0.0);
  for (double t_ms : {0.3, 1.0, 7.7, 20.0, 95.0}) {
    s.AdvanceTo(t_ms * 1e-3);
    EXPECT_NEAR(s.temperature_c(), kT0 + Mode(kKappa, kTauMs, 100.0, t_ms), 1e-12) << t_ms;
  }
}

TEST(HeatedSite, ASlowModeCarriesItsShareOfTheGainAtItsOwnTimeConstant) {
  SiteDeviation d;
  d.slow_mode_fraction = 0.3;
  d.slow_mode_tau_factor = 8.0;
  HeatedSite s(Site(), 0.0, d);
  s.Apply(60.0, 0.0);
  for (double t_ms : {1.0, 20.0, 160.0, 900.0}) {
    s.AdvanceTo(t_ms * 1e-3);
    const double want = kT0 + Mode(0.7 * kKappa, kTauMs, 60.0, t_ms) + Mode(0.3 * kKappa, 8.0 * kTauMs, 60.0, t_ms);
    EXPECT_NEAR(s.temperature_c(), want, 1e-12) << t_ms;
  }
}

TEST(HeatedSite, ThePowerScaleIsWhatTheSiteReceivesNotWhatItReports) {
  SiteDeviation d;
  d.power_scale = 1.25;
  HeatedSite s(Site(), 0.0, d);
  s.Apply(40.0, 0.0);
  s.AdvanceTo(0.01);
  EXPECT_NEAR(s.temperature_c(), kT0 + Mode(kKappa, kTauMs, 50.0, 10.0), 1e-12);
  EXPECT_EQ(s.power_mw(), 40.0);  // the laser applies what it was told; the site gets 1.25 times that
}

TEST(HeatedSite, TheGainDriftsFromItsStartHeldPerSegment) {
  SiteDeviation d;
  d.kappa_drift_rel = 0.5;
  d.drift_over_s = 0.1;
  HeatedSite s(Site(), 0.0, d);
  s.Apply(10.0, 0.0);
  s.AdvanceTo(0.02);  // before the drift starts: the nominal gain
  const double before = s.temperature_c();
  EXPECT_NEAR(before, kT0 + Mode(kKappa, kTauMs, 10.0, 20.0), 1e-12);
  s.StartDrift(0.02);
  s.Apply(10.0, 0.05);  // segment [0.02, 0.05] at the drift of its start (0): nominal
  s.AdvanceTo(0.2);     // segment [0.05, 0.2] at 1 + 0.5 * 0.3 = 1.15 times the power
  const double a1 = std::exp(-30.0 / kTauMs), a2 = std::exp(-150.0 / kTauMs);
  const double at_50 = (before - kT0) * a1 + (1.0 - a1) * kKappa * 10.0;
  EXPECT_NEAR(s.temperature_c(), kT0 + at_50 * a2 + (1.0 - a2) * kKappa * 11.5, 1e-12);
}

TEST(HeatedSite, TheWatchdogSwitchesTheLaserOffAtItsExactInstant) {
  HeatedSite s(Site(), 5.0);
  s.Apply(80.0, 0.001);
  s.AdvanceTo(0.0059);  // 4.9 ms after the command: still on
  EXPECT_EQ(s.power_mw(), 80.0);
  EXPECT_EQ(s.watchdog_trips(), 0);
  s.AdvanceTo(0.030);
  EXPECT_EQ(s.power_mw(), 0.0);
  EXPECT_EQ(s.watchdog_trips(), 1);
  EXPECT_DOUBLE_EQ(s.last_watchdog_trip_s(), 0.006);
  const double on = Mode(kKappa, kTauMs, 80.0, 5.0);  // heated for exactly 5 ms, then cooling 24 ms
  EXPECT_NEAR(s.temperature_c(), kT0 + on * std::exp(-24.0 / kTauMs), 1e-12);
  EXPECT_NEAR(s.max_temperature_c(), kT0 + on, 1e-12);  // the peak at the switch-off, between two events
}

TEST(HeatedSite, ACommandsLeaseSwitchesTheLaserOffAtItsInstantUnlessASuccessorCame) {
  HeatedSite s(Site(), 5.0);
  s.Apply(100.0, 0.0, 0.0015);
  s.Apply(100.0, 0.001, 0.0015);  // a successor within the lease: it runs on, leased from its own instant
  s.AdvanceTo(0.0024);
  EXPECT_EQ(s.power_mw(), 100.0);
  s.AdvanceTo(0.010);
  EXPECT_EQ(s.power_mw(), 0.0);
  EXPECT_EQ(s.lease_expiries(), 1);
  EXPECT_EQ(s.watchdog_trips(), 0);  // the lease came first
  EXPECT_DOUBLE_EQ(s.last_lease_expiry_s(), 0.0025);
  EXPECT_DOUBLE_EQ(s.last_expired_command_s(), 0.001);
  const double on = Mode(kKappa, kTauMs, 100.0, 2.5);  // heated 2.5 ms exactly
  EXPECT_NEAR(s.temperature_c(), kT0 + on * std::exp(-7.5 / kTauMs), 1e-12);
  // A lease longer than the watchdog: the watchdog is the last line.
  HeatedSite w(Site(), 5.0);
  w.Apply(100.0, 0.0, 0.008);
  w.AdvanceTo(0.010);
  EXPECT_EQ(w.watchdog_trips(), 1);
  EXPECT_EQ(w.lease_expiries(), 0);
  EXPECT_DOUBLE_EQ(w.last_watchdog_trip_s(), 0.005);
}

TEST(HeatedSite, ThePeakRestartsFromThePresentTemperatureWhenTaken) {
  HeatedSite s(Site(), 0.0);
  s.Apply(100.0, 0.0);
  s.Apply(0.0, 0.01);
  s.AdvanceTo(0.05);
  const double hot = kT0 + Mode(kKappa, kTauMs, 100.0, 10.0);
  EXPECT_NEAR(s.TakePeakC(), hot, 1e-12);
  EXPECT_NEAR(s.peak_c(), s.temperature_c(), 1e-12);
  EXPECT_NEAR(s.max_temperature_c(), hot, 1e-12);
}

TEST(HeatedSite, AnInvalidDeviationIsRefusedWithItsField) {
  SiteDeviation d;
  d.slow_mode_fraction = 1.0;
  try {
    HeatedSite s(Site(), 0.0, d);
    FAIL() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("deviation.slow_mode_fraction = 1 is invalid: must be in [0, 1)"));
  }
  d = SiteDeviation{};
  d.power_scale = 0.0;
  EXPECT_THROW(HeatedSite(Site(), 0.0, d), std::invalid_argument);
  d = SiteDeviation{};
  d.kappa_drift_rel = std::nan("");
  try {
    d.Validate("options.");
    FAIL() << "accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("options.kappa_drift_rel = nan is invalid"));
  }
}

TEST(HeatedSite, RethermPlantsSitePlantTreatsExactlyThisSite) {
  SiteDeviation d;
  d.slow_mode_fraction = 0.2;
  d.power_scale = 0.9;
  d.kappa_drift_rel = 0.1;
  LaserParams laser;
  OaProbeParams probe;
  probe.noise_c = 0.0;
  SitePlant plant(Site(), laser, probe, d);
  HeatedSite site(Site(), laser.watchdog_ms, d, std::nan(""));
  const std::int64_t t0_us = 123'456'789;  // the plant's clock starts anywhere
  plant.Pulse(t0_us);
  site.AdvanceTo(t0_us * 1e-6);
  plant.StartDrift(t0_us + 1000);
  site.StartDrift((t0_us + 1000) * 1e-6);
  for (int k = 0; k < 300; ++k) {
    const std::int64_t t_us = t0_us + 1000 + k * 333;
    if (k % 3 == 0 && k < 240) {  // a command each ms for 80 ms, then silence: the watchdog
      const double drive = 0.2 + 0.001 * k;
      plant.Command(drive, t_us);
      site.Apply(laser.aom.PowerMw(drive), t_us * 1e-6);
    }
    plant.Pulse(t_us + 100);
    site.AdvanceTo((t_us + 100) * 1e-6);
    ASSERT_DOUBLE_EQ(plant.temperature_c(), site.temperature_c()) << k;
  }
  EXPECT_EQ(plant.watchdog_trips(), 1);
  EXPECT_EQ(site.watchdog_trips(), 1);
  EXPECT_DOUBLE_EQ(plant.max_temperature_c(), site.max_temperature_c());
}

}  // namespace
}  // namespace retherm::plant
