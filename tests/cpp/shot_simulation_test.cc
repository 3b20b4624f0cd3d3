// Tests of the batch simulations of retherm::sim
// (cpp/include/retherm/sim/shot_simulation.h): SimulateShotMetrics() follows
// the config's averaging window as SimulateShot() does, and
// SimulateShotBatch()'s t99 is the interpolated crossing (FirstCrossingMs()).

#include "retherm/sim/shot_simulation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "retherm/engine/engine_config.h"
#include "retherm/engine/shot.h"

namespace retherm::sim {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kStartC = 20.0;  // EngineConfig::Paper()'s start temperature

engine::EngineConfig PaperWithWindow(int window) {
  engine::EngineConfig c = engine::EngineConfig::Paper();
  c.calibration.average_window = window;
  c.Validate();
  return c;
}

/// One noise-free shot through SimulateShot(), the probe firing `window` pulses per period.
ShotSimulationResult Shoot(const engine::EngineConfig& c, double tau_ms, double kappa, double aim_c, double duration_ms,
                           int window) {
  plant::ThermalSiteParams site;
  site.tau_ms = tau_ms;
  site.kappa_c_per_mw = kappa;
  site.start_temperature_c = kStartC;
  plant::OaProbeParams probe;
  probe.grueneisen = c.calibration.grueneisen;
  engine::ShotRequest req;
  req.aim_c = aim_c;
  req.duration_ms = duration_ms;
  ShotSimulationOptions o;
  o.oa_per_step = window;
  return SimulateShot(c, site, probe, req, o);
}

bool Controlling(const ShotSimulationResult& r, size_t k) {
  return r.state[k] == static_cast<int>(engine::EngineState::kControlling);
}

TEST(ShotSimulation, FirstCrossingInterpolatesBetweenTheSamples) {
  const std::vector<double> t = {0.0, 1.0, 2.0, 3.0};
  const std::vector<double> y = {20.0, 25.0, 31.0, 40.0};
  EXPECT_DOUBLE_EQ(FirstCrossingMs(t, y, 29.5), 1.75);  // 1 + (29.5 - 25) / (31 - 25)
  EXPECT_DOUBLE_EQ(FirstCrossingMs(t, y, 31.0), 2.0);   // a sample on the level is the crossing
  EXPECT_DOUBLE_EQ(FirstCrossingMs(t, y, 10.0), 0.0);   // the first sample is already above
  EXPECT_EQ(FirstCrossingMs(t, y, 40.5), kInf);         // never
  EXPECT_EQ(FirstCrossingMs({}, {}, 1.0), kInf);
  const std::vector<double> gap = {20.0, std::nan(""), 31.0, 40.0};
  EXPECT_DOUBLE_EQ(FirstCrossingMs(t, gap, 29.5), 2.0);  // no finite sample before it: its own time
  EXPECT_THROW(FirstCrossingMs(t, {1.0}, 0.5), std::invalid_argument);
}

TEST(ShotSimulation, BatchT99IsTheInterpolatedCrossingOfTheTrueTemperature) {
  const engine::EngineConfig c = engine::EngineConfig::Paper();
  const double tau = 22.0, kappa = 0.837, aim = 40.0, duration = 100.0;
  const auto rows = SimulateShotBatch(c, {tau}, {kappa}, {aim}, {1}, 0.0, duration);
  ASSERT_EQ(rows.size(), 1u);
  const double t99 = rows[0][kBatchT99Ms];
  const ShotSimulationResult r = Shoot(c, tau, kappa, aim, duration, 3);  // the batch's shot
  // The crossing by hand: the control step k first at or over 99 % of the rise, and the one before.
  const double level = kStartC + 0.99 * (aim - kStartC);
  size_t k = 0;
  while (k < r.t_ms.size() && !(Controlling(r, k) && r.true_temperature_c[k] >= level)) ++k;
  ASSERT_LT(k, r.t_ms.size());
  ASSERT_TRUE(Controlling(r, k - 1));
  const double y0 = r.true_temperature_c[k - 1], y1 = r.true_temperature_c[k];
  ASSERT_LT(y0, level);
  EXPECT_DOUBLE_EQ(t99, r.t_ms[k - 1] + (level - y0) / (y1 - y0) * (r.t_ms[k] - r.t_ms[k - 1]));
  EXPECT_GT(t99, r.t_ms[k - 1]);
  EXPECT_LT(t99, r.t_ms[k]);  // earlier than the control instant a step grid would give
  // A site that cannot reach the aim: never.
  const auto never = SimulateShotBatch(c, {tau}, {0.05}, {aim}, {1}, 0.0, duration);
  EXPECT_EQ(never[0][kBatchT99Ms], kInf);
  EXPECT_TRUE(std::isnan(never[0][kBatchRatioAfterT99Pct]));
}

// SimulateShotMetrics() runs the config's averaging window of pulses per
// period: with a window of 1 and of 5 it gives what SimulateShot() gives
// for the same site with a probe firing that many pulses per period (to
// rounding: SimulateShotMetrics() runs the loop on its ideal pulse grid and
// a unit-scale probe), and the window changes the shot.
TEST(ShotSimulation, TheSimulatedBridgeHoldsRequiredInterlocksInFire) {
  // A lab config ([interlock] required): the simulation's bridge holds the key armed, the E-stop released and
  // the foot switch pressed, so the shots are those of a bench config, in both drivers.
  engine::EngineConfig lab = engine::EngineConfig::Paper();
  lab.interlock.required = true;
  lab.interlock.arming_delay_ms = 2000.0;
  const engine::EngineConfig bench = engine::EngineConfig::Paper();
  const ShotSimulationResult a = Shoot(lab, 22.0, 0.837, 40.0, 120.0, 3);
  const ShotSimulationResult b = Shoot(bench, 22.0, 0.837, 40.0, 120.0, 3);
  ASSERT_EQ(a.record.fault, engine::Fault::kNone) << a.record.reason.data() << a.refused;
  EXPECT_FALSE(a.record.stopped);
  EXPECT_EQ(a.record.metrics.t_rise_ms, b.record.metrics.t_rise_ms);
  EXPECT_EQ(a.record.metrics.overshoot_pct, b.record.metrics.overshoot_pct);
  const auto rows = SimulateShotMetrics(lab, {22.0, 40.0}, {0.837, 1.2}, {40.0, 45.0}, 120.0);
  const auto ref = SimulateShotMetrics(bench, {22.0, 40.0}, {0.837, 1.2}, {40.0, 45.0}, 120.0);
  for (size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(rows[i][kFaultCode], 0.0);
    EXPECT_EQ(rows[i][kRiseMs], ref[i][kRiseMs]);
  }
}

TEST(ShotSimulation, MetricsFollowTheConfigsAveragingWindowAsSimulateShot) {
  const double tau = 22.0, kappa = 0.837, aim = 40.0, duration = 120.0;
  const double tol = 1e-9;
  std::vector<double> overshoot_by_window;
  for (const int window : {1, 3, 5}) {
    SCOPED_TRACE(window);
    const engine::EngineConfig c = PaperWithWindow(window);
    const auto rows = SimulateShotMetrics(c, {tau}, {kappa}, {aim}, duration);
    ASSERT_EQ(rows.size(), 1u);
    const auto& m = rows[0];
    const ShotSimulationResult r = Shoot(c, tau, kappa, aim, duration, window);
    const engine::ShotRecord& rec = r.record;
    ASSERT_EQ(rec.fault, engine::Fault::kNone);
    EXPECT_EQ(m[kFaultCode], 0.0);
    EXPECT_NEAR(m[kRiseMs], rec.metrics.t_rise_ms, tol);
    EXPECT_NEAR(m[kOvershootPct], rec.metrics.overshoot_pct, tol);
    EXPECT_NEAR(m[kRatioPct], rec.metrics.t_ratio_pct, tol);
    EXPECT_NEAR(m[kPeakPowerMw], rec.metrics.peak_power_mw, tol);
    // The true temperature at the control instants.
    engine::ShotMetricsAccumulator truth;
    truth.Begin(aim, c.ts_s);
    double t95 = kInf;
    for (size_t k = 0; k < r.t_ms.size(); ++k) {
      if (!Controlling(r, k)) continue;
      truth.Add(r.true_temperature_c[k], r.power_mw[k]);
      if (t95 == kInf && r.true_temperature_c[k] >= kStartC + 0.95 * (aim - kStartC)) t95 = r.t_ms[k];
    }
    const engine::ShotMetrics tm = truth.Finish();
    EXPECT_NEAR(m[kTrueRiseMs], tm.t_rise_ms, tol);
    EXPECT_NEAR(m[kTrueOvershootPct], tm.overshoot_pct, tol);
    EXPECT_NEAR(m[kTrueRatioPct], tm.t_ratio_pct, tol);
    EXPECT_NEAR(m[kTrueT95Ms], t95, tol);
    overshoot_by_window.push_back(m[kOvershootPct]);
  }
  // The window is the config's, not a constant 3: each gives another shot.
  EXPECT_GT(std::abs(overshoot_by_window[0] - overshoot_by_window[1]), 1e-3);
  EXPECT_GT(std::abs(overshoot_by_window[2] - overshoot_by_window[1]), 1e-3);
}

}  // namespace
}  // namespace retherm::sim
