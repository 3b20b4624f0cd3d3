// Tests of the safety supervisor (cpp/include/retherm/engine/supervisor.h):
// each fault of Check(), the boundaries, the order, and the reason text.

#include "retherm/engine/supervisor.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <stdexcept>

namespace retherm::engine {
namespace {

using ::testing::HasSubstr;

// oa_timeout 2 ms, step gap 5 ms, T_max 70 degC.
Supervisor Make() { return Supervisor(SupervisorConfig{}, LimitsConfig{}); }

// A healthy step 10 ms into a shot armed at 1 s: the newest sample 0.3 ms
// old, the previous step 1 ms ago, 10 of 100 ms irradiated.
SupervisorInput Healthy() {
  SupervisorInput in;
  in.armed_us = 1'000'000;
  in.now_us = 1'010'000;
  in.last_sample_us = 1'009'700;
  in.previous_step_us = 1'009'000;
  in.max_sample_temperature_c = 45.0;
  in.values_finite = true;
  in.irradiation_ms = 10.0;
  in.irradiation_cap_ms = 100.0;
  in.check_temperature = true;
  return in;
}

TEST(SupervisorTest, NoFault) {
  Supervisor s = Make();
  EXPECT_EQ(s.Check(Healthy()), Fault::kNone);
  EXPECT_STREQ(s.reason(), "");
}

TEST(SupervisorTest, NonFinite) {
  Supervisor s = Make();
  SupervisorInput in = Healthy();
  in.values_finite = false;
  EXPECT_EQ(s.Check(in), Fault::kNonFinite);
  EXPECT_THAT(s.reason(), HasSubstr("non-finite"));
}

TEST(SupervisorTest, OverTemperature) {
  Supervisor s = Make();
  SupervisorInput in = Healthy();
  in.max_sample_temperature_c = 70.0;  // at the limit: allowed
  EXPECT_EQ(s.Check(in), Fault::kNone);
  in.max_sample_temperature_c = 70.5;
  EXPECT_EQ(s.Check(in), Fault::kOverTemperature);
  EXPECT_THAT(s.reason(), HasSubstr("70.50 degC"));
  EXPECT_THAT(s.reason(), HasSubstr("70.00 degC"));
}

TEST(SupervisorTest, OverTemperatureOnlyWhenCheckingTemperature) {
  Supervisor s = Make();
  SupervisorInput in = Healthy();
  in.max_sample_temperature_c = 500.0;
  in.check_temperature = false;  // still calibrating: no temperatures yet
  EXPECT_EQ(s.Check(in), Fault::kNone);
}

TEST(SupervisorTest, OaTimeoutFromTheLastSample) {
  Supervisor s = Make();
  SupervisorInput in = Healthy();
  in.last_sample_us = in.now_us - 2000;  // exactly the timeout: allowed
  EXPECT_EQ(s.Check(in), Fault::kNone);
  in.last_sample_us = in.now_us - 2001;
  EXPECT_EQ(s.Check(in), Fault::kOaTimeout);
  EXPECT_THAT(s.reason(), HasSubstr("2.001 ms"));
  EXPECT_THAT(s.reason(), HasSubstr("limit 2.000 ms"));
}

TEST(SupervisorTest, OaTimeoutFromArmingWhenNoSampleYet) {
  Supervisor s = Make();
  SupervisorInput in = Healthy();
  in.last_sample_us = -1;
  in.previous_step_us = -1;
  in.now_us = in.armed_us + 2000;
  EXPECT_EQ(s.Check(in), Fault::kNone);
  in.now_us = in.armed_us + 2500;
  EXPECT_EQ(s.Check(in), Fault::kOaTimeout);
  EXPECT_THAT(s.reason(), HasSubstr("2.500 ms"));
}

TEST(SupervisorTest, OaTimeoutIgnoresSamplesFromBeforeArming) {
  Supervisor s = Make();
  SupervisorInput in = Healthy();
  in.previous_step_us = -1;
  in.last_sample_us = in.armed_us - 50'000;  // a sample of an earlier shot
  in.now_us = in.armed_us + 1500;
  EXPECT_EQ(s.Check(in), Fault::kNone);  // measured from armed_us, not from the old sample
  in.now_us = in.armed_us + 2001;
  EXPECT_EQ(s.Check(in), Fault::kOaTimeout);
}

TEST(SupervisorTest, StepGap) {
  Supervisor s = Make();
  SupervisorInput in = Healthy();
  in.previous_step_us = in.now_us - 5000;  // exactly the limit: allowed
  EXPECT_EQ(s.Check(in), Fault::kNone);
  in.previous_step_us = in.now_us - 5001;
  EXPECT_EQ(s.Check(in), Fault::kDeadline);
  EXPECT_THAT(s.reason(), HasSubstr("5.001 ms apart"));
  EXPECT_THAT(s.reason(), HasSubstr("limit 5.000 ms"));
}

TEST(SupervisorTest, NoStepGapOnTheFirstStep) {
  Supervisor s = Make();
  SupervisorInput in = Healthy();
  in.previous_step_us = -1;
  EXPECT_EQ(s.Check(in), Fault::kNone);
}

TEST(SupervisorTest, IrradiationTimeAboveTheCap) {
  Supervisor s = Make();
  SupervisorInput in = Healthy();
  in.irradiation_ms = 100.0;  // equal to the cap: allowed
  EXPECT_EQ(s.Check(in), Fault::kNone);
  in.irradiation_ms = 101.0;
  EXPECT_EQ(s.Check(in), Fault::kIrradiationTime);
  EXPECT_THAT(s.reason(), HasSubstr("101.000 ms"));
  EXPECT_THAT(s.reason(), HasSubstr("cap 100.000 ms"));
}

TEST(SupervisorTest, FaultOrder) {
  Supervisor s = Make();
  SupervisorInput in = Healthy();
  in.values_finite = false;
  in.max_sample_temperature_c = 90.0;
  in.last_sample_us = in.now_us - 10'000;
  in.previous_step_us = in.now_us - 10'000;
  in.irradiation_ms = 500.0;
  EXPECT_EQ(s.Check(in), Fault::kNonFinite);
  in.values_finite = true;
  EXPECT_EQ(s.Check(in), Fault::kOverTemperature);
  in.max_sample_temperature_c = 40.0;
  EXPECT_EQ(s.Check(in), Fault::kOaTimeout);
  in.last_sample_us = in.now_us;
  EXPECT_EQ(s.Check(in), Fault::kDeadline);
  in.previous_step_us = in.now_us - 1000;
  EXPECT_EQ(s.Check(in), Fault::kIrradiationTime);
  in.irradiation_ms = 50.0;
  EXPECT_EQ(s.Check(in), Fault::kNone);
  EXPECT_STREQ(s.reason(), "");  // cleared by a healthy check
}

TEST(SupervisorTest, ConfiguredThresholds) {
  SupervisorConfig sc;
  sc.oa_timeout_ms = 0.5;
  sc.step_gap_max_ms = 1.5;
  LimitsConfig lc;
  lc.temperature_max_c = 45.0;
  Supervisor s(sc, lc);
  SupervisorInput in = Healthy();
  in.last_sample_us = in.now_us - 600;
  EXPECT_EQ(s.Check(in), Fault::kOaTimeout);
  EXPECT_THAT(s.reason(), HasSubstr("limit 0.500 ms"));
  in.last_sample_us = in.now_us - 400;
  in.previous_step_us = in.now_us - 1600;
  EXPECT_EQ(s.Check(in), Fault::kDeadline);
  in.previous_step_us = in.now_us - 1000;
  in.max_sample_temperature_c = 45.01;
  EXPECT_EQ(s.Check(in), Fault::kOverTemperature);
  EXPECT_THAT(s.reason(), HasSubstr("45.01 degC"));
}

TEST(SupervisorTest, InvalidConfigThrows) {
  SupervisorConfig sc;
  sc.oa_timeout_ms = 0.0;
  try {
    Supervisor s(sc, LimitsConfig{});
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("supervisor.oa_timeout_ms"));
  }
  LimitsConfig lc;
  lc.temperature_max_c = 150.0;
  try {
    Supervisor s(SupervisorConfig{}, lc);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("limits.temperature_max_c"));
  }
}

TEST(SupervisorTest, FaultAndStateNames) {
  EXPECT_STREQ(ToString(Fault::kNone), "none");
  EXPECT_STREQ(ToString(Fault::kOaTimeout), "oa_timeout");
  EXPECT_STREQ(ToString(Fault::kNonFinite), "non_finite");
  EXPECT_STREQ(ToString(Fault::kOverTemperature), "over_temperature");
  EXPECT_STREQ(ToString(Fault::kIrradiationTime), "irradiation_time");
  EXPECT_STREQ(ToString(Fault::kCalibration), "calibration");
  EXPECT_STREQ(ToString(Fault::kDeadline), "deadline");
  EXPECT_STREQ(ToString(Fault::kAborted), "aborted");
  EXPECT_STREQ(ToString(EngineState::kIdle), "IDLE");
  EXPECT_STREQ(ToString(EngineState::kCalibrating), "CALIBRATING");
  EXPECT_STREQ(ToString(EngineState::kControlling), "CONTROLLING");
  EXPECT_STREQ(ToString(EngineState::kDone), "DONE");
  EXPECT_STREQ(ToString(EngineState::kFault), "FAULT");
}

}  // namespace
}  // namespace retherm::engine
