// Tests of ShotMetricsAccumulator (cpp/include/retherm/engine/shot.h): the
// paper's metrics (Sec. 4) of a known sequence, computed by hand.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "retherm/engine/shot.h"

namespace retherm::engine {
namespace {

TEST(ShotMetricsTest, KnownSequence) {
  ShotMetricsAccumulator acc;
  acc.Begin(30.0, 1e-3);
  // k:       0     1     2     3     4     5
  // T:      20    24    28    32    31    29   degC
  // P:     100   120    50     0    10    20   mW
  const double t[] = {20.0, 24.0, 28.0, 32.0, 31.0, 29.0};
  const double p[] = {100.0, 120.0, 50.0, 0.0, 10.0, 20.0};
  for (int k = 0; k < 6; ++k) acc.Add(t[k], p[k]);
  const ShotMetrics m = acc.Finish();
  // The aim 30 is crossed between k = 2 (28) and k = 3 (32): halfway,
  // t_rise = (2 + 0.5) * 1 ms.
  EXPECT_NEAR(m.t_rise_ms, 2.5, 1e-12);
  // M = (32 - 30) / 30 * 100, absolute degC.
  EXPECT_NEAR(m.overshoot_pct, 200.0 / 30.0, 1e-12);
  // T_ratio over the samples from the crossing on: (32 + 31 + 29) / 3 / 30 * 100.
  EXPECT_NEAR(m.t_ratio_pct, 92.0 / 3.0 / 30.0 * 100.0, 1e-12);
  EXPECT_DOUBLE_EQ(m.peak_temperature_c, 32.0);
  EXPECT_DOUBLE_EQ(m.peak_power_mw, 120.0);
  // Energy = sum P Ts = 300 mW * 1 ms = 0.3 mJ.
  EXPECT_NEAR(m.energy_mj, 0.3, 1e-15);
  EXPECT_EQ(m.samples, 6);
}

TEST(ShotMetricsTest, InterpolationUsesTheSampleTime) {
  ShotMetricsAccumulator acc;
  acc.Begin(40.0, 0.5e-3);  // Ts = 0.5 ms
  acc.Add(20.0, 10.0);
  acc.Add(30.0, 10.0);
  acc.Add(38.0, 10.0);
  acc.Add(48.0, 10.0);  // crossed 20 % of the way from 38 to 48
  const ShotMetrics m = acc.Finish();
  EXPECT_NEAR(m.t_rise_ms, (2 + 0.2) * 0.5, 1e-12);
  EXPECT_NEAR(m.overshoot_pct, 8.0 / 40.0 * 100.0, 1e-12);
  EXPECT_NEAR(m.t_ratio_pct, 120.0, 1e-12);
  EXPECT_NEAR(m.energy_mj, 4 * 10.0 * 0.5e-3, 1e-15);
}

TEST(ShotMetricsTest, ExactHitCountsAsReached) {
  ShotMetricsAccumulator acc;
  acc.Begin(30.0, 1e-3);
  acc.Add(25.0, 0.0);
  acc.Add(30.0, 0.0);  // T == aim: reached at exactly k = 1
  acc.Add(29.0, 0.0);
  const ShotMetrics m = acc.Finish();
  EXPECT_NEAR(m.t_rise_ms, 1.0, 1e-12);
  EXPECT_NEAR(m.overshoot_pct, 0.0, 1e-12);
  EXPECT_NEAR(m.t_ratio_pct, 59.0 / 2.0 / 30.0 * 100.0, 1e-12);
}

TEST(ShotMetricsTest, AlreadyAboveAimAtLoopStart) {
  ShotMetricsAccumulator acc;
  acc.Begin(30.0, 1e-3);
  acc.Add(31.0, 0.0);
  acc.Add(30.0, 0.0);
  const ShotMetrics m = acc.Finish();
  EXPECT_EQ(m.t_rise_ms, 0.0);
  EXPECT_NEAR(m.t_ratio_pct, 30.5 / 30.0 * 100.0, 1e-12);
}

TEST(ShotMetricsTest, NeverReached) {
  ShotMetricsAccumulator acc;
  acc.Begin(50.0, 1e-3);
  acc.Add(20.0, 120.0);
  acc.Add(30.0, 120.0);
  acc.Add(40.0, 120.0);
  const ShotMetrics m = acc.Finish();
  EXPECT_TRUE(std::isnan(m.t_rise_ms));
  EXPECT_TRUE(std::isnan(m.t_ratio_pct));
  // M is still defined: negative, (40 - 50) / 50 * 100.
  EXPECT_NEAR(m.overshoot_pct, -20.0, 1e-12);
  EXPECT_DOUBLE_EQ(m.peak_temperature_c, 40.0);
  EXPECT_NEAR(m.energy_mj, 0.36, 1e-15);
  EXPECT_EQ(m.samples, 3);
}

TEST(ShotMetricsTest, NoSamples) {
  ShotMetricsAccumulator acc;
  acc.Begin(40.0, 1e-3);
  const ShotMetrics m = acc.Finish();
  EXPECT_EQ(m.samples, 0);
  EXPECT_TRUE(std::isnan(m.t_rise_ms));
  EXPECT_TRUE(std::isnan(m.overshoot_pct));
  EXPECT_TRUE(std::isnan(m.t_ratio_pct));
  EXPECT_TRUE(std::isnan(m.peak_temperature_c));
  EXPECT_EQ(m.energy_mj, 0.0);
  EXPECT_EQ(m.peak_power_mw, 0.0);
}

TEST(ShotMetricsTest, BeginStartsOver) {
  ShotMetricsAccumulator acc;
  acc.Begin(30.0, 1e-3);
  acc.Add(35.0, 100.0);
  acc.Begin(40.0, 1e-3);
  acc.Add(20.0, 5.0);
  acc.Add(42.0, 5.0);
  const ShotMetrics m = acc.Finish();
  EXPECT_EQ(m.samples, 2);
  EXPECT_NEAR(m.t_rise_ms, 20.0 / 22.0, 1e-12);
  EXPECT_DOUBLE_EQ(m.peak_temperature_c, 42.0);
  EXPECT_DOUBLE_EQ(m.peak_power_mw, 5.0);
  EXPECT_NEAR(m.energy_mj, 0.01, 1e-15);
}

TEST(ShotMetricsTest, OnlyTheFirstCrossingCounts) {
  ShotMetricsAccumulator acc;
  acc.Begin(30.0, 1e-3);
  acc.Add(29.0, 0.0);
  acc.Add(31.0, 0.0);  // first crossing at 0.5 ms
  acc.Add(28.0, 0.0);
  acc.Add(32.0, 0.0);
  const ShotMetrics m = acc.Finish();
  EXPECT_NEAR(m.t_rise_ms, 0.5, 1e-12);
  EXPECT_NEAR(m.t_ratio_pct, (31.0 + 28.0 + 32.0) / 3.0 / 30.0 * 100.0, 1e-12);
}

}  // namespace
}  // namespace retherm::engine
