// Tests of the discrete PID (cpp/include/retherm/control/pid.h): its difference
// equations for the three integrators against values computed by hand (exact
// rational arithmetic, printed to 17 digits), both anti-windup modes, the
// clamp, non-finite errors and the validation messages.

#include "retherm/control/pid.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>

namespace retherm::control {
namespace {

using ::testing::HasSubstr;

// The paper's gains (Sec. 3): Kp = 2.0673 mW/degC, Ti = 9.1690e-5 min,
// Td = -8.3629e-6 min, Ts = 1 ms.
constexpr double kKp = 2.0673;
constexpr double kTi = 5.5014e-3;
constexpr double kTd = -5.01774e-4;
constexpr double kTs = 1e-3;
// ki = Kp Ts / Ti and kd = Kp Td / Ts, by hand.
constexpr double kKi = 0.37577707492638235;
constexpr double kKd = -1.0373173902;
constexpr double kTol = 1e-12;

PidConfig PaperConfig(IntegratorForm form, AntiWindup aw = AntiWindup::kIntegralSumCorrection) {
  PidConfig c;
  c.kp_mw_per_c = kKp;
  c.ti_s = kTi;
  c.td_s = kTd;
  c.ts_s = kTs;
  c.integrator = form;
  c.derivative = DerivativeForm::kBackwardDifference;
  c.anti_windup = aw;
  c.u_min_mw = 0.0;
  c.u_max_mw = 120.0;
  return c;
}

struct Expected {
  double p, i, d, v;
};

// The error sequence e = 1, 3, 2, 2.5 degC; none of the outputs saturates.
constexpr double kErrors[] = {1.0, 3.0, 2.0, 2.5};

void ExpectSequence(IntegratorForm form, const Expected (&expected)[4]) {
  for (AntiWindup aw : {AntiWindup::kNone, AntiWindup::kIntegralSumCorrection}) {
    Pid pid(PaperConfig(form, aw));
    for (int k = 0; k < 4; ++k) {
      SCOPED_TRACE("k = " + std::to_string(k) + ", anti-windup " + ToString(aw));
      const PidOutput out = pid.Step(kErrors[k]);
      EXPECT_NEAR(out.p_mw, expected[k].p, kTol);
      EXPECT_NEAR(out.i_mw, expected[k].i, kTol);
      EXPECT_NEAR(out.d_mw, expected[k].d, kTol);
      EXPECT_NEAR(out.unclamped_mw, expected[k].v, kTol);
      EXPECT_NEAR(out.u_mw, expected[k].v, kTol);
      EXPECT_FALSE(out.saturated);
      EXPECT_NEAR(pid.integral_mw(), expected[k].i, kTol);
      EXPECT_EQ(pid.previous_error_c(), kErrors[k]);
    }
  }
}

TEST(PidTest, GainsOfThePaper) {
  Pid pid(PaperConfig(IntegratorForm::kTrapezoidal));
  // The first step of a unit error: p = Kp, i = ki/2, d = kd.
  const PidOutput out = pid.Step(1.0);
  EXPECT_NEAR(out.p_mw, kKp, kTol);
  EXPECT_NEAR(out.i_mw, 0.5 * kKi, kTol);
  EXPECT_NEAR(out.d_mw, kKd, kTol);
  EXPECT_NEAR(kKi, kKp * kTs / kTi, kTol);
  EXPECT_NEAR(kKd, kKp * kTd / kTs, kTol);
}

TEST(PidTest, TrapezoidalDifferenceEquations) {
  // u_i(k) = u_i(k-1) + ki/2 (e(k) + e(k-1)):
  //   i = ki/2, 5 ki/2, 5 ki, 7.25 ki;  d = kd (e(k) - e(k-1)) = kd, 2 kd, -kd, kd/2.
  const Expected e[4] = {
      {2.0673, 0.18788853746319117, -1.0373173902, 1.2178711472631911},
      {6.2019, 0.93944268731595593, -2.0746347804, 5.0667079069159557},
      {4.1346, 1.8788853746319119, 1.0373173902, 7.0508027648319116},
      {5.16825, 2.7243837932162722, -0.5186586951, 7.3739750981162722},
  };
  ExpectSequence(IntegratorForm::kTrapezoidal, e);
}

TEST(PidTest, ForwardEulerDifferenceEquations) {
  // u_i(k) = u_i(k-1) + ki e(k-1): i = 0, ki, 4 ki, 6 ki.
  const Expected e[4] = {
      {2.0673, 0.0, -1.0373173902, 1.0299826098},
      {6.2019, 0.37577707492638235, -2.0746347804, 4.5030422945263826},
      {4.1346, 1.5031082997055294, 1.0373173902, 6.6750256899055298},
      {5.16825, 2.2546624495582943, -0.5186586951, 6.9042537544582938},
  };
  ExpectSequence(IntegratorForm::kForwardEuler, e);
}

TEST(PidTest, BackwardEulerDifferenceEquations) {
  // u_i(k) = u_i(k-1) + ki e(k): i = ki, 4 ki, 6 ki, 8.5 ki.
  const Expected e[4] = {
      {2.0673, 0.37577707492638235, -1.0373173902, 1.4057596847263825},
      {6.2019, 1.5031082997055294, -2.0746347804, 5.6303735193055298},
      {4.1346, 2.2546624495582943, 1.0373173902, 7.4265798397582943},
      {5.16825, 3.1941051368742501, -0.5186586951, 7.8436964417742505},
  };
  ExpectSequence(IntegratorForm::kBackwardEuler, e);
}

TEST(PidTest, ResetClearsHistoryAndIntegral) {
  Pid pid(PaperConfig(IntegratorForm::kTrapezoidal));
  (void)pid.Step(3.0);
  (void)pid.Step(2.0);
  pid.Reset();
  EXPECT_EQ(pid.integral_mw(), 0.0);
  EXPECT_EQ(pid.previous_error_c(), 0.0);
  const PidOutput out = pid.Step(1.0);  // as the very first step
  EXPECT_NEAR(out.i_mw, 0.18788853746319117, kTol);
  EXPECT_NEAR(out.d_mw, -1.0373173902, kTol);
}

TEST(PidTest, IntegralSumCorrectionAtUpperLimit) {
  Pid pid(PaperConfig(IntegratorForm::kTrapezoidal, AntiWindup::kIntegralSumCorrection));
  // e = 100: p = 206.73 > 120, so i is reset to 120 - 206.73 = -86.73 (the
  // trapezoidal increment 50 ki is discarded); d = 100 kd is not considered
  // by the correction: v = 120 + 100 kd = 16.26826098, within the limits.
  PidOutput out = pid.Step(100.0);
  EXPECT_NEAR(out.p_mw, 206.73, 1e-11);
  EXPECT_NEAR(out.i_mw, -86.73, 1e-11);
  EXPECT_NEAR(out.p_mw + out.i_mw, 120.0, kTol);
  EXPECT_NEAR(out.d_mw, -103.73173902, 1e-11);
  EXPECT_NEAR(out.u_mw, 16.26826098, 1e-11);
  EXPECT_FALSE(out.saturated);
  EXPECT_NEAR(pid.integral_mw(), -86.73, 1e-11);

  // e = 100 again: i = -86.73 + 100 ki = -49.152292507361765 gives p + i =
  // 157.58 > 120, so i = -86.73 again; d = 0, u = 120, saturated.
  out = pid.Step(100.0);
  EXPECT_NEAR(out.i_mw, -86.73, 1e-11);
  EXPECT_NEAR(out.d_mw, 0.0, kTol);
  EXPECT_NEAR(out.unclamped_mw, 120.0, 1e-11);
  EXPECT_NEAR(out.u_mw, 120.0, 1e-11);

  // e = 10: i = -86.73 + 55 ki = -66.062260879048971, p + i = -45.389...
  // < 0, so i = 0 - 20.673 = -20.673; d = -90 kd = 93.358565118.
  out = pid.Step(10.0);
  EXPECT_NEAR(out.p_mw, 20.673, 1e-12);
  EXPECT_NEAR(out.i_mw, -20.673, 1e-11);
  EXPECT_NEAR(out.d_mw, 93.358565118, 1e-10);
  EXPECT_NEAR(out.u_mw, 93.358565118, 1e-10);
}

TEST(PidTest, IntegralSumCorrectionAtLowerLimitZero) {
  Pid pid(PaperConfig(IntegratorForm::kTrapezoidal, AntiWindup::kIntegralSumCorrection));
  // e = -10: p = -20.673, i = -5 ki, p + i < 0 = u_min, so i = 20.673.
  // d = -10 kd = 10.373173902 (negative Td): v = 10.373173902.
  const PidOutput out = pid.Step(-10.0);
  EXPECT_NEAR(out.p_mw, -20.673, kTol);
  EXPECT_NEAR(out.i_mw, 20.673, kTol);
  EXPECT_NEAR(out.p_mw + out.i_mw, 0.0, kTol);
  EXPECT_NEAR(out.d_mw, 10.373173902, 1e-11);
  EXPECT_NEAR(out.u_mw, 10.373173902, 1e-11);
  EXPECT_NEAR(pid.integral_mw(), 20.673, kTol);
}

TEST(PidTest, IntegralSumCorrectionAtNonZeroLowerLimit) {
  PidConfig c = PaperConfig(IntegratorForm::kBackwardEuler, AntiWindup::kIntegralSumCorrection);
  c.u_min_mw = 5.0;
  c.td_s = 0.0;
  Pid pid(c);
  // e = 1: p = 2.0673, i = ki = 0.3757..., p + i = 2.443 < 5: i = 5 - 2.0673.
  const PidOutput out = pid.Step(1.0);
  EXPECT_NEAR(out.i_mw, 2.9327, kTol);
  EXPECT_NEAR(out.u_mw, 5.0, kTol);
  EXPECT_FALSE(out.saturated);
}

TEST(PidTest, BackCalculationFeedsBackThePreviousSaturation) {
  PidConfig c = PaperConfig(IntegratorForm::kTrapezoidal, AntiWindup::kBackCalculation);
  c.tt_s = 2e-3;  // Ts/Tt = 0.5
  Pid pid(c);
  // k = 0, e = 100: p = 206.73, i = 50 ki, d = 100 kd;
  // v0 = 206.73 + 18.788853746319117 - 103.73173902 = 121.78711472631912, u0 = 120.
  PidOutput out = pid.Step(100.0);
  const double v0 = 121.78711472631912;
  EXPECT_NEAR(out.i_mw, 18.788853746319117, 1e-11);
  EXPECT_NEAR(out.unclamped_mw, v0, 1e-11);
  EXPECT_NEAR(out.u_mw, 120.0, kTol);
  EXPECT_TRUE(out.saturated);
  // k = 1, e = 100: i = i0 + 100 ki + 0.5 (u0 - v0)
  //                   = 18.788853746319117 + 37.577707492638235 - 0.89355736315956
  //                   = 55.473003875797794.
  out = pid.Step(100.0);
  EXPECT_NEAR(out.i_mw, 55.473003875797794, 1e-11);
  const double v1 = 206.73 + 55.473003875797794;
  EXPECT_NEAR(out.unclamped_mw, v1, 1e-11);
  EXPECT_NEAR(out.u_mw, 120.0, kTol);
  // k = 2, e = 0: i = i1 + 50 ki + 0.5 (120 - v1); p = 0, d = -100 kd.
  out = pid.Step(0.0);
  const double i2 = 55.473003875797794 + 18.788853746319117 + 0.5 * (120.0 - v1);
  EXPECT_NEAR(out.i_mw, i2, 1e-11);
  EXPECT_NEAR(out.d_mw, 103.73173902, 1e-11);
  EXPECT_NEAR(out.unclamped_mw, i2 + 103.73173902, 1e-11);
}

TEST(PidTest, BackCalculationWithoutSaturationIsPlainPid) {
  PidConfig c = PaperConfig(IntegratorForm::kTrapezoidal, AntiWindup::kBackCalculation);
  c.tt_s = 2e-3;
  Pid pid(c);
  const double expected_i[] = {0.18788853746319117, 0.93944268731595593, 1.8788853746319119, 2.7243837932162722};
  for (int k = 0; k < 4; ++k) {
    const PidOutput out = pid.Step(kErrors[k]);
    EXPECT_NEAR(out.i_mw, expected_i[k], kTol) << "k = " << k;
  }
}

TEST(PidTest, NoAntiWindupKeepsIntegratingWhileClamped) {
  Pid pid(PaperConfig(IntegratorForm::kTrapezoidal, AntiWindup::kNone));
  // With e = 100 for N steps the trapezoidal integral is 100 ki (N - 1/2).
  PidOutput out;
  for (int n = 1; n <= 50; ++n) {
    out = pid.Step(100.0);
    EXPECT_NEAR(out.i_mw, 100.0 * kKi * (n - 0.5), 1e-10) << "n = " << n;
    EXPECT_EQ(out.u_mw, 120.0);
    EXPECT_TRUE(out.saturated);
  }
  EXPECT_GT(pid.integral_mw(), 1800.0);  // wound up
  // The wound-up integral keeps the output at the limit for a negative error.
  out = pid.Step(-100.0);
  EXPECT_EQ(out.u_mw, 120.0);
}

TEST(PidTest, OutputAlwaysWithinLimitsForRandomLargeErrors) {
  std::mt19937_64 rng(20240611);
  std::uniform_real_distribution<double> big(-1e4, 1e4);
  for (IntegratorForm form :
       {IntegratorForm::kTrapezoidal, IntegratorForm::kForwardEuler, IntegratorForm::kBackwardEuler}) {
    for (AntiWindup aw : {AntiWindup::kNone, AntiWindup::kIntegralSumCorrection, AntiWindup::kBackCalculation}) {
      PidConfig c = PaperConfig(form, aw);
      c.tt_s = 5e-3;
      c.u_min_mw = 2.0;
      c.u_max_mw = 100.0;
      Pid pid(c);
      for (int k = 0; k < 2000; ++k) {
        const PidOutput out = pid.Step(big(rng));
        ASSERT_GE(out.u_mw, 2.0);
        ASSERT_LE(out.u_mw, 100.0);
        ASSERT_EQ(out.saturated, out.u_mw != out.unclamped_mw);
      }
    }
  }
}

TEST(PidTest, NonFiniteErrorGivesLowerLimitAndKeepsState) {
  for (double bad : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
                     -std::numeric_limits<double>::infinity()}) {
    PidConfig c = PaperConfig(IntegratorForm::kTrapezoidal);
    c.u_min_mw = 3.0;
    Pid pid(c);
    // e = 1: p + i = Kp + ki/2 < 3 = u_min, so i = 3 - Kp = 0.9327.
    (void)pid.Step(1.0);
    const double i_before = pid.integral_mw();
    EXPECT_NEAR(i_before, 0.9327, kTol);
    const PidOutput out = pid.Step(bad);
    EXPECT_EQ(out.u_mw, 3.0);
    EXPECT_TRUE(std::isfinite(out.unclamped_mw));
    EXPECT_EQ(pid.integral_mw(), i_before);
    EXPECT_EQ(pid.previous_error_c(), 1.0);
    // The next finite step continues from the state before the bad sample:
    // i = 0.9327 + ki/2 (3 + 1) = 1.6842541498527647, d = kd (3 - 1).
    const PidOutput next = pid.Step(3.0);
    EXPECT_NEAR(next.i_mw, 1.6842541498527647, kTol);
    EXPECT_NEAR(next.d_mw, -2.0746347804, kTol);
  }
}

TEST(PidTest, NonFiniteErrorKeepsBackCalculationState) {
  PidConfig c = PaperConfig(IntegratorForm::kTrapezoidal, AntiWindup::kBackCalculation);
  c.tt_s = 2e-3;
  Pid a(c), b(c);
  (void)a.Step(100.0);
  (void)b.Step(100.0);
  (void)b.Step(std::numeric_limits<double>::quiet_NaN());
  EXPECT_NEAR(a.Step(100.0).i_mw, b.Step(100.0).i_mw, kTol);
}

void ExpectInvalid(const PidConfig& c, const std::string& field) {
  try {
    Pid pid(c);
    ADD_FAILURE() << "no exception for " << field;
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr(field));
  }
}

TEST(PidTest, ValidationErrorsNameTheField) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  PidConfig c = PaperConfig(IntegratorForm::kTrapezoidal);
  EXPECT_NO_THROW(Pid{c});

  PidConfig bad = c;
  bad.kp_mw_per_c = 0.0;
  ExpectInvalid(bad, "pid.kp_mw_per_c");
  bad.kp_mw_per_c = -2.0;
  ExpectInvalid(bad, "pid.kp_mw_per_c");
  bad.kp_mw_per_c = nan;
  ExpectInvalid(bad, "pid.kp_mw_per_c");

  bad = c;
  bad.ti_s = 0.0;
  ExpectInvalid(bad, "pid.ti_s");
  bad.ti_s = -1e-3;
  ExpectInvalid(bad, "pid.ti_s");
  bad.ti_s = inf;
  ExpectInvalid(bad, "pid.ti_s");

  bad = c;
  bad.td_s = nan;
  ExpectInvalid(bad, "pid.td_s");

  bad = c;
  bad.ts_s = nan;
  ExpectInvalid(bad, "ts_s");
  bad.ts_s = 0.0;
  ExpectInvalid(bad, "ts_s");

  bad = c;
  bad.u_max_mw = bad.u_min_mw;
  ExpectInvalid(bad, "pid.u_max_mw");
  bad.u_min_mw = 50.0;
  bad.u_max_mw = 40.0;
  ExpectInvalid(bad, "pid.u_max_mw");
  bad = c;
  bad.u_max_mw = inf;
  ExpectInvalid(bad, "pid.u_max_mw");
  bad = c;
  bad.u_min_mw = nan;
  ExpectInvalid(bad, "pid.u_min_mw");
  bad.u_min_mw = -2e4;
  ExpectInvalid(bad, "pid.u_min_mw");

  bad = c;
  bad.anti_windup = AntiWindup::kBackCalculation;
  bad.tt_s = 0.5e-3;  // < ts_s
  ExpectInvalid(bad, "pid.tt_s");
  bad.tt_s = 0.0;
  ExpectInvalid(bad, "pid.tt_s");
  bad.tt_s = nan;
  ExpectInvalid(bad, "pid.tt_s");
  bad.tt_s = 1e-3;  // == ts_s is allowed
  EXPECT_NO_THROW(Pid{bad});

  // tt_s is not looked at without back-calculation.
  bad = c;
  bad.tt_s = 0.0;
  EXPECT_NO_THROW(Pid{bad});
}

TEST(PidTest, ValidationMessageGivesValueAndRange) {
  PidConfig c = PaperConfig(IntegratorForm::kTrapezoidal);
  c.ti_s = -0.25;
  try {
    Pid pid(c);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("pid.ti_s = -0.25"));
    EXPECT_THAT(e.what(), HasSubstr("(0, 1000]"));
  }
}

TEST(PidTest, EnumNames) {
  EXPECT_STREQ(ToString(IntegratorForm::kTrapezoidal), "trapezoidal");
  EXPECT_STREQ(ToString(IntegratorForm::kForwardEuler), "forward_euler");
  EXPECT_STREQ(ToString(IntegratorForm::kBackwardEuler), "backward_euler");
  EXPECT_STREQ(ToString(DerivativeForm::kBackwardDifference), "backward_difference");
  EXPECT_STREQ(ToString(AntiWindup::kNone), "none");
  EXPECT_STREQ(ToString(AntiWindup::kIntegralSumCorrection), "integral_sum_correction");
  EXPECT_STREQ(ToString(AntiWindup::kBackCalculation), "back_calculation");
}

}  // namespace
}  // namespace retherm::control
