// Tests of the TOML engine config (cpp/include/retherm/io/config_toml.h): the
// shipped config/paper_pid.toml parses to the paper's controller, every error
// names its field, and ToToml() round-trips.

#include "retherm/io/config_toml.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "retherm/engine/engine_config.h"

namespace retherm::io {
namespace {

using engine::EngineConfig;
using ::testing::HasSubstr;

// config/paper_pid.toml as shipped (tests/CMakeLists.txt passes its path):
// the tests below edit it to reach each error.
const std::string& PaperToml() {
  static const std::string text = [] {
    std::ifstream f(RETHERM_PAPER_PID_TOML, std::ios::binary);
    EXPECT_TRUE(f.good()) << "cannot open " << RETHERM_PAPER_PID_TOML;
    std::ostringstream s;
    s << f.rdbuf();
    return s.str();
  }();
  return text;
}

// The paper text with the first occurrence of `from` replaced by `to`.
std::string Edit(const std::string& from, const std::string& to) {
  std::string s = PaperToml();
  const size_t at = s.find(from);
  if (at == std::string::npos) {
    ADD_FAILURE() << "'" << from << "' not in the paper config";
    return s;
  }
  return s.replace(at, from.size(), to);
}

// Parses `text`, expects std::invalid_argument, and returns its message.
std::string ErrorOf(const std::string& text) {
  try {
    (void)ParseEngineConfig(text, "paper_pid.toml");
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  ADD_FAILURE() << "no exception (text of " << text.size() << " characters)";
  return {};
}

void ExpectSameConfig(const EngineConfig& a, const EngineConfig& b) {
  EXPECT_EQ(a.ts_s, b.ts_s);
  EXPECT_EQ(a.pid.kp_mw_per_c, b.pid.kp_mw_per_c);
  EXPECT_EQ(a.pid.ti_s, b.pid.ti_s);
  EXPECT_EQ(a.pid.td_s, b.pid.td_s);
  EXPECT_EQ(a.pid.ts_s, b.pid.ts_s);
  EXPECT_EQ(a.pid.integrator, b.pid.integrator);
  EXPECT_EQ(a.pid.derivative, b.pid.derivative);
  EXPECT_EQ(a.pid.anti_windup, b.pid.anti_windup);
  EXPECT_EQ(a.pid.tt_s, b.pid.tt_s);
  EXPECT_EQ(a.pid.u_min_mw, b.pid.u_min_mw);
  EXPECT_EQ(a.pid.u_max_mw, b.pid.u_max_mw);
  EXPECT_EQ(a.prefilter.num, b.prefilter.num);
  EXPECT_EQ(a.prefilter.den, b.prefilter.den);
  EXPECT_EQ(a.limits.power_max_mw, b.limits.power_max_mw);
  EXPECT_EQ(a.limits.temperature_max_c, b.limits.temperature_max_c);
  EXPECT_EQ(a.limits.irradiation_max_ms, b.limits.irradiation_max_ms);
  EXPECT_EQ(a.limits.command_lease_max_ms, b.limits.command_lease_max_ms);
  EXPECT_EQ(a.limits.lease_margin_c, b.limits.lease_margin_c);
  EXPECT_EQ(a.calibration.start_temperature_c, b.calibration.start_temperature_c);
  EXPECT_EQ(a.calibration.samples, b.calibration.samples);
  EXPECT_EQ(a.calibration.max_relative_spread, b.calibration.max_relative_spread);
  EXPECT_EQ(a.calibration.grueneisen.offset, b.calibration.grueneisen.offset);
  EXPECT_EQ(a.calibration.grueneisen.slope_per_c, b.calibration.grueneisen.slope_per_c);
  EXPECT_EQ(a.calibration.average_window, b.calibration.average_window);
  EXPECT_EQ(a.aom.power_full_drive_mw, b.aom.power_full_drive_mw);
  EXPECT_EQ(a.supervisor.oa_timeout_ms, b.supervisor.oa_timeout_ms);
  EXPECT_EQ(a.supervisor.step_gap_max_ms, b.supervisor.step_gap_max_ms);
  EXPECT_EQ(a.supervisor.expired_lease_is_fault, b.supervisor.expired_lease_is_fault);
  EXPECT_EQ(a.provenance, b.provenance);
}

TEST(ConfigTomlTest, PaperConfigParsesToThePapersValues) {
  const EngineConfig c = ParseEngineConfig(PaperToml(), "paper_pid.toml");
  EXPECT_EQ(c.source, "paper_pid.toml");
  EXPECT_EQ(c.ts_s, 1e-3);
  EXPECT_EQ(c.pid.kp_mw_per_c, 2.0673);
  EXPECT_EQ(c.pid.ti_s, 5.5014e-3);
  EXPECT_NEAR(c.pid.ti_s, 9.1690e-5 * 60.0, 1e-15);
  EXPECT_EQ(c.pid.td_s, -5.01774e-4);
  EXPECT_NEAR(c.pid.td_s, -8.3629e-6 * 60.0, 1e-15);
  EXPECT_EQ(c.pid.integrator, control::IntegratorForm::kTrapezoidal);
  EXPECT_EQ(c.pid.derivative, control::DerivativeForm::kBackwardDifference);
  EXPECT_EQ(c.pid.anti_windup, control::AntiWindup::kIntegralSumCorrection);
  EXPECT_EQ(c.pid.ts_s, 1e-3);  // copied by Validate()
  EXPECT_EQ(c.pid.u_min_mw, 0.0);
  EXPECT_EQ(c.pid.u_max_mw, 120.0);
  EXPECT_EQ(c.prefilter.num, std::vector<double>({0.0089, 0.0083}));
  EXPECT_EQ(c.prefilter.den, std::vector<double>({1.0, -1.7770, 0.7943}));
  EXPECT_EQ(c.limits.power_max_mw, 120.0);
  EXPECT_EQ(c.limits.temperature_max_c, 70.0);
  EXPECT_EQ(c.limits.irradiation_max_ms, 1000.0);
  EXPECT_EQ(c.calibration.start_temperature_c, 20.0);
  EXPECT_EQ(c.calibration.samples, 9);
  EXPECT_EQ(c.calibration.max_relative_spread, 0.2);
  EXPECT_EQ(c.calibration.grueneisen.offset, 0.0043);
  EXPECT_EQ(c.calibration.grueneisen.slope_per_c, 0.0053);
  EXPECT_EQ(c.calibration.average_window, 3);
  EXPECT_EQ(c.aom.power_full_drive_mw, 150.0);
  EXPECT_EQ(c.supervisor.oa_timeout_ms, 2.0);
  EXPECT_EQ(c.supervisor.step_gap_max_ms, 5.0);
  EXPECT_TRUE(c.provenance.empty());
}

TEST(ConfigTomlTest, PaperConfigEqualsEngineConfigPaper) {
  const EngineConfig a = ParseEngineConfig(PaperToml());
  const EngineConfig b = EngineConfig::Paper();
  EXPECT_EQ(a.ts_s, b.ts_s);
  EXPECT_NEAR(a.pid.kp_mw_per_c, b.pid.kp_mw_per_c, 1e-15);
  EXPECT_NEAR(a.pid.ti_s, b.pid.ti_s, 1e-15);
  EXPECT_NEAR(a.pid.td_s, b.pid.td_s, 1e-15);
  EXPECT_EQ(a.prefilter.num, b.prefilter.num);
  EXPECT_EQ(a.prefilter.den, b.prefilter.den);
  EXPECT_EQ(a.limits.power_max_mw, b.limits.power_max_mw);
  EXPECT_EQ(a.calibration.samples, b.calibration.samples);
}

TEST(ConfigTomlTest, IntegersAreAcceptedWhereFloatsAreExpected) {
  const EngineConfig c = ParseEngineConfig(Edit("power_max_mw = 120.0", "power_max_mw = 120"));
  EXPECT_EQ(c.limits.power_max_mw, 120.0);
}

TEST(ConfigTomlTest, TheCommandLeaseHasDefaultsAndItsKeysAreChecked) {
  const EngineConfig d = ParseEngineConfig(PaperToml());
  EXPECT_EQ(d.limits.command_lease_max_ms, 4.0);
  EXPECT_EQ(d.limits.lease_margin_c, 5.0);
  EXPECT_TRUE(d.supervisor.expired_lease_is_fault);
  const EngineConfig c = ParseEngineConfig(Edit(
      "irradiation_max_ms = 1000.0", "irradiation_max_ms = 1000.0\ncommand_lease_max_ms = 3\nlease_margin_c = 2.5"));
  EXPECT_EQ(c.limits.command_lease_max_ms, 3.0);
  EXPECT_EQ(c.limits.lease_margin_c, 2.5);
  const EngineConfig off =
      ParseEngineConfig(Edit("step_gap_max_ms = 5.0", "step_gap_max_ms = 5.0\nexpired_lease_is_fault = false"));
  EXPECT_FALSE(off.supervisor.expired_lease_is_fault);
  EXPECT_FALSE(ParseEngineConfig(ToToml(off)).supervisor.expired_lease_is_fault);  // the writer keeps it
  EXPECT_THAT(ErrorOf(Edit("irradiation_max_ms = 1000.0", "irradiation_max_ms = 1000.0\ncommand_lease_max_ms = 0.2")),
              HasSubstr("limits.command_lease_max_ms = 0.2 is invalid: must be in [0.5, 100]"));
  EXPECT_THAT(ErrorOf(Edit("step_gap_max_ms = 5.0", "step_gap_max_ms = 5.0\nexpired_lease_is_fault = 1")),
              HasSubstr("supervisor.expired_lease_is_fault must be true or false"));
}

TEST(ConfigTomlTest, TheInterlockSectionIsOptionalAndChecked) {
  const EngineConfig d = ParseEngineConfig(PaperToml());  // no [interlock]: a bench without the hardware
  EXPECT_FALSE(d.interlock.required);
  EXPECT_EQ(d.interlock.timeout_ms, 20.0);
  EXPECT_EQ(d.interlock.arming_delay_ms, 1000.0);
  const std::string lab = PaperToml() + "\n[interlock]\nrequired = true\ntimeout_ms = 15\narming_delay_ms = 2500\n";
  const EngineConfig c = ParseEngineConfig(lab);
  EXPECT_TRUE(c.interlock.required);
  EXPECT_EQ(c.interlock.timeout_ms, 15.0);
  EXPECT_EQ(c.interlock.arming_delay_ms, 2500.0);
  const EngineConfig back = ParseEngineConfig(ToToml(c));  // the writer keeps it
  EXPECT_TRUE(back.interlock.required);
  EXPECT_EQ(back.interlock.arming_delay_ms, 2500.0);
  EXPECT_THAT(ErrorOf(PaperToml() + "\n[interlock]\nrequired = 1\n"),
              HasSubstr("interlock.required must be true or false"));
  EXPECT_THAT(ErrorOf(PaperToml() + "\n[interlock]\ntimeout_ms = 0.5\n"),
              HasSubstr("interlock.timeout_ms = 0.5 is invalid: must be in [1, 1000]"));
  EXPECT_THAT(ErrorOf(PaperToml() + "\n[interlock]\narming_delay_ms = -1\n"),
              HasSubstr("interlock.arming_delay_ms = -1 is invalid"));
  EXPECT_THAT(ErrorOf(PaperToml() + "\n[interlock]\nrequred = true\n"), HasSubstr("requred"));
  EXPECT_THAT(ErrorOf("interlock = 3\n" + PaperToml()), HasSubstr("[interlock] must be a table"));
}

TEST(ConfigTomlTest, TheDoseSectionIsOptionalAndChecked) {
  // The shipped paper config with its [dose] section (the last) taken out.
  const std::string NoDose = PaperToml().substr(0, PaperToml().find("\n[dose]"));
  ASSERT_EQ(ParseEngineConfig(PaperToml()).dose.calibration_samples, 210);  // the shipped dose-guided calibration
  const EngineConfig d = ParseEngineConfig(NoDose);  // no [dose]: Schlott et al. 2012's constants
  EXPECT_EQ(d.dose.arrhenius_a_per_s, 3e44);
  EXPECT_EQ(d.dose.activation_energy_j_per_mol, 273e3);
  EXPECT_EQ(d.dose.tissue_rise_factor, 1.0);
  EXPECT_EQ(d.dose.tissue_offset_c, 0.0);
  const EngineConfig c =
      ParseEngineConfig(NoDose +
                        "\n[dose]\narrhenius_a_per_s = 1.5e40\nactivation_energy_j_per_mol = 250e3"
                        "\ntissue_rise_factor = 1.2\ntissue_offset_c = -0.5\ncalibration_samples = 150\n");
  EXPECT_EQ(c.dose.arrhenius_a_per_s, 1.5e40);
  EXPECT_EQ(d.dose.calibration_samples, 0);  // dose-guided shots calibrate as every shot
  EXPECT_EQ(c.dose.calibration_samples, 150);
  EXPECT_EQ(c.dose.tissue_rise_factor, 1.2);
  const EngineConfig back = ParseEngineConfig(ToToml(c));  // the writer keeps it
  EXPECT_EQ(back.dose.activation_energy_j_per_mol, 250e3);
  EXPECT_EQ(back.dose.tissue_offset_c, -0.5);
  EXPECT_EQ(back.dose.calibration_samples, 150);
  EXPECT_THAT(ErrorOf(NoDose + "\n[dose]\ncalibration_samples = 301\n"), HasSubstr("dose.calibration_samples"));
  EXPECT_THAT(ErrorOf(NoDose + "\n[dose]\ncalibration_samples = -1\n"), HasSubstr("dose.calibration_samples"));
  EXPECT_THAT(ErrorOf(NoDose + "\n[dose]\ncalibration_samples = 2.5\n"), HasSubstr("dose.calibration_samples"));
  EXPECT_THAT(ErrorOf(NoDose + "\n[dose]\narrhenius_a_per_s = -1\n"),
              HasSubstr("dose.arrhenius_a_per_s = -1 is invalid"));
  EXPECT_THAT(ErrorOf(NoDose + "\n[dose]\ntissue_rise_factor = nan\n"), HasSubstr("dose.tissue_rise_factor"));
  EXPECT_THAT(ErrorOf(NoDose + "\n[dose]\nA = 3e44\n"), HasSubstr("unknown field dose.A"));
}

TEST(ConfigTomlTest, MissingSection) {
  std::string text = PaperToml();
  text = text.substr(0, text.find("[supervisor]"));
  EXPECT_THAT(ErrorOf(text), HasSubstr("missing section [supervisor]"));
  EXPECT_THAT(ErrorOf(text), HasSubstr("paper_pid.toml"));
  std::string no_aom = PaperToml();
  const size_t aom = no_aom.find("[aom]");
  no_aom.erase(aom, no_aom.find("[supervisor]") - aom);
  EXPECT_THAT(ErrorOf(no_aom), HasSubstr("missing section [aom]"));
}

TEST(ConfigTomlTest, MissingField) {
  EXPECT_THAT(ErrorOf(Edit("ts_s = 0.001", "")), HasSubstr("missing field controller.ts_s"));
  EXPECT_THAT(ErrorOf(Edit("ti_s = 0.0055014", "")), HasSubstr("missing field pid.ti_s"));
  EXPECT_THAT(ErrorOf(Edit("den = [1.0, -1.7770, 0.7943]", "")), HasSubstr("missing field prefilter.den"));
  EXPECT_THAT(ErrorOf(Edit("samples = 9", "")), HasSubstr("missing field calibration.samples"));
  EXPECT_THAT(ErrorOf(Edit("step_gap_max_ms = 5.0", "")), HasSubstr("missing field supervisor.step_gap_max_ms"));
  // tt_s is required with back-calculation.
  EXPECT_THAT(ErrorOf(Edit("\"integral_sum_correction\"", "\"back_calculation\"")),
              HasSubstr("missing field pid.tt_s"));
}

TEST(ConfigTomlTest, UnknownKey) {
  const std::string e = ErrorOf(Edit("ti_s = 0.0055014", "ti_s = 0.0055014\nkd = 1.0"));
  EXPECT_THAT(e, HasSubstr("unknown field pid.kd"));
  EXPECT_THAT(e, HasSubstr("allowed:"));
  EXPECT_THAT(ErrorOf(Edit("oa_timeout_ms = 2.0", "oa_timeout_ms = 2.0\noa_timout_ms = 2.0")),
              HasSubstr("unknown field supervisor.oa_timout_ms"));
}

TEST(ConfigTomlTest, UnknownSection) {
  EXPECT_THAT(ErrorOf(PaperToml() + "\n[controler]\nts_s = 0.001\n"), HasSubstr("unknown section [controler]"));
}

TEST(ConfigTomlTest, WrongType) {
  EXPECT_THAT(ErrorOf(Edit("kp_mw_per_c = 2.0673", "kp_mw_per_c = \"2.0673\"")),
              HasSubstr("pid.kp_mw_per_c must be a number"));
  EXPECT_THAT(ErrorOf(Edit("samples = 9", "samples = 9.0")), HasSubstr("calibration.samples must be an integer"));
  EXPECT_THAT(ErrorOf(Edit("integrator = \"trapezoidal\"", "integrator = 1")),
              HasSubstr("pid.integrator must be a string"));
  EXPECT_THAT(ErrorOf(Edit("num = [0.0089, 0.0083]", "num = 0.0089")),
              HasSubstr("prefilter.num must be an array of numbers"));
  EXPECT_THAT(ErrorOf(Edit("num = [0.0089, 0.0083]", "num = [0.0089, \"x\"]")),
              HasSubstr("prefilter.num must be an array of numbers"));
  EXPECT_THAT(ErrorOf(Edit("power_max_mw = 120.0", "power_max_mw = true")),
              HasSubstr("limits.power_max_mw must be a number"));
}

TEST(ConfigTomlTest, NonFinite) {
  EXPECT_THAT(ErrorOf(Edit("ti_s = 0.0055014", "ti_s = nan")), HasSubstr("pid.ti_s = nan is invalid"));
  EXPECT_THAT(ErrorOf(Edit("power_max_mw = 120.0", "power_max_mw = inf")),
              HasSubstr("limits.power_max_mw = inf is invalid"));
  EXPECT_THAT(ErrorOf(Edit("td_s = -0.000501774", "td_s = -inf")), HasSubstr("pid.td_s"));
  EXPECT_THAT(ErrorOf(Edit("num = [0.0089, 0.0083]", "num = [0.0089, nan]")), HasSubstr("prefilter.num[1]"));
}

TEST(ConfigTomlTest, OutOfRange) {
  EXPECT_THAT(ErrorOf(Edit("kp_mw_per_c = 2.0673", "kp_mw_per_c = -2.0673")),
              HasSubstr("pid.kp_mw_per_c = -2.0673 is invalid"));
  EXPECT_THAT(ErrorOf(Edit("power_max_mw = 120.0", "power_max_mw = 0.0")),
              HasSubstr("limits.power_max_mw = 0 is invalid"));
  EXPECT_THAT(ErrorOf(Edit("den = [1.0, -1.7770, 0.7943]", "den = [1.0, -2.1, 1.1]")),
              HasSubstr("prefilter.den has a pole on or outside the unit circle"));
  EXPECT_THAT(ErrorOf(Edit("num = [0.0089, 0.0083]", "num = [0.1, 0.0089, 0.0083, 0.0]")), HasSubstr("must be proper"));
  const std::string aom = ErrorOf(Edit("power_full_drive_mw = 150.0", "power_full_drive_mw = 100.0"));
  EXPECT_THAT(aom, HasSubstr("aom.power_full_drive_mw = 100"));
  EXPECT_THAT(aom, HasSubstr("limits.power_max_mw = 120"));
  EXPECT_THAT(ErrorOf(Edit("samples = 9", "samples = 0")), HasSubstr("calibration.samples = 0 is invalid"));
  EXPECT_THAT(ErrorOf(Edit("average_window = 3", "average_window = 9")), HasSubstr("calibration.average_window"));
  EXPECT_THAT(ErrorOf(Edit("oa_timeout_ms = 2.0", "oa_timeout_ms = 0.0")), HasSubstr("supervisor.oa_timeout_ms"));
  EXPECT_THAT(ErrorOf(Edit("temperature_max_c = 70.0", "temperature_max_c = 19.0")),
              HasSubstr("limits.temperature_max_c"));
  EXPECT_THAT(ErrorOf(Edit("ts_s = 0.001", "ts_s = 1.0")), HasSubstr("controller.ts_s"));
  EXPECT_THAT(ErrorOf(Edit("step_gap_max_ms = 5.0", "step_gap_max_ms = 1.2")), HasSubstr("supervisor.step_gap_max_ms"));
  EXPECT_THAT(ErrorOf(Edit("num = [0.0089, 0.0083]", "num = [0.089, 0.083]")), HasSubstr("prefilter DC gain"));
}

TEST(ConfigTomlTest, IntegerOutOfIntRange) {
  // 2^32 + 9 must not wrap around to a valid 9 samples, and the message gives
  // the field's own range (not int's) with the value as written.
  EXPECT_THAT(ErrorOf(Edit("samples = 9", "samples = 4294967305")),
              HasSubstr("calibration.samples = 4294967305 is invalid: must be in [1, 300]"));
  EXPECT_THAT(ErrorOf(Edit("samples = 9", "samples = -9223372036854775808")),
              HasSubstr("calibration.samples = -9223372036854775808 is invalid: must be in [1, 300]"));
  EXPECT_THAT(ErrorOf(Edit("average_window = 3", "average_window = 4294967299")),
              HasSubstr("calibration.average_window = 4294967299 is invalid: must be in [1, 8]"));
  EXPECT_THAT(ErrorOf(Edit("step_gap_max_ms = 5.0", "step_gap_max_ms = 5.0\nimplausible_fault_count = 4294967296")),
              HasSubstr("supervisor.implausible_fault_count = 4294967296 is invalid: must be in [1, 1000]"));
  EngineConfig mb = ParseEngineConfig(PaperToml());
  mb.controller_type = engine::ControllerType::kModelBased;
  std::string text = ToToml(mb);
  const size_t at = text.find("n_tau = 64");
  ASSERT_NE(at, std::string::npos) << text;
  text.replace(at, 10, "n_tau = 9223372036854775807");
  EXPECT_THAT(ErrorOf(text), HasSubstr("model_based.n_tau = 9223372036854775807 is invalid: must be in [1, 1000]"));
}

TEST(ConfigTomlTest, IntegerInsideIntButOutsideItsRangeGivesTheSameMessage) {
  EXPECT_THAT(ErrorOf(Edit("samples = 9", "samples = 301")),
              HasSubstr("calibration.samples = 301 is invalid: must be in [1, 300]"));
  EXPECT_THAT(ErrorOf(Edit("average_window = 3", "average_window = 0")),
              HasSubstr("calibration.average_window = 0 is invalid: must be in [1, 8]"));
}

TEST(ConfigTomlTest, BadEnumStrings) {
  const std::string e = ErrorOf(Edit("integrator = \"trapezoidal\"", "integrator = \"tustin\""));
  EXPECT_THAT(e, HasSubstr("pid.integrator = \"tustin\" is invalid"));
  EXPECT_THAT(e, HasSubstr("trapezoidal, forward_euler, backward_euler"));
  EXPECT_THAT(ErrorOf(Edit("\"integral_sum_correction\"", "\"clamp\"")), HasSubstr("pid.anti_windup = \"clamp\""));
  EXPECT_THAT(ErrorOf(Edit("derivative = \"backward_difference\"", "derivative = \"forward\"")),
              HasSubstr("pid.derivative"));
  EXPECT_THAT(ErrorOf(Edit("type = \"pid\"", "type = \"hinf\"")), HasSubstr("controller.type = \"hinf\""));
  EXPECT_THAT(ErrorOf(Edit("curve = \"sin2\"", "curve = \"linear\"")), HasSubstr("aom.curve = \"linear\""));
}

TEST(ConfigTomlTest, SyntaxErrorGivesTheLineNumber) {
  // The line of "ti_s = 0.0055014 ..." in the file (12 as shipped).
  const std::string& text = PaperToml();
  const std::size_t at = text.find("ti_s = 0.0055014");
  ASSERT_NE(at, std::string::npos);
  const long line = 1 + std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(at), '\n');
  const std::string e = ErrorOf(Edit("ti_s = 0.0055014", "ti_s = = 0.0055014"));
  EXPECT_THAT(e, HasSubstr("paper_pid.toml:" + std::to_string(line) + ":"));
  EXPECT_THAT(e, HasSubstr("TOML syntax error"));
  EXPECT_THAT(ErrorOf("[controller\n"), HasSubstr("paper_pid.toml:1:"));
}

TEST(ConfigTomlTest, SectionThatIsNotATable) {
  std::string text = PaperToml();
  text = "supervisor = 3\n" + text.substr(0, text.find("[supervisor]"));
  EXPECT_THAT(ErrorOf(text), HasSubstr("[supervisor] must be a table"));
}

TEST(ConfigTomlTest, OptionalTtIsReadWhenGiven) {
  const EngineConfig c = ParseEngineConfig(
      Edit("anti_windup = \"integral_sum_correction\"", "anti_windup = \"back_calculation\"\ntt_s = 0.002"));
  EXPECT_EQ(c.pid.anti_windup, control::AntiWindup::kBackCalculation);
  EXPECT_EQ(c.pid.tt_s, 0.002);
  EXPECT_THAT(
      ErrorOf(Edit("anti_windup = \"integral_sum_correction\"", "anti_windup = \"back_calculation\"\ntt_s = 0.0005")),
      HasSubstr("pid.tt_s"));
}

TEST(ConfigTomlTest, ToTomlRoundTripsThePaperConfig) {
  const EngineConfig a = ParseEngineConfig(PaperToml());
  const EngineConfig b = ParseEngineConfig(ToToml(a));
  ExpectSameConfig(a, b);
  const EngineConfig p = EngineConfig::Paper();
  ExpectSameConfig(p, ParseEngineConfig(ToToml(p)));
}

TEST(ConfigTomlTest, ToTomlRoundTripsEveryField) {
  EngineConfig c = EngineConfig::Paper();
  c.ts_s = 5e-4;
  c.pid.kp_mw_per_c = 1.0 / 3.0;
  c.pid.ti_s = 0.0123456789012345;
  c.pid.td_s = 1e-5;
  c.pid.integrator = control::IntegratorForm::kBackwardEuler;
  c.pid.anti_windup = control::AntiWindup::kBackCalculation;
  c.pid.tt_s = 2.5e-3;
  c.prefilter.num = {0.1, 0.2 / 3.0};
  c.prefilter.den = {1.0, -0.8};
  c.limits.power_max_mw = 99.5;
  c.limits.temperature_max_c = 61.25;
  c.limits.irradiation_max_ms = 250.0;
  c.calibration.start_temperature_c = 22.5;
  c.calibration.samples = 12;
  c.calibration.max_relative_spread = 0.15;
  c.calibration.grueneisen.offset = 0.004;
  c.calibration.grueneisen.slope_per_c = 0.0051;
  c.calibration.average_window = 4;
  c.aom.power_full_drive_mw = 140.0;
  c.supervisor.oa_timeout_ms = 1.5;
  c.supervisor.step_gap_max_ms = 3.0;
  c.Validate();
  ExpectSameConfig(c, ParseEngineConfig(ToToml(c)));
  for (auto form : {control::IntegratorForm::kTrapezoidal, control::IntegratorForm::kForwardEuler}) {
    c.pid.integrator = form;
    c.pid.anti_windup = control::AntiWindup::kNone;
    c.pid.tt_s = 0.0;
    ExpectSameConfig(c, ParseEngineConfig(ToToml(c)));
  }
}

TEST(ConfigTomlTest, ProvenanceIsKeptAndRoundTrips) {
  const std::string text = PaperToml() + "\n[provenance]\nsource = \"paper, Sec. 3\"\nsynthesised = 2024\n";
  const EngineConfig a = ParseEngineConfig(text);
  EXPECT_THAT(a.provenance, HasSubstr("paper, Sec. 3"));
  const EngineConfig b = ParseEngineConfig(ToToml(a));
  ExpectSameConfig(a, b);
}

TEST(ConfigTomlTest, NestedProvenanceRoundTrips) {
  // [provenance] is free-form: a sub-table must survive ToToml() too.
  const std::string text = PaperToml() + "\n[provenance]\ntool = \"synth.py\"\n\n[provenance.fit]\nbfr_pct = 91.76\n";
  const EngineConfig a = ParseEngineConfig(text);
  EngineConfig b;
  ASSERT_NO_THROW(b = ParseEngineConfig(ToToml(a))) << ToToml(a);
  EXPECT_EQ(a.provenance, b.provenance);
}

TEST(ConfigTomlTest, LoadFileNamesTheFile) {
  try {
    (void)LoadEngineConfigFile("/nonexistent/retherm/paper_pid.toml");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("/nonexistent/retherm/paper_pid.toml"));
  }
}

TEST(ConfigTomlTest, LoadFileRefusesADirectoryByName) {
  const std::string dir = ::testing::TempDir();
  try {
    (void)LoadEngineConfigFile(dir);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr(dir + ": is a directory, not a config file"));
  }
}

TEST(ConfigTomlTest, DescribeMentionsTheGains) {
  const std::string d = Describe(ParseEngineConfig(PaperToml(), "paper_pid.toml"));
  EXPECT_THAT(d, HasSubstr("paper_pid.toml"));
  EXPECT_THAT(d, HasSubstr("Kp = 2.0673"));
  EXPECT_THAT(d, HasSubstr("trapezoidal"));
  EXPECT_THAT(d, HasSubstr("P_max = 120 mW"));
}

}  // namespace
}  // namespace retherm::io

namespace retherm::io {
namespace {

TEST(ConfigTomlPlausibilityTest, OptionalFieldsDefaultToTheBandsPhysicsAndLoadWhenGiven) {
  const engine::EngineConfig d = ParseEngineConfig(PaperToml());
  EXPECT_EQ(d.supervisor.max_rate_c_per_ms, 12.0);
  EXPECT_EQ(d.supervisor.plausibility_margin_c, 4.0);
  EXPECT_EQ(d.supervisor.implausible_fault_count, 3);
  const engine::EngineConfig c =
      ParseEngineConfig(Edit("step_gap_max_ms = 5.0",
                             "step_gap_max_ms = 5.0\nmax_rate_c_per_ms = 20.0\nplausibility_margin_c = 2.5\n"
                             "implausible_fault_count = 5"));
  EXPECT_EQ(c.supervisor.max_rate_c_per_ms, 20.0);
  EXPECT_EQ(c.supervisor.plausibility_margin_c, 2.5);
  EXPECT_EQ(c.supervisor.implausible_fault_count, 5);
  // And they survive the round trip through ToToml.
  const engine::EngineConfig r = ParseEngineConfig(ToToml(c));
  EXPECT_EQ(r.supervisor.max_rate_c_per_ms, 20.0);
  EXPECT_EQ(r.supervisor.implausible_fault_count, 5);
}

TEST(ConfigTomlPlausibilityTest, OutOfRangeOrWrongTypeIsRefusedByName) {
  EXPECT_THAT(ErrorOf(Edit("step_gap_max_ms = 5.0", "step_gap_max_ms = 5.0\nmax_rate_c_per_ms = 0.0")),
              HasSubstr("supervisor.max_rate_c_per_ms"));
  EXPECT_THAT(ErrorOf(Edit("step_gap_max_ms = 5.0", "step_gap_max_ms = 5.0\nplausibility_margin_c = nan")),
              HasSubstr("supervisor.plausibility_margin_c"));
  EXPECT_THAT(ErrorOf(Edit("step_gap_max_ms = 5.0", "step_gap_max_ms = 5.0\nimplausible_fault_count = 0")),
              HasSubstr("supervisor.implausible_fault_count"));
  EXPECT_THAT(ErrorOf(Edit("step_gap_max_ms = 5.0", "step_gap_max_ms = 5.0\nimplausible_fault_count = 2.5")),
              HasSubstr("supervisor.implausible_fault_count must be an integer"));
}

}  // namespace
}  // namespace retherm::io

namespace retherm::io {
namespace {

// Non-ASCII text never reaches the TOML parser (toml++ 3.3 reaches __builtin_unreachable() on some of it:
// fuzz_config found a non-ASCII bare key "\xd0\xa5=", then one after a backslash in a string, then one after an
// invalid number): refused with its line and column, comments and strings included.
TEST(ConfigTomlTest, NonAsciiTextIsRefusedWithItsPlaceBeforeTheParser) {
  EXPECT_THAT(ErrorOf("\xd0\xa5="), HasSubstr("paper_pid.toml:1:1: a non-ASCII byte 0xD0"));
  EXPECT_THAT(ErrorOf("\xcc\xaa"), HasSubstr("paper_pid.toml:1:1: a non-ASCII byte 0xCC"));
  EXPECT_THAT(ErrorOf(" \"\"\"\n\\\xc2\xa7\"\"\"\n"), HasSubstr("paper_pid.toml:2:2: a non-ASCII byte 0xC2"));
  EXPECT_THAT(ErrorOf("den = [1.0, -1rrr'\xd0\x9d"
                      "2V\n'acc']e"),
              HasSubstr("paper_pid.toml:1:19: a non-ASCII byte"));
  EXPECT_THAT(ErrorOf(PaperToml() + "\n# 40 \xc2\xb0"
                                    "C\n"),
              HasSubstr("must be ASCII text, comments included"));
  EXPECT_THAT(ErrorOf("# \xff\n"), HasSubstr("paper_pid.toml:1:3: a non-ASCII byte 0xFF"));
  // A non-ASCII character written as an escape is TOML in ASCII, and passes (as retherm-synth writes them).
  const std::string escaped = PaperToml() + "\n[provenance]\nnote = \"\\u00e9t\\u00e9 \\\"q\\\" \\u00b0C\"\n";
  EXPECT_NO_THROW((void)ParseEngineConfig(escaped, "ok.toml"));
}

}  // namespace
}  // namespace retherm::io
