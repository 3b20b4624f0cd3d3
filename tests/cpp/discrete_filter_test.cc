// Tests of DiscreteFilter (cpp/include/retherm/control/discrete_filter.h)
// against the paper's reference prefilter
//   W_R(z) = (0.0089 z + 0.0083) / (z^2 - 1.7770 z + 0.7943),
// whose difference equation is
//   y(k) = 1.7770 y(k-1) - 0.7943 y(k-2) + 0.0089 u(k-1) + 0.0083 u(k-2).

#include "retherm/control/discrete_filter.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace retherm::control {
namespace {

using ::testing::HasSubstr;

const std::vector<double> kNum{0.0089, 0.0083};
const std::vector<double> kDen{1.0, -1.7770, 0.7943};

TEST(DiscreteFilterTest, UnitStepOfWrByHand) {
  DiscreteFilter f(kNum, kDen);
  EXPECT_EQ(f.order(), 2);
  // Run by hand (exact rational arithmetic):
  //   y0 = 0
  //   y1 = 0.0089
  //   y2 = 1.777 * 0.0089 + 0.0089 + 0.0083 = 0.0330153
  //   y3 = 1.777 * 0.0330153 - 0.7943 * 0.0089 + 0.0172 = 0.0687989181
  //   y4 = 1.777 * 0.0687989181 - 0.7943 * 0.0330153 + 0.0172 = 0.1132316246737
  const double expected[] = {0.0, 0.0089, 0.0330153, 0.0687989181, 0.1132316246737};
  for (int k = 0; k < 5; ++k) EXPECT_NEAR(f.Step(1.0), expected[k], 1e-15) << "k = " << k;
}

TEST(DiscreteFilterTest, MatchesDirectFormOneOnAnArbitraryInput) {
  DiscreteFilter f(kNum, kDen);
  const double u[] = {1.0, -2.0, 0.5, 3.0, 3.0, 0.0, -1.25, 7.0, 2.0, 0.0};
  double y1 = 0.0, y2 = 0.0, u1 = 0.0, u2 = 0.0;
  for (double uk : u) {
    const double y = 1.7770 * y1 - 0.7943 * y2 + 0.0089 * u1 + 0.0083 * u2;
    EXPECT_NEAR(f.Step(uk), y, 1e-14);
    y2 = y1;
    y1 = y;
    u2 = u1;
    u1 = uk;
  }
}

TEST(DiscreteFilterTest, DcGainOfWr) {
  DiscreteFilter f(kNum, kDen);
  const double exact = (0.0089 + 0.0083) / (1.0 - 1.7770 + 0.7943);  // 0.0172 / 0.0173
  EXPECT_NEAR(f.DcGain(), exact, 1e-12);
  EXPECT_NEAR(f.DcGain(), 0.9942196531791907, 1e-12);
  EXPECT_NEAR(f.DcGain(), 0.9942, 1e-4);
  // The step response settles there.
  double y = 0.0;
  for (int k = 0; k < 2000; ++k) y = f.Step(1.0);
  EXPECT_NEAR(y, exact, 1e-9);
}

TEST(DiscreteFilterTest, Stability) {
  EXPECT_TRUE(DiscreteFilter(kNum, kDen).IsStable());  // |p|^2 = 0.7943
  EXPECT_TRUE(DiscreteFilter().IsStable());
  EXPECT_TRUE(DiscreteFilter({1.0}, {1.0, -0.5}).IsStable());
  EXPECT_FALSE(DiscreteFilter({1.0}, {1.0, -1.0}).IsStable());             // pole at z = 1
  EXPECT_FALSE(DiscreteFilter({1.0}, {1.0, 1.0}).IsStable());              // pole at z = -1
  EXPECT_FALSE(DiscreteFilter({1.0}, {1.0, -2.1, 1.1}).IsStable());        // poles 1 and 1.1
  EXPECT_FALSE(DiscreteFilter({1.0}, {1.0, 0.0, 1.0}).IsStable());         // poles +-j
  EXPECT_FALSE(DiscreteFilter({1.0}, {1.0, -1.7770, 1.0201}).IsStable());  // |p| = 1.01
  EXPECT_TRUE(DiscreteFilter({1.0}, {2.0, -1.0}).IsStable());              // pole 0.5 after normalising
}

TEST(DiscreteFilterTest, ResetToSteadyStateHoldsTheOutput) {
  DiscreteFilter f(kNum, kDen);
  f.ResetToSteadyState(10.0);
  const double y_ss = 10.0 * 0.0172 / 0.0173;
  for (int k = 0; k < 50; ++k) EXPECT_NEAR(f.Step(10.0), y_ss, 1e-12) << "k = " << k;
}

TEST(DiscreteFilterTest, ResetToSteadyStateThenStepChange) {
  // From the steady state for u = 2 a step to u = 3 behaves like the zero-state
  // step response of height 1 on top of the steady output.
  DiscreteFilter f(kNum, kDen);
  DiscreteFilter g(kNum, kDen);
  f.ResetToSteadyState(2.0);
  const double y_ss = 2.0 * f.DcGain();
  for (int k = 0; k < 20; ++k) EXPECT_NEAR(f.Step(3.0), y_ss + g.Step(1.0), 1e-12);
}

TEST(DiscreteFilterTest, ResetToSteadyStateRefusesPoleAtOne) {
  DiscreteFilter f({1.0}, {1.0, -1.0});
  EXPECT_THROW(f.ResetToSteadyState(1.0), std::invalid_argument);
}

TEST(DiscreteFilterTest, ResetZeroesTheState) {
  DiscreteFilter f(kNum, kDen);
  for (int k = 0; k < 10; ++k) (void)f.Step(5.0);
  f.Reset();
  EXPECT_EQ(f.Step(1.0), 0.0);
  EXPECT_NEAR(f.Step(1.0), 0.0089, 1e-15);
}

TEST(DiscreteFilterTest, ShorterNumeratorIsPaddedOnTheLeft) {
  // 1 / (z - 0.5): y(k) = 0.5 y(k-1) + u(k-1): one sample of delay.
  DiscreteFilter delayed({1.0}, {1.0, -0.5});
  const double e1[] = {0.0, 1.0, 1.5, 1.75, 1.875};
  for (double y : e1) EXPECT_NEAR(delayed.Step(1.0), y, 1e-15);

  // z / (z - 0.5): y(k) = 0.5 y(k-1) + u(k): no delay.
  DiscreteFilter direct({1.0, 0.0}, {1.0, -0.5});
  const double e2[] = {1.0, 1.5, 1.75, 1.875};
  for (double y : e2) EXPECT_NEAR(direct.Step(1.0), y, 1e-15);

  // 1 / (z^2): a pure two-sample delay.
  DiscreteFilter two({1.0}, {1.0, 0.0, 0.0});
  const double u[] = {3.0, 5.0, 7.0, 11.0};
  const double e3[] = {0.0, 0.0, 3.0, 5.0};
  for (int k = 0; k < 4; ++k) EXPECT_EQ(two.Step(u[k]), e3[k]);

  // The stored coefficients are the ones given.
  EXPECT_EQ(delayed.num(), std::vector<double>({1.0}));
  EXPECT_EQ(delayed.den(), std::vector<double>({1.0, -0.5}));
}

TEST(DiscreteFilterTest, LeadingDenominatorIsNormalised) {
  DiscreteFilter f({2.0}, {2.0, -1.0});  // = 1 / (z - 0.5)
  const double e[] = {0.0, 1.0, 1.5, 1.75};
  for (double y : e) EXPECT_NEAR(f.Step(1.0), y, 1e-15);
  EXPECT_NEAR(f.DcGain(), 2.0, 1e-15);
}

TEST(DiscreteFilterTest, IdentityAndStaticGain) {
  DiscreteFilter id;
  EXPECT_EQ(id.order(), 0);
  EXPECT_EQ(id.Step(3.25), 3.25);
  EXPECT_EQ(id.DcGain(), 1.0);
  DiscreteFilter gain({3.0}, {2.0});
  EXPECT_EQ(gain.Step(2.0), 3.0);
  EXPECT_EQ(gain.DcGain(), 1.5);
}

TEST(DiscreteFilterTest, MaximumOrderIsAccepted) {
  std::vector<double> den(DiscreteFilter::kMaxOrder + 1, 0.0);
  den[0] = 1.0;
  DiscreteFilter f({1.0}, den);  // z^-8
  EXPECT_EQ(f.order(), 8);
  for (int k = 0; k < 8; ++k) EXPECT_EQ(f.Step(1.0), 0.0);
  EXPECT_EQ(f.Step(1.0), 1.0);
}

void ExpectInvalid(const std::vector<double>& num, const std::vector<double>& den, const std::string& what) {
  try {
    DiscreteFilter f(num, den);
    ADD_FAILURE() << "no exception, expected one naming '" << what << "'";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr(what));
  }
}

TEST(DiscreteFilterTest, Errors) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  ExpectInvalid({}, {1.0}, "prefilter.num is empty");
  ExpectInvalid({1.0}, {}, "prefilter.den is empty");
  ExpectInvalid({1.0, 2.0, 3.0}, {1.0, 0.5}, "must be proper");
  ExpectInvalid({1.0}, {0.0, 1.0}, "prefilter.den[0]");
  ExpectInvalid({0.0089, nan}, kDen, "prefilter.num[1]");
  ExpectInvalid(kNum, {1.0, inf, 0.7943}, "prefilter.den[1]");
  ExpectInvalid(kNum, {1.0, -1.777, -inf}, "prefilter.den[2]");
  std::vector<double> den9(DiscreteFilter::kMaxOrder + 2, 0.0);
  den9[0] = 1.0;
  ExpectInvalid({1.0}, den9, "prefilter order 9");
}

}  // namespace
}  // namespace retherm::control
