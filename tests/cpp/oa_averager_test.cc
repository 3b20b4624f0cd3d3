// Tests of OaAverager (cpp/include/retherm/oa/oa_averager.h): the 1 kHz
// measurement is the mean of the newest (up to) 3 OA temperatures since the
// previous Take(); with none the previous value is held and fresh is false.

#include "retherm/oa/oa_averager.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

namespace retherm::oa {
namespace {

using ::testing::HasSubstr;

TEST(OaAveragerTest, MeanOfThreeSamples) {
  OaAverager avg(3);
  EXPECT_EQ(avg.window(), 3);
  avg.Add(20.0);
  avg.Add(21.0);
  avg.Add(23.0);
  const OaAverager::Measurement m = avg.Take();
  EXPECT_DOUBLE_EQ(m.temperature_c, 64.0 / 3.0);
  EXPECT_EQ(m.samples, 3);
  EXPECT_TRUE(m.fresh);
}

TEST(OaAveragerTest, OnlySamplesSinceTheLastTakeCount) {
  OaAverager avg(3);
  avg.Add(10.0);
  avg.Add(11.0);
  avg.Add(12.0);
  (void)avg.Take();
  avg.Add(30.0);
  avg.Add(33.0);
  avg.Add(36.0);
  const OaAverager::Measurement m = avg.Take();
  EXPECT_DOUBLE_EQ(m.temperature_c, 33.0);
  EXPECT_EQ(m.samples, 3);
}

TEST(OaAveragerTest, MissingSampleGivesTheMeanOfTwo) {
  OaAverager avg(3);
  avg.Add(10.0);
  avg.Add(11.0);
  avg.Add(12.0);
  (void)avg.Take();
  avg.Add(40.0);
  avg.Add(42.0);
  const OaAverager::Measurement m = avg.Take();
  EXPECT_DOUBLE_EQ(m.temperature_c, 41.0);  // not (12 + 40 + 42) / 3
  EXPECT_EQ(m.samples, 2);
  EXPECT_TRUE(m.fresh);
}

TEST(OaAveragerTest, FourArrivingGiveTheNewestThree) {
  OaAverager avg(3);
  avg.Add(100.0);
  avg.Add(20.0);
  avg.Add(21.0);
  avg.Add(22.0);
  const OaAverager::Measurement m = avg.Take();
  EXPECT_DOUBLE_EQ(m.temperature_c, 21.0);
  EXPECT_EQ(m.samples, 3);
}

TEST(OaAveragerTest, ManyArrivingAcrossTheRingGiveTheNewestThree) {
  OaAverager avg(3);
  for (int i = 1; i <= 11; ++i) avg.Add(static_cast<double>(i));
  EXPECT_DOUBLE_EQ(avg.Take().temperature_c, 10.0);  // (9 + 10 + 11) / 3
  avg.Add(50.0);
  EXPECT_DOUBLE_EQ(avg.Take().temperature_c, 50.0);
}

TEST(OaAveragerTest, NoneHoldsThePreviousValue) {
  OaAverager avg(3);
  avg.Add(30.0);
  avg.Add(31.0);
  avg.Add(32.0);
  (void)avg.Take();
  OaAverager::Measurement m = avg.Take();
  EXPECT_DOUBLE_EQ(m.temperature_c, 31.0);
  EXPECT_EQ(m.samples, 0);
  EXPECT_FALSE(m.fresh);
  m = avg.Take();  // still held
  EXPECT_DOUBLE_EQ(m.temperature_c, 31.0);
  EXPECT_FALSE(m.fresh);
}

TEST(OaAveragerTest, NoneBeforeAnySampleIsNaN) {
  OaAverager avg(3);
  const OaAverager::Measurement m = avg.Take();
  EXPECT_TRUE(std::isnan(m.temperature_c));
  EXPECT_EQ(m.samples, 0);
  EXPECT_FALSE(m.fresh);
}

TEST(OaAveragerTest, ResetForgetsHeldValueAndPending) {
  OaAverager avg(3);
  avg.Add(30.0);
  (void)avg.Take();
  avg.Add(99.0);
  avg.Reset();
  const OaAverager::Measurement m = avg.Take();
  EXPECT_TRUE(std::isnan(m.temperature_c));
  EXPECT_FALSE(m.fresh);
  avg.Add(25.0);
  EXPECT_DOUBLE_EQ(avg.Take().temperature_c, 25.0);
}

TEST(OaAveragerTest, WindowOfOneAndOfEight) {
  OaAverager one(1);
  one.Add(1.0);
  one.Add(2.0);
  EXPECT_DOUBLE_EQ(one.Take().temperature_c, 2.0);
  OaAverager eight(OaAverager::kMaxWindow);
  for (int i = 1; i <= 9; ++i) eight.Add(static_cast<double>(i));
  const OaAverager::Measurement m = eight.Take();
  EXPECT_DOUBLE_EQ(m.temperature_c, 5.5);  // mean of 2..9
  EXPECT_EQ(m.samples, 8);
}

TEST(OaAveragerTest, WindowValidation) {
  for (int bad : {0, -1, OaAverager::kMaxWindow + 1}) {
    try {
      OaAverager avg(bad);
      ADD_FAILURE() << "no exception for window " << bad;
    } catch (const std::invalid_argument& e) {
      EXPECT_THAT(e.what(), HasSubstr("calibration.average_window"));
    }
  }
}

}  // namespace
}  // namespace retherm::oa
