// Shot requests at the edge: every field out of range, including a start
// temperature of +-inf (only NaN and 0 mean the config's default), is
// refused with a message naming the field, and the engine does not start.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "retherm/engine/engine.h"
#include "retherm/engine/shot.h"

namespace retherm::engine {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

ShotRequest Valid() {
  ShotRequest r;
  r.shot_id = 3;
  r.aim_c = 40.0;
  r.duration_ms = 100.0;
  return r;
}

TEST(ShotRequestTest, NanOrZeroStartTemperatureMeansTheDefault) {
  const EngineConfig c = EngineConfig::Paper();
  for (double t0 : {0.0, kNaN}) {
    ShotRequest r = Valid();
    r.start_temperature_c = t0;
    EXPECT_THAT(ValidateShotRequest(r, c), IsEmpty());
    EXPECT_EQ(ResolveShotRequest(r, c).start_temperature_c, c.calibration.start_temperature_c);
  }
}

TEST(ShotRequestTest, InfiniteStartTemperatureIsRefusedByName) {
  const EngineConfig c = EngineConfig::Paper();
  for (double t0 : {kInf, -kInf}) {
    ShotRequest r = Valid();
    r.start_temperature_c = t0;
    EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.start_temperature_c")) << t0;
    Engine e(c);
    EXPECT_FALSE(e.StartShot(r, 0)) << t0;
    EXPECT_EQ(e.state(), EngineState::kIdle);
  }
}

TEST(ShotRequestTest, EveryNonFiniteFieldIsRefusedByName) {
  const EngineConfig c = EngineConfig::Paper();
  struct Case {
    double ShotRequest::*field;
    const char* name;
  };
  for (const Case& k : {Case{&ShotRequest::aim_c, "shot.aim_c"}, Case{&ShotRequest::duration_ms, "shot.duration_ms"},
                        Case{&ShotRequest::max_irradiation_ms, "shot.max_irradiation_ms"}}) {
    for (double v : {kNaN, kInf, -kInf}) {
      ShotRequest r = Valid();
      r.*k.field = v;
      EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr(k.name)) << k.name << " = " << v;
      Engine e(c);
      EXPECT_FALSE(e.StartShot(r, 0)) << k.name << " = " << v;
    }
  }
}

TEST(ShotRequestTest, OutOfRangeFieldsAreRefusedByName) {
  const EngineConfig c = EngineConfig::Paper();
  ShotRequest r = Valid();
  r.shot_id = 0;
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.shot_id"));
  r = Valid();
  r.start_temperature_c = 46.0;
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.start_temperature_c"));
  r = Valid();
  r.start_temperature_c = -1.0;
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.start_temperature_c"));
  r = Valid();
  r.aim_c = 15.0;  // below the start temperature
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.aim_c"));
  r = Valid();
  r.duration_ms = 2000.0;
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.duration_ms"));
  r = Valid();
  r.max_irradiation_ms = 5000.0;
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.max_irradiation_ms"));
}

}  // namespace
}  // namespace retherm::engine
