// Tests of the thermal dose (cpp/include/retherm/engine/thermal_dose.h): the
// Arrhenius rate against the formula, the tissue temperature, the running
// integral, and the config's [dose] section.

#include "retherm/engine/thermal_dose.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

namespace retherm::engine {
namespace {

TEST(ThermalDoseTest, TheRateIsArrheniusWithSchlottsConstants) {
  const DoseConfig c;  // A = 3e44 1/s, E_a = 273 kJ/mol
  for (const double t_c : {37.0, 45.0, 50.0, 55.0, 63.0, 70.0}) {
    SCOPED_TRACE(t_c);
    const double direct = 3e44 * std::exp(-273e3 / (8.314462618 * (t_c + 273.15)));
    EXPECT_NEAR(ArrheniusRatePerS(c, t_c) / direct, 1.0, 1e-12);
  }
  // d ln(rate) / dT near 50 degC: E_a / (R T^2) = 0.31 per kelvin (the "about 0.3").
  const double slope = std::log(ArrheniusRatePerS(c, 50.5) / ArrheniusRatePerS(c, 49.5));
  EXPECT_NEAR(slope, 273e3 / (8.314462618 * 323.15 * 323.15), 1e-4);
  // No overflow, no NaN: far above and below.
  EXPECT_TRUE(std::isfinite(ArrheniusRatePerS(c, 2000.0)));
  EXPECT_EQ(ArrheniusRatePerS(c, -300.0), 0.0);
  EXPECT_EQ(ArrheniusRatePerS(c, std::numeric_limits<double>::quiet_NaN()), 0.0);
}

TEST(ThermalDoseTest, TissueTemperatureAppliesTheFactorAndOffset) {
  DoseConfig c;
  EXPECT_EQ(TissueTemperatureC(c, 50.0, 20.0), 50.0);  // identity by default
  c.tissue_rise_factor = 1.2;
  c.tissue_offset_c = -0.5;
  EXPECT_DOUBLE_EQ(TissueTemperatureC(c, 50.0, 20.0), 20.0 + 1.2 * 30.0 - 0.5);
}

TEST(ThermalDoseTest, TheIntegralOfAConstantTemperatureIsRateTimesTime) {
  const DoseConfig c;
  DoseAccumulator d;
  d.Begin(c, 20.0, 1e-3);
  for (int i = 0; i < 100; ++i) d.Add(55.0);
  EXPECT_NEAR(d.omega() / (ArrheniusRatePerS(c, 55.0) * 0.1), 1.0, 1e-12);
  EXPECT_NEAR(TimeToDoseMs(c, d.omega(), 55.0, 20.0), 100.0, 1e-9);
  // The trapezoid over a ramp; a NaN step holds the previous rate.
  d.Begin(c, 20.0, 1e-3);
  d.Add(50.0);
  d.Add(52.0);
  const double after_two = d.omega();
  EXPECT_NEAR(after_two,
              1e-3 * (ArrheniusRatePerS(c, 50.0) + 0.5 * (ArrheniusRatePerS(c, 50.0) + ArrheniusRatePerS(c, 52.0))),
              1e-15);
  d.Add(std::numeric_limits<double>::quiet_NaN());
  EXPECT_NEAR(d.omega() - after_two, 1e-3 * ArrheniusRatePerS(c, 52.0), 1e-15);
}

TEST(ThermalDoseTest, TheCalibrationSensitivityIsTheDoseWeightedLogDerivative) {
  DoseConfig c;
  const double gamma_c = 0.0043 / 0.0053;  // the paper's Grueneisen offset / slope, degC
  DoseAccumulator d;
  d.Begin(c, 20.0, 1e-3, gamma_c);
  EXPECT_EQ(d.CalibrationSensitivity(), 0.0);
  for (int i = 0; i < 50; ++i) d.Add(55.0);
  const double at55 = 273e3 / (8.314462618 * 328.15 * 328.15) * (gamma_c + 55.0);  // 17.0: 1 % of scale, 17 % dose
  EXPECT_NEAR(d.CalibrationSensitivity(), at55, 1e-9 * at55);
  // Against a finite difference: every temperature read low by eps (gamma_c + T) for a scale high by eps.
  const double eps = 1e-6;
  DoseAccumulator lo;
  lo.Begin(c, 20.0, 1e-3, gamma_c);
  for (int i = 0; i < 50; ++i) lo.Add(55.0 - eps * (gamma_c + 55.0));
  EXPECT_NEAR(std::log(d.omega() / lo.omega()) / eps, at55, 1e-3 * at55);
  // Over a course of temperatures, the dose-weighted mean: the hottest steps count most.
  d.Begin(c, 20.0, 1e-3, gamma_c);
  d.Add(40.0);
  d.Add(60.0);
  const double s40 = 273e3 / (8.314462618 * 313.15 * 313.15) * (gamma_c + 40.0);
  const double s60 = 273e3 / (8.314462618 * 333.15 * 333.15) * (gamma_c + 60.0);
  EXPECT_GT(d.CalibrationSensitivity(), 0.5 * (s40 + s60));
  EXPECT_LT(d.CalibrationSensitivity(), s60);
}

TEST(ThermalDoseTest, TheLeadAddsWhatTheSiteGetsUntilTheLaserGoesOff) {
  const DoseConfig c;
  DoseAccumulator held;
  held.Begin(c, 20.0, 1e-3);
  for (int i = 0; i < 50; ++i) held.Add(55.0);
  const double r55 = ArrheniusRatePerS(c, 55.0);
  EXPECT_NEAR(held.LeadDose(0.6e-3), r55 * 0.6e-3, 1e-15);  // held: the rate times the lead
  EXPECT_EQ(held.LeadDose(0.0), 0.0);
  EXPECT_EQ(held.Reached(held.omega() + 0.5 * r55 * 1e-3), held.Reached(held.omega() + 0.5 * r55 * 1e-3, 0.0));
  // a target 0.3 of a step's increment beyond the nearest-step rule: reached only with a lead that covers it
  const double target = held.omega() + 0.8 * r55 * 1e-3;
  EXPECT_FALSE(held.Reached(target));
  EXPECT_FALSE(held.Reached(target, 0.2e-3));
  EXPECT_TRUE(held.Reached(target, 0.4e-3));
  // rising 2 degC per ms: the lead's dose at the rate of the temperature extrapolated along the slope
  DoseAccumulator rising;
  rising.Begin(c, 20.0, 1e-3);
  for (int i = 0; i <= 10; ++i) rising.Add(50.0 + 0.2 * i);  // ends at 52 degC, 0.2 degC per ms
  EXPECT_NEAR(rising.LeadDose(1e-3), 0.5 * (ArrheniusRatePerS(c, 52.0) + ArrheniusRatePerS(c, 52.2)) * 1e-3, 1e-12);
  DoseAccumulator steep;  // 40 degC per ms: the extrapolation stops at kLeadExtrapolationMaxC
  steep.Begin(c, 20.0, 1e-3);
  steep.Add(20.0);
  steep.Add(60.0);
  EXPECT_NEAR(steep.LeadDose(1e-3), 0.5 * (ArrheniusRatePerS(c, 60.0) + ArrheniusRatePerS(c, 65.0)) * 1e-3, 1e-12);
}

TEST(ThermalDoseTest, ConstantsOutOfRangeAreRefusedNamingTheField) {
  DoseConfig c;
  c.arrhenius_a_per_s = 0.0;
  try {
    c.Validate();
    FAIL() << "accepted A = 0";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("dose.arrhenius_a_per_s"), std::string::npos) << e.what();
  }
  c = DoseConfig{};
  c.tissue_rise_factor = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(c.Validate(), std::invalid_argument);
}

}  // namespace
}  // namespace retherm::engine
