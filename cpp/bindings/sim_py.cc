#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "bindings.h"
#include "retherm/enum_names.h"
#include "retherm/plant/probe_fault.h"
#include "retherm/sim/shot_simulation.h"

namespace retherm::bindings {

void DefineSim(py::module_& m) {
  using namespace retherm::sim;
  py::enum_<JitterKind>(m, "JitterKind")
      .value("kUniform", JitterKind::kUniform)
      .value("kExponential", JitterKind::kExponential);
  py::enum_<StallKind>(m, "StallKind")
      .value("kEngine", StallKind::kEngine)
      .value("kSamples", StallKind::kSamples)
      .value("kEither", StallKind::kEither);
  // The probe's faults (plant/probe_fault.h), as retherm-plant --inject injects them.
  py::enum_<plant::ProbeFaultKind>(m, "ProbeFaultKind")
      .value("kNone", plant::ProbeFaultKind::kNone)
      .value("kSilence", plant::ProbeFaultKind::kSilence)
      .value("kNan", plant::ProbeFaultKind::kNan)
      .value("kInf", plant::ProbeFaultKind::kInf)
      .value("kZeroEnergy", plant::ProbeFaultKind::kZeroEnergy)
      .value("kNegative", plant::ProbeFaultKind::kNegative)
      .value("kZeroAmplitude", plant::ProbeFaultKind::kZeroAmplitude)
      .value("kSpike", plant::ProbeFaultKind::kSpike)
      .value("kDuplicate", plant::ProbeFaultKind::kDuplicate)
      .value("kBack", plant::ProbeFaultKind::kBack)
      .value("kGap", plant::ProbeFaultKind::kGap);
  {
    py::dict names;  // {name: kind} as --inject spells them, from the table ParseProbeFaultKind reads
    for (const EnumName<plant::ProbeFaultKind>& e : plant::kProbeFaultKindNames) names[py::str(e.name)] = e.value;
    m.attr("PROBE_FAULT_KIND_NAMES") = names;
  }
  py::class_<plant::ProbeFaultPlan>(m, "ProbeFaultPlan")
      .def(py::init<>())
      .def_readwrite("kind", &plant::ProbeFaultPlan::kind)
      .def_readwrite("at_ms", &plant::ProbeFaultPlan::at_ms)
      .def_readwrite("count", &plant::ProbeFaultPlan::count)
      .def_readwrite("resume_ms", &plant::ProbeFaultPlan::resume_ms);
  py::class_<ShotSimulationOptions>(m, "ShotSimulationOptions")
      .def(py::init<>())
      .def_readwrite("oa_per_step", &ShotSimulationOptions::oa_per_step)
      .def_readwrite("idle_ms_before", &ShotSimulationOptions::idle_ms_before)
      .def_readwrite("extra_ms_after", &ShotSimulationOptions::extra_ms_after)
      .def_readwrite("drop_pulse", &ShotSimulationOptions::drop_pulse)
      .def_readwrite("stop_pulses_at", &ShotSimulationOptions::stop_pulses_at)
      .def_readwrite("calibration_noise_free", &ShotSimulationOptions::calibration_noise_free)
      .def_readwrite("slow_mode_fraction", &ShotSimulationOptions::slow_mode_fraction)
      .def_readwrite("slow_mode_tau_factor", &ShotSimulationOptions::slow_mode_tau_factor)
      .def_readwrite("power_scale", &ShotSimulationOptions::power_scale)
      .def_readwrite("kappa_drift_rel", &ShotSimulationOptions::kappa_drift_rel)
      .def_readwrite("probe_gain", &ShotSimulationOptions::probe_gain)
      .def_readwrite("sample_latency_us", &ShotSimulationOptions::sample_latency_us)
      .def_readwrite("sample_jitter_us", &ShotSimulationOptions::sample_jitter_us)
      .def_readwrite("actuation_delay_us", &ShotSimulationOptions::actuation_delay_us)
      .def_readwrite("actuation_jitter_us", &ShotSimulationOptions::actuation_jitter_us)
      .def_readwrite("jitter_kind", &ShotSimulationOptions::jitter_kind)
      .def_readwrite("pulse_loss", &ShotSimulationOptions::pulse_loss)
      .def_readwrite("stall_rate_hz", &ShotSimulationOptions::stall_rate_hz)
      .def_readwrite("stall_min_ms", &ShotSimulationOptions::stall_min_ms)
      .def_readwrite("stall_max_ms", &ShotSimulationOptions::stall_max_ms)
      .def_readwrite("stall_kind", &ShotSimulationOptions::stall_kind)
      .def_readwrite("timing_seed", &ShotSimulationOptions::timing_seed)
      .def_readwrite("watchdog_ms", &ShotSimulationOptions::watchdog_ms)
      .def_readwrite("ignore_lease", &ShotSimulationOptions::ignore_lease)
      .def_readwrite("engine_stall_at_ms", &ShotSimulationOptions::engine_stall_at_ms)
      .def_readwrite("engine_stall_ms", &ShotSimulationOptions::engine_stall_ms)
      .def_readwrite("report_dead_time", &ShotSimulationOptions::report_dead_time)
      .def_readwrite("reported_dead_time_error_us", &ShotSimulationOptions::reported_dead_time_error_us)
      .def_readwrite("backstop_slack_us", &ShotSimulationOptions::backstop_slack_us)
      .def_readwrite("probe_fault", &ShotSimulationOptions::probe_fault);
  py::class_<ShotSimulationResult>(m, "ShotSimulationResult")
      .def_readonly("record", &ShotSimulationResult::record)
      .def_property_readonly("t_ms", [](const ShotSimulationResult& r) { return py::array(py::cast(r.t_ms)); })
      .def_property_readonly("true_temperature_c",
                             [](const ShotSimulationResult& r) { return py::array(py::cast(r.true_temperature_c)); })
      .def_property_readonly(
          "measured_temperature_c",
          [](const ShotSimulationResult& r) { return py::array(py::cast(r.measured_temperature_c)); })
      .def_property_readonly("power_mw", [](const ShotSimulationResult& r) { return py::array(py::cast(r.power_mw)); })
      .def_property_readonly("state", [](const ShotSimulationResult& r) { return py::array(py::cast(r.state)); })
      .def_readonly("true_peak_c", &ShotSimulationResult::true_peak_c)
      .def_property_readonly("dead_time_us",
                             [](const ShotSimulationResult& r) { return py::array(py::cast(r.dead_time_us)); })
      .def_property_readonly("step_ms", [](const ShotSimulationResult& r) { return py::array(py::cast(r.step_ms)); })
      .def_readonly("refused", &ShotSimulationResult::refused)
      .def_readonly("stalls", &ShotSimulationResult::stalls)
      .def_readonly("lost_pulses", &ShotSimulationResult::lost_pulses)
      .def_readonly("watchdog_trips", &ShotSimulationResult::watchdog_trips)
      .def_readonly("lease_expiries", &ShotSimulationResult::lease_expiries)
      .def_readonly("probe_fault_armed_ms", &ShotSimulationResult::probe_fault_armed_ms)
      .def_readonly("probe_fault_first_ms", &ShotSimulationResult::probe_fault_first_ms)
      .def_readonly("probe_fault_samples", &ShotSimulationResult::probe_fault_samples);
  m.def("SimulateShot", &SimulateShot, py::arg("config"), py::arg("site"), py::arg("probe"), py::arg("request"),
        py::arg_v("options", ShotSimulationOptions{}, "ShotSimulationOptions()"),
        "One shot through the engine code on a simulated site, in simulated time.");
  m.def(
      "SimulateShotMetrics",
      [](const engine::EngineConfig& config, const std::vector<double>& tau_ms,
         const std::vector<double>& kappa_c_per_mw, const std::vector<double>& aim_c, double duration_ms) {
        std::vector<std::array<double, kNumShotMetricsColumns>> rows;
        {
          py::gil_scoped_release release;
          rows = SimulateShotMetrics(config, tau_ms, kappa_c_per_mw, aim_c, duration_ms);
        }
        py::array_t<double> out(
            {static_cast<py::ssize_t>(rows.size()), static_cast<py::ssize_t>(kNumShotMetricsColumns)});
        auto o = out.mutable_unchecked<2>();
        for (size_t i = 0; i < rows.size(); ++i)
          for (int j = 0; j < kNumShotMetricsColumns; ++j) o(i, j) = rows[i][j];
        return out;
      },
      py::arg("config"), py::arg("tau_ms"), py::arg("kappa_c_per_mw"), py::arg("aim_c"), py::arg("duration_ms"),
      "Metrics of many noise-free shots, one row per (tau, kappa, aim): columns [t_rise_ms, overshoot_pct,\n"
      "t_ratio_pct, peak_power_mw, fault] of the measured temperature, then [t_rise_ms, overshoot_pct,\n"
      "t_ratio_pct, t95_ms] of the true temperature at the control instants (t95_ms: first instant at 95 %\n"
      "of the rise, inf if never).");
  m.def(
      "SimulateShotBatch",
      [](const engine::EngineConfig& config, const std::vector<double>& tau_ms,
         const std::vector<double>& kappa_c_per_mw, const std::vector<double>& aim_c,
         const std::vector<std::uint64_t>& seed, double noise_c, double duration_ms,
         const ShotSimulationOptions& options) {
        std::vector<std::array<double, kNumShotBatchColumns>> rows;
        {
          py::gil_scoped_release release;
          rows = SimulateShotBatch(config, tau_ms, kappa_c_per_mw, aim_c, seed, noise_c, duration_ms, options);
        }
        py::array_t<double> out(
            {static_cast<py::ssize_t>(rows.size()), static_cast<py::ssize_t>(kNumShotBatchColumns)});
        auto o = out.mutable_unchecked<2>();
        for (size_t i = 0; i < rows.size(); ++i)
          for (int j = 0; j < kNumShotBatchColumns; ++j) o(i, j) = rows[i][j];
        return out;
      },
      py::arg("config"), py::arg("tau_ms"), py::arg("kappa_c_per_mw"), py::arg("aim_c"), py::arg("seed"),
      py::arg("noise_c"), py::arg("duration_ms"),
      py::arg_v("options", ShotSimulationOptions{}, "ShotSimulationOptions()"),
      "Many shots through SimulateShot (noise, options), one row per shot; columns SHOT_BATCH_COLUMNS.");
  m.attr("SHOT_BATCH_COLUMNS") = py::make_tuple(
      "t99_ms", "peak_over_c", "ratio_after_t99_pct", "true_overshoot_pct", "true_t_ratio_pct", "t_rise_ms",
      "overshoot_pct", "t_ratio_pct", "peak_power_mw", "above_limit", "fault", "controller_used", "fallback_ms",
      "estimated_tau_ms", "estimated_kappa", "dead_time_mean_us", "planned_dead_time_hi_us", "refused");
  m.attr("SHOT_METRICS_COLUMNS") =
      py::make_tuple("t_rise_ms", "overshoot_pct", "t_ratio_pct", "peak_power_mw", "fault", "true_t_rise_ms",
                     "true_overshoot_pct", "true_t_ratio_pct", "true_t95_ms");
}

}  // namespace retherm::bindings
