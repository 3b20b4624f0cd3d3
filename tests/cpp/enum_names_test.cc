// Tests of the enum name tables (cpp/include/retherm/enum_names.h) and of
// the tables themselves: each value has one name, ToString() and the TOML
// loader read the same table, an out-of-range value is "unknown".

#include "retherm/enum_names.h"

#include <gtest/gtest.h>

#include <set>
#include <string>

#include "retherm/control/pid.h"
#include "retherm/engine/engine.h"
#include "retherm/engine/engine_config.h"
#include "retherm/io/config_toml.h"

namespace retherm {
namespace {

template <typename Enum, std::size_t N>
void ExpectOneNameEach(const EnumName<Enum> (&table)[N]) {
  std::set<std::string> names;
  std::set<int> values;
  for (const EnumName<Enum>& e : table) {
    names.insert(e.name);
    values.insert(static_cast<int>(e.value));
    Enum back{};
    ASSERT_TRUE(ValueOf(table, e.name, &back)) << e.name;
    EXPECT_EQ(back, e.value) << e.name;
    EXPECT_STREQ(NameOf(table, e.value), e.name);
  }
  EXPECT_EQ(names.size(), N);
  EXPECT_EQ(values.size(), N);
}

TEST(EnumNamesTest, EveryTableNamesEachValueOnce) {
  ExpectOneNameEach(control::kIntegratorFormNames);
  ExpectOneNameEach(control::kDerivativeFormNames);
  ExpectOneNameEach(control::kAntiWindupNames);
  ExpectOneNameEach(engine::kControllerTypeNames);
  ExpectOneNameEach(engine::kControllerUsedNames);
}

TEST(EnumNamesTest, UnknownNamesAndValues) {
  control::IntegratorForm f = control::IntegratorForm::kForwardEuler;
  EXPECT_FALSE(ValueOf(control::kIntegratorFormNames, "tustin", &f));
  EXPECT_FALSE(ValueOf(control::kIntegratorFormNames, "Trapezoidal", &f));  // names are exact
  EXPECT_FALSE(ValueOf(control::kIntegratorFormNames, "", &f));
  EXPECT_EQ(f, control::IntegratorForm::kForwardEuler);  // untouched
  EXPECT_STREQ(control::ToString(static_cast<control::IntegratorForm>(9)), "unknown");
  EXPECT_STREQ(engine::ToString(static_cast<engine::ControllerUsed>(-1)), "unknown");
}

TEST(EnumNamesTest, ToStringIsTheTable) {
  for (const auto& e : control::kIntegratorFormNames) EXPECT_STREQ(control::ToString(e.value), e.name);
  for (const auto& e : control::kDerivativeFormNames) EXPECT_STREQ(control::ToString(e.value), e.name);
  for (const auto& e : control::kAntiWindupNames) EXPECT_STREQ(control::ToString(e.value), e.name);
  for (const auto& e : engine::kControllerTypeNames) EXPECT_STREQ(engine::ToString(e.value), e.name);
  for (const auto& e : engine::kControllerUsedNames) EXPECT_STREQ(engine::ToString(e.value), e.name);
}

TEST(EnumNamesTest, TheLoaderReadsEveryIntegratorName) {
  engine::EngineConfig c = engine::EngineConfig::Paper();
  c.pid.anti_windup = control::AntiWindup::kNone;
  for (const auto& e : control::kIntegratorFormNames) {
    c.pid.integrator = e.value;
    const std::string text = io::ToToml(c);
    EXPECT_NE(text.find(std::string("integrator = \"") + e.name + "\""), std::string::npos) << text;
    EXPECT_EQ(io::ParseEngineConfig(text).pid.integrator, e.value) << e.name;
  }
}

}  // namespace
}  // namespace retherm
