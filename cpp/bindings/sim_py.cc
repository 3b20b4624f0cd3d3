#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "bindings.h"
#include "retherm/sim/shot_simulation.h"

namespace retherm::bindings {

void DefineSim(py::module_& m) {
  using namespace retherm::sim;
  py::class_<ShotSimulationOptions>(m, "ShotSimulationOptions")
      .def(py::init<>())
      .def_readwrite("oa_per_step", &ShotSimulationOptions::oa_per_step)
      .def_readwrite("idle_ms_before", &ShotSimulationOptions::idle_ms_before)
      .def_readwrite("extra_ms_after", &ShotSimulationOptions::extra_ms_after)
      .def_readwrite("drop_pulse", &ShotSimulationOptions::drop_pulse)
      .def_readwrite("stop_pulses_at", &ShotSimulationOptions::stop_pulses_at);
  py::class_<ShotSimulationResult>(m, "ShotSimulationResult")
      .def_readonly("record", &ShotSimulationResult::record)
      .def_property_readonly("t_ms", [](const ShotSimulationResult& r) { return py::array(py::cast(r.t_ms)); })
      .def_property_readonly("true_temperature_c",
                             [](const ShotSimulationResult& r) { return py::array(py::cast(r.true_temperature_c)); })
      .def_property_readonly("measured_temperature_c", [](const ShotSimulationResult& r) {
        return py::array(py::cast(r.measured_temperature_c));
      })
      .def_property_readonly("power_mw", [](const ShotSimulationResult& r) { return py::array(py::cast(r.power_mw)); })
      .def_property_readonly("state", [](const ShotSimulationResult& r) { return py::array(py::cast(r.state)); });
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
        py::array_t<double> out({static_cast<py::ssize_t>(rows.size()), static_cast<py::ssize_t>(kNumShotMetricsColumns)});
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
  m.attr("SHOT_METRICS_COLUMNS") = py::make_tuple("t_rise_ms", "overshoot_pct", "t_ratio_pct", "peak_power_mw",
                                                  "fault", "true_t_rise_ms", "true_overshoot_pct",
                                                  "true_t_ratio_pct", "true_t95_ms");
}

}  // namespace retherm::bindings
