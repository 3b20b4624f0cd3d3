// Tests of the per-site OA calibration (cpp/include/retherm/oa/oa_calibration.h):
// with Gamma(T) = 0.0043 + 0.0053 T, samples A = k Gamma(T0) E at the known
// start temperature recover the scale k = mean(A/E) / Gamma(T0), and samples at
// other temperatures convert back exactly.

#include "retherm/oa/oa_calibration.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "retherm/oa/grueneisen.h"

namespace retherm::oa {
namespace {

using ::testing::HasSubstr;

constexpr double kScale = 1234.5;
constexpr double kT0 = 20.0;
// Pulse energies, uJ: varied on purpose (the calibration normalises by E).
constexpr double kEnergies[] = {0.8, 1.0, 1.2, 0.95, 1.05, 0.9, 1.1, 1.15, 0.85};

OaSample Sample(double amplitude, double energy_uj, std::int64_t seq = 0) {
  OaSample s;
  s.seq = seq;
  s.amplitude = amplitude;
  s.pulse_energy_uj = energy_uj;
  return s;
}

// A = k Gamma(T) E.
OaSample At(double temperature_c, double energy_uj) {
  const double gamma = 0.0043 + 0.0053 * temperature_c;
  return Sample(kScale * gamma * energy_uj, energy_uj);
}

TEST(GrueneisenTest, LinearModelAndInverse) {
  GrueneisenModel m;
  EXPECT_DOUBLE_EQ(m.offset, 0.0043);
  EXPECT_DOUBLE_EQ(m.slope_per_c, 0.0053);
  EXPECT_NEAR(m.Gamma(20.0), 0.1103, 1e-15);
  EXPECT_NEAR(m.Gamma(0.0), 0.0043, 1e-15);
  EXPECT_NEAR(m.TemperatureC(0.1103), 20.0, 1e-12);
  EXPECT_NEAR(m.TemperatureC(m.Gamma(47.3)), 47.3, 1e-12);
  EXPECT_NO_THROW(m.Validate());
  GrueneisenModel bad = m;
  bad.slope_per_c = 0.0;
  EXPECT_THROW(bad.Validate(), std::invalid_argument);
  bad = m;
  bad.offset = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(bad.Validate(), std::invalid_argument);
}

TEST(OaCalibrationTest, ACalibrationMayTakeMoreSamplesThanTheDefaultForItselfOnly) {
  OaCalibration cal(GrueneisenModel{}, 9, 0.2);
  cal.Begin(kT0, 20);  // a longer one (a dose-guided shot's)
  EXPECT_EQ(cal.samples_required(), 20);
  for (int i = 0; i < 19; ++i) ASSERT_EQ(cal.Add(At(kT0, 1.0)), CalibrationStatus::kCollecting) << i;
  EXPECT_EQ(cal.Add(At(kT0, 1.0)), CalibrationStatus::kComplete);
  EXPECT_NEAR(cal.scale(), kScale, 1e-9);
  cal.Begin(kT0);  // the next, on the constructor's 9
  EXPECT_EQ(cal.samples_required(), 9);
  cal.Begin(kT0, 100000);  // clamped to the range
  EXPECT_EQ(cal.samples_required(), OaCalibration::kSamplesMax);
  cal.Begin(kT0, 0);
  EXPECT_EQ(cal.samples_required(), OaCalibration::kSamplesMin);
  EXPECT_THROW(OaCalibration(GrueneisenModel{}, OaCalibration::kSamplesMax + 1, 0.2), std::invalid_argument);
  EXPECT_NO_THROW(OaCalibration(GrueneisenModel{}, OaCalibration::kSamplesMax, 0.2));
}

TEST(OaCalibrationTest, NineSamplesAtTwentyDegreesRecoverTheScale) {
  OaCalibration cal(GrueneisenModel{}, 9, 0.2);
  cal.Begin(kT0);
  EXPECT_FALSE(cal.complete());
  for (int i = 0; i < 8; ++i) {
    EXPECT_EQ(cal.Add(At(kT0, kEnergies[i])), CalibrationStatus::kCollecting) << "sample " << i;
    EXPECT_EQ(cal.count(), i + 1);
    EXPECT_FALSE(cal.complete());
  }
  EXPECT_EQ(cal.Add(At(kT0, kEnergies[8])), CalibrationStatus::kComplete);
  EXPECT_TRUE(cal.complete());
  EXPECT_EQ(cal.count(), 9);
  EXPECT_EQ(cal.samples_required(), 9);
  EXPECT_DOUBLE_EQ(cal.start_temperature_c(), kT0);
  EXPECT_NEAR(cal.scale(), kScale, 1e-9);
  EXPECT_NEAR(cal.relative_spread(), 0.0, 1e-7);
  // The start temperature reads back.
  EXPECT_NEAR(cal.TemperatureC(At(kT0, 1.0)), kT0, 1e-10);
  // Further samples do not change a complete calibration.
  EXPECT_EQ(cal.Add(Sample(1.0, 1.0)), CalibrationStatus::kComplete);
  EXPECT_NEAR(cal.scale(), kScale, 1e-9);
  EXPECT_EQ(cal.count(), 9);
}

TEST(OaCalibrationTest, ConvertsOtherTemperaturesBackExactly) {
  OaCalibration cal(GrueneisenModel{}, 9, 0.2);
  cal.Begin(kT0);
  for (double e : kEnergies) (void)cal.Add(At(kT0, e));
  ASSERT_TRUE(cal.complete());
  const double temps[] = {20.0, 25.0, 30.0, 37.5, 44.0, 50.0, 63.2, 70.0, 15.0};
  const double energies[] = {1.0, 0.5, 2.0, 0.77, 1.3, 3.0, 0.25, 1.0, 1.1};
  for (int i = 0; i < 9; ++i) {
    EXPECT_NEAR(cal.TemperatureC(At(temps[i], energies[i])), temps[i], 1e-9)
        << "T = " << temps[i] << ", E = " << energies[i];
  }
}

TEST(OaCalibrationTest, ScaleIsMeanOfNormalisedAmplitudesOverGamma) {
  // Slightly scattered amplitudes per uJ: 100, 102, 98 -> mean 100; Gamma(30) = 0.1633.
  OaCalibration cal(GrueneisenModel{}, 3, 0.2);
  cal.Begin(30.0);
  EXPECT_EQ(cal.Add(Sample(200.0, 2.0)), CalibrationStatus::kCollecting);
  EXPECT_EQ(cal.Add(Sample(51.0, 0.5)), CalibrationStatus::kCollecting);
  EXPECT_EQ(cal.Add(Sample(98.0, 1.0)), CalibrationStatus::kComplete);
  EXPECT_NEAR(cal.scale(), 100.0 / 0.1633, 1e-9);
  // std of (100, 102, 98) with n - 1 is 2; spread = 2 / 100.
  EXPECT_NEAR(cal.relative_spread(), 0.02, 1e-12);
}

TEST(OaCalibrationTest, InvalidSamplesAreRefusedAndNotCounted) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  OaCalibration cal(GrueneisenModel{}, 9, 0.2);
  cal.Begin(kT0);
  (void)cal.Add(At(kT0, 1.0));
  EXPECT_EQ(cal.Add(Sample(nan, 1.0)), CalibrationStatus::kInvalidSample);
  EXPECT_EQ(cal.Add(Sample(inf, 1.0)), CalibrationStatus::kInvalidSample);
  EXPECT_EQ(cal.Add(Sample(100.0, 0.0)), CalibrationStatus::kInvalidSample);
  EXPECT_EQ(cal.Add(Sample(100.0, -1.0)), CalibrationStatus::kInvalidSample);
  EXPECT_EQ(cal.Add(Sample(100.0, nan)), CalibrationStatus::kInvalidSample);
  EXPECT_EQ(cal.Add(Sample(100.0, inf)), CalibrationStatus::kInvalidSample);
  EXPECT_EQ(cal.count(), 1);
  // The calibration still completes on valid samples, unaffected.
  for (int i = 1; i < 9; ++i) (void)cal.Add(At(kT0, kEnergies[i]));
  EXPECT_TRUE(cal.complete());
  EXPECT_NEAR(cal.scale(), kScale, 1e-9);
}

TEST(OaCalibrationTest, TemperatureOfInvalidSampleOrBeforeCompletionIsNaN) {
  OaCalibration cal(GrueneisenModel{}, 9, 0.2);
  cal.Begin(kT0);
  EXPECT_TRUE(std::isnan(cal.TemperatureC(At(kT0, 1.0))));  // not complete
  for (double e : kEnergies) (void)cal.Add(At(kT0, e));
  EXPECT_TRUE(std::isnan(cal.TemperatureC(Sample(std::numeric_limits<double>::quiet_NaN(), 1.0))));
  EXPECT_TRUE(std::isnan(cal.TemperatureC(Sample(100.0, 0.0))));
  EXPECT_TRUE(std::isnan(cal.TemperatureC(Sample(100.0, -2.0))));
}

TEST(OaCalibrationTest, TooScatteredSamples) {
  OaCalibration cal(GrueneisenModel{}, 9, 0.2);
  cal.Begin(kT0);
  // Normalised amplitudes alternating 50 and 150: mean ~ 94, std ~ 53.
  CalibrationStatus st = CalibrationStatus::kCollecting;
  for (int i = 0; i < 9; ++i) st = cal.Add(Sample(i % 2 ? 150.0 : 50.0, 1.0));
  EXPECT_EQ(st, CalibrationStatus::kTooScattered);
  EXPECT_FALSE(cal.complete());
  EXPECT_GT(cal.relative_spread(), 0.2);
  // mean = (5*50 + 4*150)/9 = 850/9, var = sum (s - mean)^2 / 8.
  const double mean = 850.0 / 9.0;
  const double var = (5 * (50 - mean) * (50 - mean) + 4 * (150 - mean) * (150 - mean)) / 8.0;
  EXPECT_NEAR(cal.relative_spread(), std::sqrt(var) / mean, 1e-12);
}

TEST(OaCalibrationTest, SpreadJustBelowTheLimitCompletes) {
  // 9 samples: 4 at 100 (1 - d), 4 at 100 (1 + d), 1 at 100: mean 100,
  // std = 100 d sqrt(8/8) = 100 d, so the spread is d.
  OaCalibration cal(GrueneisenModel{}, 9, 0.2);
  cal.Begin(kT0);
  const double d = 0.19;
  CalibrationStatus st = CalibrationStatus::kCollecting;
  for (int i = 0; i < 4; ++i) {
    st = cal.Add(Sample(100.0 * (1 - d), 1.0));
    st = cal.Add(Sample(100.0 * (1 + d), 1.0));
  }
  st = cal.Add(Sample(100.0, 1.0));
  EXPECT_EQ(st, CalibrationStatus::kComplete);
  EXPECT_NEAR(cal.relative_spread(), d, 1e-12);
}

TEST(OaCalibrationTest, NonPositiveMean) {
  OaCalibration cal(GrueneisenModel{}, 3, 0.2);
  cal.Begin(kT0);
  CalibrationStatus st = CalibrationStatus::kCollecting;
  for (int i = 0; i < 3; ++i) st = cal.Add(Sample(-100.0, 1.0));
  EXPECT_EQ(st, CalibrationStatus::kNonPositive);
  EXPECT_FALSE(cal.complete());
}

TEST(OaCalibrationTest, BeginStartsOver) {
  OaCalibration cal(GrueneisenModel{}, 9, 0.2);
  cal.Begin(kT0);
  for (double e : kEnergies) (void)cal.Add(At(kT0, e));
  ASSERT_TRUE(cal.complete());
  cal.Begin(30.0);
  EXPECT_FALSE(cal.complete());
  EXPECT_EQ(cal.count(), 0);
  EXPECT_DOUBLE_EQ(cal.start_temperature_c(), 30.0);
  for (double e : kEnergies) (void)cal.Add(At(30.0, e));
  EXPECT_TRUE(cal.complete());
  EXPECT_NEAR(cal.scale(), kScale, 1e-9);
  EXPECT_NEAR(cal.TemperatureC(At(41.0, 0.7)), 41.0, 1e-9);
}

TEST(OaCalibrationTest, ConstructorValidation) {
  try {
    OaCalibration cal(GrueneisenModel{}, 0, 0.2);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("calibration.samples"));
  }
  try {
    OaCalibration cal(GrueneisenModel{}, 301, 0.2);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("calibration.samples"));
  }
  try {
    OaCalibration cal(GrueneisenModel{}, 9, 0.0);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("calibration.max_relative_spread"));
  }
  GrueneisenModel bad;
  bad.slope_per_c = -0.0053;
  try {
    OaCalibration cal(bad, 9, 0.2);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("calibration.grueneisen_slope_per_c"));
  }
}

TEST(OaCalibrationTest, StatusNames) {
  EXPECT_STREQ(ToString(CalibrationStatus::kCollecting), "collecting");
  EXPECT_STREQ(ToString(CalibrationStatus::kComplete), "complete");
  EXPECT_THAT(ToString(CalibrationStatus::kInvalidSample), HasSubstr("invalid sample"));
  EXPECT_THAT(ToString(CalibrationStatus::kTooScattered), HasSubstr("too scattered"));
  EXPECT_THAT(ToString(CalibrationStatus::kNonPositive), HasSubstr("<= 0"));
}

}  // namespace
}  // namespace retherm::oa
