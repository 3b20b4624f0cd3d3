// Tests of the robustness options of retherm::sim::SimulateShot
// (cpp/include/retherm/sim/shot_simulation.h): each does what it says, and
// the defaults leave the simulation as it was.

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "retherm/engine/engine_config.h"
#include "retherm/sim/shot_simulation.h"

namespace retherm::sim {
namespace {

ShotSimulationResult Shoot(double tau, double kappa, double noise, const ShotSimulationOptions& opt,
                           engine::EngineConfig cfg = engine::EngineConfig::Paper()) {
  plant::ThermalSiteParams site;
  site.tau_ms = tau;
  site.kappa_c_per_mw = kappa;
  plant::OaProbeParams probe;
  probe.grueneisen = cfg.calibration.grueneisen;
  probe.noise_c = noise;
  probe.seed = 9;
  engine::ShotRequest req;
  req.aim_c = 40.0;
  req.duration_ms = 100.0;
  return SimulateShot(cfg, site, probe, req, opt);
}

TEST(ShotOptions, DefaultsAreTheOldSimulationBitForBit) {
  ShotSimulationOptions explicit_defaults;
  explicit_defaults.calibration_noise_free = false;
  explicit_defaults.slow_mode_fraction = 0.0;
  explicit_defaults.power_scale = 1.0;
  explicit_defaults.kappa_drift_rel = 0.0;
  explicit_defaults.probe_gain = 1.0;
  const ShotSimulationResult a = Shoot(22.0, 0.837, 0.5, {});
  const ShotSimulationResult b = Shoot(22.0, 0.837, 0.5, explicit_defaults);
  EXPECT_EQ(a.true_temperature_c, b.true_temperature_c);
  EXPECT_EQ(a.power_mw, b.power_mw);
}

TEST(ShotOptions, PowerScaleIsAGainOnTheSite) {
  // tau dT/dt = -dT + kappa (s P): the same as kappa s, exactly.
  ShotSimulationOptions scaled;
  scaled.power_scale = 1.1;
  const ShotSimulationResult a = Shoot(22.0, 0.837, 0.0, scaled);
  const ShotSimulationResult b = Shoot(22.0, 0.837 * 1.1, 0.0, {});
  ASSERT_EQ(a.true_temperature_c.size(), b.true_temperature_c.size());
  for (size_t i = 0; i < a.true_temperature_c.size(); ++i) {
    EXPECT_NEAR(a.true_temperature_c[i], b.true_temperature_c[i], 1e-9) << i;
  }
}

TEST(ShotOptions, SlowModeTakesItsShareOfTheGainAtItsOwnTimeConstant) {
  // Over the first heating period both shots have had the same commands, so the
  // rise is (1 - f) of the fast mode's plus f of a 10x slower one's.
  ShotSimulationOptions slow;
  slow.slow_mode_fraction = 0.2;
  slow.slow_mode_tau_factor = 10.0;
  const ShotSimulationResult a = Shoot(20.0, 0.553, 0.0, slow);
  const ShotSimulationResult b = Shoot(20.0, 0.553, 0.0, {});
  size_t i = 0;
  while (i < b.true_temperature_c.size() && !(b.true_temperature_c[i] > 20.0)) ++i;
  ASSERT_LT(i, b.true_temperature_c.size());
  ASSERT_EQ(a.power_mw[i - 1], b.power_mw[i - 1]);
  const double ra = a.true_temperature_c[i] - 20.0, rb = b.true_temperature_c[i] - 20.0;
  const double slow_part = 0.2 * (1.0 - std::exp(-1.0 / 200.0)) / (1.0 - std::exp(-1.0 / 20.0));
  EXPECT_NEAR(ra / rb, 0.8 + slow_part, 1e-6);
}

TEST(ShotOptions, NoiseFreeCalibrationAndLyingProbe) {
  ShotSimulationOptions quiet;
  quiet.calibration_noise_free = true;
  const ShotSimulationResult a = Shoot(22.0, 0.837, 0.5, quiet);
  EXPECT_LT(a.record.calibration_spread, 1e-6);  // rounding only
  EXPECT_GT(Shoot(22.0, 0.837, 0.5, {}).record.calibration_spread, 0.0);
  // Noise is on from loop start: the measurement is not the truth.
  bool differs = false;
  for (size_t i = 0; i < a.t_ms.size(); ++i) {
    if (a.t_ms[i] >= 1.0 && std::isfinite(a.measured_temperature_c[i]) &&
        std::fabs(a.measured_temperature_c[i] - a.true_temperature_c[i]) > 0.05) {
      differs = true;
    }
  }
  EXPECT_TRUE(differs);
  // A probe that reports half the rise: the PID drives the true rise to about twice the aim's.
  ShotSimulationOptions liar;
  liar.probe_gain = 0.5;
  const ShotSimulationResult c = Shoot(22.0, 0.837, 0.0, liar);
  EXPECT_GT(c.true_temperature_c.back() - 20.0, 1.8 * 20.0 * 0.99);
}

TEST(ShotOptions, KappaDriftScalesTheGainOverTheShot) {
  ShotSimulationOptions drift;
  drift.kappa_drift_rel = -0.2;
  const ShotSimulationResult a = Shoot(22.0, 0.837, 0.0, drift);
  const ShotSimulationResult b = Shoot(22.0, 0.837, 0.0, {});
  // The PID holds the aim either way, with about 1/0.8 of the power at the end.
  const double pa = a.power_mw[a.power_mw.size() - 2], pb = b.power_mw[b.power_mw.size() - 2];
  EXPECT_NEAR(pa / pb, 1.0 / 0.8, 0.03);
}

TEST(ShotOptions, InvalidOptionsAreRejected) {
  ShotSimulationOptions bad;
  bad.power_scale = 0.0;
  EXPECT_THROW(Shoot(22.0, 0.837, 0.0, bad), std::invalid_argument);
  bad = {};
  bad.slow_mode_fraction = 1.0;
  EXPECT_THROW(Shoot(22.0, 0.837, 0.0, bad), std::invalid_argument);
}

}  // namespace
}  // namespace retherm::sim
