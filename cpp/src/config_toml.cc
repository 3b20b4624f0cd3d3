#include "retherm/io/config_toml.h"

#include <toml++/toml.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <set>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "retherm/enum_names.h"

namespace retherm::io {
namespace {

using engine::EngineConfig;

std::string Fmt(double v) {
  std::ostringstream s;
  s << std::setprecision(17) << v;
  std::string t = s.str();
  if (t.find_first_of(".eEn") == std::string::npos) t += ".0";  // keep it a TOML float
  return t;
}

class Reader {
 public:
  Reader(const toml::table& root, std::string source) : root_(root), source_(std::move(source)) {}

  const toml::table& Section(const std::string& name) {
    const toml::node* n = root_.get(name);
    if (!n) Fail("missing section [" + name + "]");
    if (!n->is_table()) Fail("[" + name + "] must be a table");
    return *n->as_table();
  }

  double Number(const toml::table& t, const std::string& section, const std::string& key) {
    const toml::node* n = t.get(key);
    const std::string field = section + "." + key;
    if (!n) Fail("missing field " + field);
    if (auto f = n->value<double>()) {
      if (!std::isfinite(*f)) Fail(field + " = " + Fmt(*f) + " is invalid: must be a finite number");
      return *f;
    }
    Fail(field + " must be a number");
  }

  /// The boolean field `key` (true or false, nothing else).
  bool Boolean(const toml::table& t, const std::string& section, const std::string& key) {
    const toml::node* n = t.get(key);
    const std::string field = section + "." + key;
    if (!n) Fail("missing field " + field);
    if (!n->is_boolean()) Fail(field + " must be true or false");
    return *n->value<bool>();
  }

  /// The integer field `key`, which must be in [lo, hi] (the field's own
  /// range, checked here on the 64-bit value TOML holds, so that a value
  /// beyond int is refused with that range rather than int's).
  int Integer(const toml::table& t, const std::string& section, const std::string& key, int lo, int hi) {
    const toml::node* n = t.get(key);
    const std::string field = section + "." + key;
    if (!n) Fail("missing field " + field);
    if (!n->is_integer()) Fail(field + " must be an integer");
    const int64_t v = *n->value<int64_t>();
    if (v < lo || v > hi) {
      Fail(field + " = " + std::to_string(v) + " is invalid: must be in [" + std::to_string(lo) + ", " +
           std::to_string(hi) + "]");
    }
    return static_cast<int>(v);
  }

  std::string String(const toml::table& t, const std::string& section, const std::string& key) {
    const toml::node* n = t.get(key);
    const std::string field = section + "." + key;
    if (!n) Fail("missing field " + field);
    if (!n->is_string()) Fail(field + " must be a string");
    return *n->value<std::string>();
  }

  std::vector<double> Array(const toml::table& t, const std::string& section, const std::string& key) {
    const toml::node* n = t.get(key);
    const std::string field = section + "." + key;
    if (!n) Fail("missing field " + field);
    if (!n->is_array()) Fail(field + " must be an array of numbers");
    std::vector<double> v;
    for (const toml::node& e : *n->as_array()) {
      auto f = e.value<double>();
      if (!f) Fail(field + " must be an array of numbers");
      v.push_back(*f);
    }
    return v;
  }

  void OnlyKeys(const toml::table& t, const std::string& section, const std::set<std::string>& allowed) {
    for (const auto& [k, v] : t) {
      const std::string key(k.str());
      if (!allowed.count(key)) {
        std::string list;
        for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
        Fail("unknown field " + section + "." + key + " (allowed: " + list + ")");
      }
    }
  }

  [[noreturn]] void Fail(const std::string& what) const { throw std::invalid_argument(source_ + ": " + what); }
  const std::string& source() const { return source_; }

 private:
  const toml::table& root_;
  std::string source_;
};

/// The value named `value` in `table` (retherm/enum_names.h), or a failure
/// that lists the names in the table's order.
template <typename Enum, std::size_t N>
Enum ParseEnum(const Reader& r, const std::string& field, const std::string& value, const EnumName<Enum> (&table)[N]) {
  Enum e{};
  if (ValueOf(table, value, &e)) return e;
  std::string list;
  for (const EnumName<Enum>& n : table) list += (list.empty() ? "" : ", ") + std::string(n.name);
  r.Fail(field + " = \"" + value + "\" is invalid: must be one of " + list);
}

// Refuses, with its line and column, any byte that is not ASCII. The TOML parser (toml++ 3.3, Debian 12)
// reaches __builtin_unreachable() when it tests some non-ASCII characters for whitespace (found by
// fuzz_config: a non-ASCII bare key, a non-ASCII character after a backslash in a string, after an invalid
// number; upstream issues 190 and 295): undefined behaviour, which a scan of where the parser would test
// such a character cannot rule out on invalid input. An engine config is ASCII (the shipped ones and those
// `retherm-synth` writes, its strings escaped as \uXXXX, are), so non-ASCII text never reaches the parser.
void CheckAscii(std::string_view text, const std::string& source) {
  std::size_t line = 1, column = 1;
  for (const char ch : text) {
    const auto b = static_cast<unsigned char>(ch);
    if (b >= 0x80) {
      char what[64];
      std::snprintf(what, sizeof what, "a non-ASCII byte 0x%02X", b);
      std::ostringstream s;
      s << source << ":" << line << ":" << column << ": " << what
        << ": the engine's config must be ASCII text, comments included (write a non-ASCII character in a"
           " string as a \\uXXXX escape); this build's TOML parser mishandles some of them";
      throw std::invalid_argument(s.str());
    }
    if (ch == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
  }
}

}  // namespace

EngineConfig ParseEngineConfig(std::string_view toml_text, const std::string& source) {
  CheckAscii(toml_text, source);
  toml::table root;
  try {
    root = toml::parse(toml_text, source);
  } catch (const toml::parse_error& e) {
    std::ostringstream s;
    s << source << ":" << e.source().begin.line << ":" << e.source().begin.column
      << ": TOML syntax error: " << e.description();
    throw std::invalid_argument(s.str());
  }
  Reader r(root, source);
  for (const auto& [k, v] : root) {
    static const std::set<std::string> kSections{"controller",  "pid",  "prefilter",  "limits",
                                                 "calibration", "aom",  "supervisor", "model_based",
                                                 "interlock",   "dose", "provenance"};
    if (!kSections.count(std::string(k.str()))) {
      r.Fail("unknown section [" + std::string(k.str()) +
             "] (allowed: controller, pid, prefilter, limits, calibration, aom, supervisor, model_based, interlock, "
             "dose, provenance)");
    }
  }
  EngineConfig c;
  c.source = source;

  const toml::table& ctl = r.Section("controller");
  r.OnlyKeys(ctl, "controller", {"ts_s", "type"});
  c.ts_s = r.Number(ctl, "controller", "ts_s");
  const std::string type = r.String(ctl, "controller", "type");
  c.controller_type = ParseEnum(r, "controller.type", type, engine::kControllerTypeNames);
  if (c.controller_type == engine::ControllerType::kModelBased) {
    const toml::table& mb = r.Section("model_based");
    r.OnlyKeys(mb, "model_based",
               {"tau_min_ms",
                "tau_max_ms",
                "kappa_min_c_per_mw",
                "kappa_max_c_per_mw",
                "slope_c_per_mw_s",
                "intercept_c_per_mw",
                "band_c_per_mw",
                "margin_rel",
                "n_tau",
                "noise_c",
                "noise_max_c",
                "memory_ms",
                "plausibility",
                "prior_weight",
                "overshoot_margin_rel",
                "overshoot_margin_c",
                "target_bias_rel",
                "target_bias_c",
                "trim_time_ms",
                "offset_max_rel",
                "max_dead_time_us",
                "dead_time_margin_us",
                "dead_time_policy"});
    control::ModelBasedConfig& m = c.model_based;
    m.tau_min_ms = r.Number(mb, "model_based", "tau_min_ms");
    m.tau_max_ms = r.Number(mb, "model_based", "tau_max_ms");
    m.kappa_min_c_per_mw = r.Number(mb, "model_based", "kappa_min_c_per_mw");
    m.kappa_max_c_per_mw = r.Number(mb, "model_based", "kappa_max_c_per_mw");
    m.slope_c_per_mw_s = r.Number(mb, "model_based", "slope_c_per_mw_s");
    m.intercept_c_per_mw = r.Number(mb, "model_based", "intercept_c_per_mw");
    m.band_c_per_mw = r.Number(mb, "model_based", "band_c_per_mw");
    m.margin_rel = r.Number(mb, "model_based", "margin_rel");
    m.n_tau =
        r.Integer(mb, "model_based", "n_tau", control::ModelBasedConfig::kNTauMin, control::ModelBasedConfig::kNTauMax);
    m.noise_c = r.Number(mb, "model_based", "noise_c");
    m.noise_max_c = r.Number(mb, "model_based", "noise_max_c");
    m.memory_ms = r.Number(mb, "model_based", "memory_ms");
    m.plausibility = r.Number(mb, "model_based", "plausibility");
    m.prior_weight = r.Number(mb, "model_based", "prior_weight");
    m.overshoot_margin_rel = r.Number(mb, "model_based", "overshoot_margin_rel");
    m.overshoot_margin_c = r.Number(mb, "model_based", "overshoot_margin_c");
    m.target_bias_rel = r.Number(mb, "model_based", "target_bias_rel");
    m.target_bias_c = r.Number(mb, "model_based", "target_bias_c");
    m.trim_time_ms = r.Number(mb, "model_based", "trim_time_ms");
    m.offset_max_rel = r.Number(mb, "model_based", "offset_max_rel");
    // The dead-time fields are optional (configs written before they existed keep their meaning
    // with the defaults: plan with the measured dead time, the PID above 850 us).
    if (mb.contains("max_dead_time_us")) m.max_dead_time_us = r.Number(mb, "model_based", "max_dead_time_us");
    if (mb.contains("dead_time_margin_us")) {
      m.dead_time_margin_us = r.Number(mb, "model_based", "dead_time_margin_us");
    }
    if (mb.contains("dead_time_policy")) {
      m.dead_time_policy = ParseEnum(r, "model_based.dead_time_policy", r.String(mb, "model_based", "dead_time_policy"),
                                     control::kDeadTimePolicyNames);
    }
  } else if (root.get("model_based")) {
    r.Fail("[model_based] is given but controller.type = \"" + type + "\": set type = \"model_based\" or remove it");
  }

  const toml::table& pid = r.Section("pid");
  r.OnlyKeys(pid, "pid", {"kp_mw_per_c", "ti_s", "td_s", "integrator", "derivative", "anti_windup", "tt_s"});
  c.pid.kp_mw_per_c = r.Number(pid, "pid", "kp_mw_per_c");
  c.pid.ti_s = r.Number(pid, "pid", "ti_s");
  c.pid.td_s = r.Number(pid, "pid", "td_s");
  c.pid.integrator = ParseEnum(r, "pid.integrator", r.String(pid, "pid", "integrator"), control::kIntegratorFormNames);
  c.pid.derivative = ParseEnum(r, "pid.derivative", r.String(pid, "pid", "derivative"), control::kDerivativeFormNames);
  c.pid.anti_windup = ParseEnum(r, "pid.anti_windup", r.String(pid, "pid", "anti_windup"), control::kAntiWindupNames);
  if (c.pid.anti_windup == control::AntiWindup::kBackCalculation) {
    c.pid.tt_s = r.Number(pid, "pid", "tt_s");
  } else if (pid.get("tt_s")) {
    c.pid.tt_s = r.Number(pid, "pid", "tt_s");
  }

  const toml::table& pf = r.Section("prefilter");
  r.OnlyKeys(pf, "prefilter", {"num", "den"});
  c.prefilter.num = r.Array(pf, "prefilter", "num");
  c.prefilter.den = r.Array(pf, "prefilter", "den");

  const toml::table& lim = r.Section("limits");
  r.OnlyKeys(lim, "limits",
             {"power_max_mw", "temperature_max_c", "irradiation_max_ms", "command_lease_max_ms", "lease_margin_c"});
  c.limits.power_max_mw = r.Number(lim, "limits", "power_max_mw");
  c.limits.temperature_max_c = r.Number(lim, "limits", "temperature_max_c");
  c.limits.irradiation_max_ms = r.Number(lim, "limits", "irradiation_max_ms");
  if (lim.contains("command_lease_max_ms")) {
    c.limits.command_lease_max_ms = r.Number(lim, "limits", "command_lease_max_ms");
  }
  if (lim.contains("lease_margin_c")) c.limits.lease_margin_c = r.Number(lim, "limits", "lease_margin_c");

  const toml::table& cal = r.Section("calibration");
  r.OnlyKeys(cal, "calibration",
             {"start_temperature_c", "samples", "max_relative_spread", "grueneisen_offset", "grueneisen_slope_per_c",
              "average_window"});
  c.calibration.start_temperature_c = r.Number(cal, "calibration", "start_temperature_c");
  c.calibration.samples = r.Integer(cal, "calibration", "samples", engine::CalibrationConfig::kSamplesMin,
                                    engine::CalibrationConfig::kSamplesMax);
  c.calibration.max_relative_spread = r.Number(cal, "calibration", "max_relative_spread");
  c.calibration.grueneisen.offset = r.Number(cal, "calibration", "grueneisen_offset");
  c.calibration.grueneisen.slope_per_c = r.Number(cal, "calibration", "grueneisen_slope_per_c");
  c.calibration.average_window =
      r.Integer(cal, "calibration", "average_window", engine::CalibrationConfig::kAverageWindowMin,
                engine::CalibrationConfig::kAverageWindowMax);

  const toml::table& aom = r.Section("aom");
  r.OnlyKeys(aom, "aom", {"curve", "power_full_drive_mw"});
  const std::string curve = r.String(aom, "aom", "curve");
  if (curve != "sin2") r.Fail("aom.curve = \"" + curve + "\" is invalid: must be one of sin2");
  c.aom.power_full_drive_mw = r.Number(aom, "aom", "power_full_drive_mw");

  const toml::table& sup = r.Section("supervisor");
  r.OnlyKeys(sup, "supervisor",
             {"oa_timeout_ms", "step_gap_max_ms", "max_rate_c_per_ms", "plausibility_margin_c",
              "implausible_fault_count", "expired_lease_is_fault"});
  c.supervisor.oa_timeout_ms = r.Number(sup, "supervisor", "oa_timeout_ms");
  c.supervisor.step_gap_max_ms = r.Number(sup, "supervisor", "step_gap_max_ms");
  if (sup.contains("expired_lease_is_fault")) {
    c.supervisor.expired_lease_is_fault = r.Boolean(sup, "supervisor", "expired_lease_is_fault");
  }
  // The plausibility fields are optional (their defaults are the physics of the band).
  if (sup.contains("max_rate_c_per_ms")) {
    c.supervisor.max_rate_c_per_ms = r.Number(sup, "supervisor", "max_rate_c_per_ms");
  }
  if (sup.contains("plausibility_margin_c")) {
    c.supervisor.plausibility_margin_c = r.Number(sup, "supervisor", "plausibility_margin_c");
  }
  if (sup.contains("implausible_fault_count")) {
    c.supervisor.implausible_fault_count =
        r.Integer(sup, "supervisor", "implausible_fault_count", engine::SupervisorConfig::kImplausibleFaultCountMin,
                  engine::SupervisorConfig::kImplausibleFaultCountMax);
  }

  // [interlock] is optional: without it a bench without the hardware (required = false).
  if (const toml::node* il = root.get("interlock")) {
    if (!il->is_table()) r.Fail("[interlock] must be a table");
    const toml::table& it = *il->as_table();
    r.OnlyKeys(it, "interlock", {"required", "timeout_ms", "arming_delay_ms"});
    if (it.contains("required")) c.interlock.required = r.Boolean(it, "interlock", "required");
    if (it.contains("timeout_ms")) c.interlock.timeout_ms = r.Number(it, "interlock", "timeout_ms");
    if (it.contains("arming_delay_ms")) c.interlock.arming_delay_ms = r.Number(it, "interlock", "arming_delay_ms");
  }

  // [dose] is optional: without it the constants of Schlott et al. 2012 (thermal_dose.h).
  if (const toml::node* d = root.get("dose")) {
    if (!d->is_table()) r.Fail("[dose] must be a table");
    const toml::table& dt = *d->as_table();
    r.OnlyKeys(dt, "dose",
               {"arrhenius_a_per_s", "activation_energy_j_per_mol", "tissue_rise_factor", "tissue_offset_c",
                "calibration_samples"});
    if (dt.contains("arrhenius_a_per_s")) c.dose.arrhenius_a_per_s = r.Number(dt, "dose", "arrhenius_a_per_s");
    if (dt.contains("activation_energy_j_per_mol")) {
      c.dose.activation_energy_j_per_mol = r.Number(dt, "dose", "activation_energy_j_per_mol");
    }
    if (dt.contains("tissue_rise_factor")) c.dose.tissue_rise_factor = r.Number(dt, "dose", "tissue_rise_factor");
    if (dt.contains("tissue_offset_c")) c.dose.tissue_offset_c = r.Number(dt, "dose", "tissue_offset_c");
    if (dt.contains("calibration_samples")) {  // 0: the calibration's own
      c.dose.calibration_samples =
          r.Integer(dt, "dose", "calibration_samples", 0, engine::CalibrationConfig::kSamplesMax);
    }
  }

  if (const toml::node* prov = root.get("provenance")) {
    if (!prov->is_table()) r.Fail("[provenance] must be a table");
    // Kept as TOML text with the section header itself, so that nested
    // tables keep their full path ([provenance.fit]).
    toml::table wrapper;
    wrapper.insert("provenance", *prov->as_table());
    std::ostringstream s;
    s << wrapper;
    c.provenance = s.str();
  }

  try {
    c.Validate();
  } catch (const std::invalid_argument& e) {
    r.Fail(e.what());
  }
  return c;
}

EngineConfig LoadEngineConfigFile(const std::string& path) {
  // An ifstream opens a directory and reads it as empty text, which would be
  // reported as its first missing section.
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    throw std::invalid_argument(path + ": is a directory, not a config file");
  }
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::invalid_argument(path + ": cannot open the config file");
  std::ostringstream s;
  s << f.rdbuf();
  if (f.bad()) throw std::invalid_argument(path + ": cannot read the config file");
  return ParseEngineConfig(s.str(), path);
}

std::string ToToml(const EngineConfig& c) {
  auto arr = [](const std::vector<double>& v) {
    std::string s = "[";
    for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + Fmt(v[i]);
    return s + "]";
  };
  std::ostringstream s;
  s << "[controller]\ntype = \"" << engine::ToString(c.controller_type) << "\"\nts_s = " << Fmt(c.ts_s) << "\n\n";
  s << "[pid]\nkp_mw_per_c = " << Fmt(c.pid.kp_mw_per_c) << "\nti_s = " << Fmt(c.pid.ti_s)
    << "\ntd_s = " << Fmt(c.pid.td_s) << "\nintegrator = \"" << control::ToString(c.pid.integrator)
    << "\"\nderivative = \"" << control::ToString(c.pid.derivative) << "\"\nanti_windup = \""
    << control::ToString(c.pid.anti_windup) << "\"\n";
  if (c.pid.anti_windup == control::AntiWindup::kBackCalculation || c.pid.tt_s != 0.0) {
    s << "tt_s = " << Fmt(c.pid.tt_s) << "\n";
  }
  s << "\n[prefilter]\nnum = " << arr(c.prefilter.num) << "\nden = " << arr(c.prefilter.den) << "\n\n";
  s << "[limits]\npower_max_mw = " << Fmt(c.limits.power_max_mw)
    << "\ntemperature_max_c = " << Fmt(c.limits.temperature_max_c)
    << "\nirradiation_max_ms = " << Fmt(c.limits.irradiation_max_ms)
    << "\ncommand_lease_max_ms = " << Fmt(c.limits.command_lease_max_ms)
    << "\nlease_margin_c = " << Fmt(c.limits.lease_margin_c) << "\n\n";
  s << "[calibration]\nstart_temperature_c = " << Fmt(c.calibration.start_temperature_c)
    << "\nsamples = " << c.calibration.samples << "\nmax_relative_spread = " << Fmt(c.calibration.max_relative_spread)
    << "\ngrueneisen_offset = " << Fmt(c.calibration.grueneisen.offset)
    << "\ngrueneisen_slope_per_c = " << Fmt(c.calibration.grueneisen.slope_per_c)
    << "\naverage_window = " << c.calibration.average_window << "\n\n";
  s << "[aom]\ncurve = \"sin2\"\npower_full_drive_mw = " << Fmt(c.aom.power_full_drive_mw) << "\n\n";
  s << "[supervisor]\noa_timeout_ms = " << Fmt(c.supervisor.oa_timeout_ms)
    << "\nstep_gap_max_ms = " << Fmt(c.supervisor.step_gap_max_ms)
    << "\nmax_rate_c_per_ms = " << Fmt(c.supervisor.max_rate_c_per_ms)
    << "\nplausibility_margin_c = " << Fmt(c.supervisor.plausibility_margin_c)
    << "\nimplausible_fault_count = " << c.supervisor.implausible_fault_count
    << "\nexpired_lease_is_fault = " << (c.supervisor.expired_lease_is_fault ? "true" : "false") << "\n";
  s << "\n[interlock]\nrequired = " << (c.interlock.required ? "true" : "false")
    << "\ntimeout_ms = " << Fmt(c.interlock.timeout_ms) << "\narming_delay_ms = " << Fmt(c.interlock.arming_delay_ms)
    << "\n";
  s << "\n[dose]\narrhenius_a_per_s = " << Fmt(c.dose.arrhenius_a_per_s)
    << "\nactivation_energy_j_per_mol = " << Fmt(c.dose.activation_energy_j_per_mol)
    << "\ntissue_rise_factor = " << Fmt(c.dose.tissue_rise_factor)
    << "\ntissue_offset_c = " << Fmt(c.dose.tissue_offset_c) << "\ncalibration_samples = " << c.dose.calibration_samples
    << "\n";
  if (c.controller_type == engine::ControllerType::kModelBased) {
    const control::ModelBasedConfig& m = c.model_based;
    s << "\n[model_based]\ntau_min_ms = " << Fmt(m.tau_min_ms) << "\ntau_max_ms = " << Fmt(m.tau_max_ms)
      << "\nkappa_min_c_per_mw = " << Fmt(m.kappa_min_c_per_mw)
      << "\nkappa_max_c_per_mw = " << Fmt(m.kappa_max_c_per_mw) << "\nslope_c_per_mw_s = " << Fmt(m.slope_c_per_mw_s)
      << "\nintercept_c_per_mw = " << Fmt(m.intercept_c_per_mw) << "\nband_c_per_mw = " << Fmt(m.band_c_per_mw)
      << "\nmargin_rel = " << Fmt(m.margin_rel) << "\nn_tau = " << m.n_tau << "\nnoise_c = " << Fmt(m.noise_c)
      << "\nnoise_max_c = " << Fmt(m.noise_max_c) << "\nmemory_ms = " << Fmt(m.memory_ms)
      << "\nplausibility = " << Fmt(m.plausibility) << "\nprior_weight = " << Fmt(m.prior_weight)
      << "\novershoot_margin_rel = " << Fmt(m.overshoot_margin_rel)
      << "\novershoot_margin_c = " << Fmt(m.overshoot_margin_c) << "\ntarget_bias_rel = " << Fmt(m.target_bias_rel)
      << "\ntarget_bias_c = " << Fmt(m.target_bias_c) << "\ntrim_time_ms = " << Fmt(m.trim_time_ms)
      << "\noffset_max_rel = " << Fmt(m.offset_max_rel) << "\nmax_dead_time_us = " << Fmt(m.max_dead_time_us)
      << "\ndead_time_margin_us = " << Fmt(m.dead_time_margin_us) << "\ndead_time_policy = \""
      << control::ToString(m.dead_time_policy) << "\"\n";
  }
  if (!c.provenance.empty()) s << "\n" << c.provenance << "\n";
  return s.str();
}

std::string Describe(const EngineConfig& c) {
  std::ostringstream s;
  s << std::setprecision(6);
  s << "config: " << c.source << "\n";
  if (c.controller_type == engine::ControllerType::kModelBased) {
    const control::ModelBasedConfig& m = c.model_based;
    s << "  controller  : model_based (multiple-model, PID as bumpless fallback), Ts = " << c.ts_s * 1e3 << " ms\n";
    s << "  model_based : band tau [" << m.tau_min_ms << ", " << m.tau_max_ms << "] ms, kappa = " << m.slope_c_per_mw_s
      << " tau_s + " << m.intercept_c_per_mw << " +- " << m.band_c_per_mw << " clipped to [" << m.kappa_min_c_per_mw
      << ", " << m.kappa_max_c_per_mw << "] degC/mW, widened by " << m.margin_rel * 100.0 << " %\n";
    s << "                " << m.n_tau << " time constants (kappa by least squares), noise " << m.noise_c
      << " degC per OA sample (explained up to " << m.noise_max_c << "), memory " << m.memory_ms
      << " ms, plausibility chi2 " << m.plausibility << ", prior " << m.prior_weight << " at the widened edge\n";
    s << "                overshoot margin " << m.overshoot_margin_rel * 100.0 << " % of the rise + "
      << m.overshoot_margin_c << " degC, approach bias " << m.target_bias_rel * 100.0 << " % + " << m.target_bias_c
      << " degC, trim " << m.trim_time_ms << " ms, offset <= " << m.offset_max_rel * 100.0
      << " % of the rise + 1 degC\n";
    s << "                dead time: planned with the measured one (p99 + " << m.dead_time_margin_us << " us); above "
      << m.max_dead_time_us << " us or unmeasured: "
      << (m.dead_time_policy == control::DeadTimePolicy::kPid ? "the PID runs the shot" : "the shot is rejected")
      << "\n";
    s << "  fallback pid: Kp";
  } else {
    s << "  controller  : PID, Ts = " << c.ts_s * 1e3 << " ms\n";
    s << "  pid         : Kp";
  }
  s << " = " << c.pid.kp_mw_per_c << " mW/degC, Ti = " << c.pid.ti_s * 1e3 << " ms (" << c.pid.ti_s / 60.0
    << " min), Td = " << c.pid.td_s * 1e3 << " ms (" << c.pid.td_s / 60.0 << " min)\n";
  s << "                integrator " << control::ToString(c.pid.integrator) << ", derivative "
    << control::ToString(c.pid.derivative) << ", anti-windup " << control::ToString(c.pid.anti_windup);
  if (c.pid.anti_windup == control::AntiWindup::kBackCalculation) s << " (Tt = " << c.pid.tt_s * 1e3 << " ms)";
  s << "\n  prefilter   : W_R(z) = [";
  for (size_t i = 0; i < c.prefilter.num.size(); ++i) s << (i ? ", " : "") << c.prefilter.num[i];
  s << "] / [";
  for (size_t i = 0; i < c.prefilter.den.size(); ++i) s << (i ? ", " : "") << c.prefilter.den[i];
  s << "]  (descending powers of z)\n";
  s << "  limits      : P_max = " << c.limits.power_max_mw << " mW, T_max = " << c.limits.temperature_max_c
    << " degC, irradiation <= " << c.limits.irradiation_max_ms << " ms; each command leased for at most "
    << c.limits.command_lease_max_ms << " ms (the hottest plausible site kept below aim + " << c.limits.lease_margin_c
    << " degC)\n";
  s << "  calibration : " << c.calibration.samples << " OA samples at " << c.calibration.start_temperature_c
    << " degC (spread <= " << c.calibration.max_relative_spread << "), Gamma(T) = " << c.calibration.grueneisen.offset
    << " + " << c.calibration.grueneisen.slope_per_c << " T, mean of " << c.calibration.average_window
    << " samples per step\n";
  s << "  aom         : P = " << c.aom.power_full_drive_mw << " mW * sin^2(pi/2 v)\n";
  s << "  supervisor  : OA timeout " << c.supervisor.oa_timeout_ms
    << " ms, step gap <= " << c.supervisor.step_gap_max_ms << " ms; a sample changing faster than "
    << c.supervisor.max_rate_c_per_ms << " degC/ms + " << c.supervisor.plausibility_margin_c << " degC is rejected, "
    << c.supervisor.implausible_fault_count << " in 10 ms is a fault\n";
  s << "  interlock   : "
    << (c.interlock.required ? "required (key, E-stop, foot switch; a message fresher than " : "not required (")
    << c.interlock.timeout_ms << " ms, READY " << c.interlock.arming_delay_ms << " ms after the key)\n";
  s << "  dose        : Omega = integral of " << c.dose.arrhenius_a_per_s << " exp(-"
    << c.dose.activation_energy_j_per_mol << " / (R T)) dt, T = T0 + " << c.dose.tissue_rise_factor << " (T_OA - T0) + "
    << c.dose.tissue_offset_c << " degC";
  if (c.dose.calibration_samples > 0) {
    s << "; a dose-guided shot calibrates on " << c.dose.calibration_samples << " OA samples ("
      << c.dose.calibration_samples / 3.0 << " ms with the laser off at 3 kHz)";
  }
  s << "\n";
  if (!c.provenance.empty()) s << "  provenance  :\n" << c.provenance << "\n";
  return s.str();
}

}  // namespace retherm::io
