// Tests of the simulated site (cpp/include/retherm/plant/site_plant.h): the
// exact first-order response dT(t) = kappa P (1 - exp(-t/tau)) at the pulse
// times, piecewise integration across command changes, the laser watchdog,
// the OA probe, and the parameter validation.

#include "retherm/plant/site_plant.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "retherm/plant/thermal_site.h"

namespace retherm::plant {
namespace {

using ::testing::HasSubstr;

constexpr double kTauMs = 22.0;
constexpr double kKappa = 0.837;
constexpr double kT0 = 20.0;
constexpr double kFullMw = 150.0;  // the default AOM: P(1) = 150 mW

ThermalSiteParams Site() {
  ThermalSiteParams p;
  p.tau_ms = kTauMs;
  p.kappa_c_per_mw = kKappa;
  p.start_temperature_c = kT0;
  return p;
}

// dT at t ms after the power stepped from 0 to P (from rest).
double Rise(double p_mw, double t_ms) { return kKappa * p_mw * (1.0 - std::exp(-t_ms / kTauMs)); }

// Gamma(T) = 0.0043 + 0.0053 T, the default model.
double Gamma(double t_c) { return 0.0043 + 0.0053 * t_c; }

TEST(ThermalSiteTest, ExactStepAndDecay) {
  ThermalSite site(Site());
  EXPECT_EQ(site.rise_c(), 0.0);
  EXPECT_EQ(site.temperature_c(), kT0);
  site.Advance(100.0, 5e-3);
  EXPECT_NEAR(site.rise_c(), Rise(100.0, 5.0), 1e-12);
  // Splitting a step does not change the exact solution.
  ThermalSite split(Site());
  for (int i = 0; i < 15; ++i) split.Advance(100.0, 5e-3 / 15);
  EXPECT_NEAR(split.rise_c(), site.rise_c(), 1e-12);
  const double r5 = site.rise_c();
  site.Advance(0.0, 10e-3);
  EXPECT_NEAR(site.rise_c(), r5 * std::exp(-10.0 / kTauMs), 1e-12);
  site.Advance(100.0, 0.0);  // zero and negative steps do nothing
  site.Advance(100.0, -1.0);
  EXPECT_NEAR(site.rise_c(), r5 * std::exp(-10.0 / kTauMs), 1e-12);
  site.Reset();
  EXPECT_EQ(site.rise_c(), 0.0);
}

TEST(SitePlantTest, HeldCommandGivesTheExactFirstOrderResponse) {
  SitePlant plant(Site(), LaserParams{}, OaProbeParams{});
  plant.Command(1.0, 0);  // 150 mW from t = 0
  EXPECT_DOUBLE_EQ(plant.power_mw(), kFullMw);
  EXPECT_TRUE(plant.laser_on());
  for (int n = 1; n <= 60; ++n) {                  // 3 kHz pulses for 20 ms
    const std::int64_t t_us = (n * 1000 + 1) / 3;  // 333, 667, 1000, ...
    if (n % 3 == 0) plant.Command(1.0, t_us);      // re-commanded each ms (watchdog)
    const OaReading r = plant.Pulse(t_us);
    const double expected = kT0 + Rise(kFullMw, t_us * 1e-3);
    ASSERT_NEAR(plant.temperature_c(), expected, 1e-10) << "t = " << t_us << " us";
    ASSERT_NEAR(r.amplitude, 1000.0 * Gamma(expected) * 1.0, 1e-9);
    ASSERT_EQ(r.pulse_energy_uj, 1.0);
  }
  EXPECT_EQ(plant.watchdog_trips(), 0);
}

TEST(SitePlantTest, PiecewiseIntegrationAcrossACommandChange) {
  SitePlant plant(Site(), LaserParams{}, OaProbeParams{});
  const double p1 = kFullMw;
  const double p2 = LaserParams{}.aom.PowerMw(0.5);  // 75 mW
  EXPECT_NEAR(p2, 75.0, 1e-12);
  plant.Command(1.0, 0);
  (void)plant.Pulse(1500);
  plant.Command(0.5, 2000);  // change between pulses
  (void)plant.Pulse(3000);
  const double r2 = Rise(p1, 2.0);
  const double a = std::exp(-1.0 / kTauMs);
  EXPECT_NEAR(plant.temperature_c(), kT0 + a * r2 + (1 - a) * kKappa * p2, 1e-10);
  (void)plant.Pulse(6000);
  const double b = std::exp(-4.0 / kTauMs);
  EXPECT_NEAR(plant.temperature_c(), kT0 + b * r2 + (1 - b) * kKappa * p2, 1e-10);
  plant.Command(0.0, 6500);  // off
  EXPECT_FALSE(plant.laser_on());
  (void)plant.Pulse(9000);
  const double r65 = std::exp(-4.5 / kTauMs) * r2 + (1 - std::exp(-4.5 / kTauMs)) * kKappa * p2;
  EXPECT_NEAR(plant.temperature_c(), kT0 + std::exp(-2.5 / kTauMs) * r65, 1e-10);
}

TEST(SitePlantTest, WatchdogSwitchesOffAtLastCommandPlusWatchdog) {
  LaserParams laser;
  laser.watchdog_ms = 5.0;
  SitePlant plant(Site(), laser, OaProbeParams{});
  plant.Command(1.0, 1000);
  // Pulses each ms and no further command: on until exactly 6000 us.
  for (std::int64_t t = 2000; t <= 6000; t += 1000) {
    (void)plant.Pulse(t);
    EXPECT_NEAR(plant.temperature_c(), kT0 + Rise(kFullMw, (t - 1000) * 1e-3), 1e-10) << t;
    EXPECT_TRUE(plant.laser_on()) << t;
  }
  EXPECT_EQ(plant.watchdog_trips(), 0);
  const double r_off = Rise(kFullMw, 5.0);
  for (std::int64_t t = 6500; t <= 12000; t += 500) {
    (void)plant.Pulse(t);
    EXPECT_NEAR(plant.temperature_c(), kT0 + r_off * std::exp(-(t - 6000) * 1e-3 / kTauMs), 1e-10) << t;
    EXPECT_FALSE(plant.laser_on()) << t;
    EXPECT_EQ(plant.power_mw(), 0.0);
  }
  EXPECT_EQ(plant.watchdog_trips(), 1);

  // A new command turns it back on, from the decayed temperature.
  const double r12 = r_off * std::exp(-6.0 / kTauMs);
  plant.Command(1.0, 12000);
  EXPECT_TRUE(plant.laser_on());
  (void)plant.Pulse(14000);
  const double a = std::exp(-2.0 / kTauMs);
  EXPECT_NEAR(plant.temperature_c(), kT0 + a * r12 + (1 - a) * kKappa * kFullMw, 1e-10);
  EXPECT_EQ(plant.watchdog_trips(), 1);
}

TEST(SitePlantTest, WatchdogExpiryBetweenTwoPulses) {
  // The watchdog expires at 5000 us, between pulses at 4900 and 5300: the
  // site is integrated on to 5000 with the laser on, and off from there.
  SitePlant plant(Site(), LaserParams{}, OaProbeParams{});
  plant.Command(1.0, 0);
  (void)plant.Pulse(4900);
  (void)plant.Pulse(5300);
  EXPECT_NEAR(plant.temperature_c(), kT0 + Rise(kFullMw, 5.0) * std::exp(-0.3 / kTauMs), 1e-10);
  EXPECT_EQ(plant.watchdog_trips(), 1);
}

TEST(SitePlantTest, LateCommandFirstAppliesTheWatchdog) {
  // A command arriving after the watchdog expired: the site was off from the
  // expiry until this command.
  SitePlant plant(Site(), LaserParams{}, OaProbeParams{});
  plant.Command(1.0, 0);
  plant.Command(0.5, 8000);  // expired at 5000
  EXPECT_EQ(plant.watchdog_trips(), 1);
  const double r8 = Rise(kFullMw, 5.0) * std::exp(-3.0 / kTauMs);
  EXPECT_NEAR(plant.temperature_c(), kT0 + r8, 1e-10);
  (void)plant.Pulse(9000);
  const double a = std::exp(-1.0 / kTauMs);
  EXPECT_NEAR(plant.temperature_c(), kT0 + a * r8 + (1 - a) * kKappa * 75.0, 1e-10);
}

TEST(SitePlantTest, RegularCommandsNeverTripTheWatchdog) {
  SitePlant plant(Site(), LaserParams{}, OaProbeParams{});
  for (std::int64_t t = 0; t <= 100'000; t += 1000) {
    plant.Command(0.3, t);
    (void)plant.Pulse(t + 333);
    (void)plant.Pulse(t + 667);
  }
  EXPECT_EQ(plant.watchdog_trips(), 0);
  EXPECT_TRUE(plant.laser_on());
}

TEST(SitePlantTest, NoiseFreeProbeAmplitude) {
  OaProbeParams probe;
  probe.site_scale = 2500.0;
  probe.pulse_energy_uj = 2.0;
  SitePlant plant(Site(), LaserParams{}, probe);
  OaReading r = plant.Pulse(0);  // the first event only sets the time
  EXPECT_NEAR(r.amplitude, 2500.0 * Gamma(kT0) * 2.0, 1e-9);
  EXPECT_EQ(r.pulse_energy_uj, 2.0);
  plant.Command(1.0, 0);
  r = plant.Pulse(3000);
  const double t = kT0 + Rise(kFullMw, 3.0);
  EXPECT_NEAR(r.amplitude, 2500.0 * Gamma(t) * 2.0, 1e-9);
}

std::vector<OaReading> Readings(const OaProbeParams& probe) {
  SitePlant plant(Site(), LaserParams{}, probe);
  plant.Command(0.7, 0);
  std::vector<OaReading> out;
  for (int n = 1; n <= 30; ++n) out.push_back(plant.Pulse(n * 333));
  return out;
}

TEST(SitePlantTest, SeededNoiseIsReproducible) {
  OaProbeParams probe;
  probe.noise_c = 0.5;
  probe.energy_jitter_rel = 0.05;
  probe.seed = 7;
  const std::vector<OaReading> a = Readings(probe);
  const std::vector<OaReading> b = Readings(probe);
  probe.seed = 8;
  const std::vector<OaReading> c = Readings(probe);
  int differ = 0, jittered = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].amplitude, b[i].amplitude);
    EXPECT_EQ(a[i].pulse_energy_uj, b[i].pulse_energy_uj);
    if (a[i].amplitude != c[i].amplitude) ++differ;
    if (a[i].pulse_energy_uj != 1.0) ++jittered;
  }
  EXPECT_EQ(differ, 30);
  EXPECT_EQ(jittered, 30);
}

TEST(OaProbeTest, ReportedEnergyCarriesTheJitter) {
  // Without temperature noise A / (k E) is Gamma(T) exactly, whatever the jitter.
  OaProbeParams p;
  p.energy_jitter_rel = 0.1;
  p.seed = 3;
  OaProbe probe(p);
  for (int i = 0; i < 20; ++i) {
    const OaReading r = probe.Fire(37.0);
    EXPECT_NEAR(r.amplitude / (1000.0 * r.pulse_energy_uj), Gamma(37.0), 1e-14);
  }
}

template <typename Params>
void ExpectInvalid(const Params& p, const std::string& field) {
  try {
    p.Validate();
    ADD_FAILURE() << "no exception for " << field;
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr(field));
  }
}

TEST(SitePlantTest, ThermalSiteParamsValidation) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NO_THROW(Site().Validate());
  ThermalSiteParams p = Site();
  p.tau_ms = 0.05;
  ExpectInvalid(p, "site.tau_ms");
  p.tau_ms = nan;
  ExpectInvalid(p, "site.tau_ms");
  p = Site();
  p.kappa_c_per_mw = 0.0;
  ExpectInvalid(p, "site.kappa_c_per_mw");
  p.kappa_c_per_mw = -0.5;
  ExpectInvalid(p, "site.kappa_c_per_mw");
  p = Site();
  p.start_temperature_c = nan;
  ExpectInvalid(p, "site.start_temperature_c");
  p.start_temperature_c = 80.0;
  ExpectInvalid(p, "site.start_temperature_c");
  p = Site();
  p.tau_ms = -1.0;
  EXPECT_THROW(ThermalSite{p}, std::invalid_argument);
  EXPECT_THROW(SitePlant(p, LaserParams{}, OaProbeParams{}), std::invalid_argument);
}

TEST(SitePlantTest, LaserAndProbeValidation) {
  LaserParams l;
  l.watchdog_ms = 0.1;
  ExpectInvalid(l, "laser.watchdog_ms");
  EXPECT_THROW(SitePlant(Site(), l, OaProbeParams{}), std::invalid_argument);
  l = LaserParams{};
  l.aom.power_full_drive_mw = 0.0;
  ExpectInvalid(l, "aom.power_full_drive_mw");

  OaProbeParams p;
  p.site_scale = 0.0;
  ExpectInvalid(p, "probe.site_scale");
  p = OaProbeParams{};
  p.pulse_energy_uj = -1.0;
  ExpectInvalid(p, "probe.pulse_energy_uj");
  p = OaProbeParams{};
  p.energy_jitter_rel = 0.3;
  ExpectInvalid(p, "probe.energy_jitter_rel");
  p = OaProbeParams{};
  p.noise_c = -0.1;
  ExpectInvalid(p, "probe.noise_c");
  EXPECT_THROW(SitePlant(Site(), LaserParams{}, p), std::invalid_argument);
}

}  // namespace
}  // namespace retherm::plant
