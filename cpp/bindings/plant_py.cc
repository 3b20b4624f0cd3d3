#include "bindings.h"
#include "retherm/plant/laser.h"
#include "retherm/plant/oa_probe.h"
#include "retherm/plant/site_plant.h"
#include "retherm/plant/thermal_site.h"

namespace retherm::bindings {

void DefinePlant(py::module_& m) {
  using namespace retherm::plant;
  py::class_<ThermalSiteParams>(m, "ThermalSiteParams")
      .def(py::init<>())
      .def(py::init([](double tau_ms, double kappa_c_per_mw, double start_temperature_c) {
             return ThermalSiteParams{tau_ms, kappa_c_per_mw, start_temperature_c};
           }),
           py::arg("tau_ms"), py::arg("kappa_c_per_mw"), py::arg("start_temperature_c") = 20.0)
      .def_readwrite("tau_ms", &ThermalSiteParams::tau_ms)
      .def_readwrite("kappa_c_per_mw", &ThermalSiteParams::kappa_c_per_mw)
      .def_readwrite("start_temperature_c", &ThermalSiteParams::start_temperature_c)
      .def("Validate", &ThermalSiteParams::Validate);
  py::class_<ThermalSite>(m, "ThermalSite", "First-order thermal model, integrated exactly.")
      .def(py::init<const ThermalSiteParams&>(), py::arg("params"))
      .def("Advance", &ThermalSite::Advance, py::arg("power_mw"), py::arg("dt_s"))
      .def("Reset", &ThermalSite::Reset)
      .def("rise_c", &ThermalSite::rise_c)
      .def("temperature_c", &ThermalSite::temperature_c)
      .def("params", &ThermalSite::params);

  py::class_<OaProbeParams>(m, "OaProbeParams")
      .def(py::init<>())
      .def_readwrite("grueneisen", &OaProbeParams::grueneisen)
      .def_readwrite("site_scale", &OaProbeParams::site_scale)
      .def_readwrite("pulse_energy_uj", &OaProbeParams::pulse_energy_uj)
      .def_readwrite("energy_jitter_rel", &OaProbeParams::energy_jitter_rel)
      .def_readwrite("noise_c", &OaProbeParams::noise_c)
      .def_readwrite("seed", &OaProbeParams::seed)
      .def("Validate", &OaProbeParams::Validate);
  py::class_<OaReading>(m, "OaReading")
      .def_readonly("amplitude", &OaReading::amplitude)
      .def_readonly("pulse_energy_uj", &OaReading::pulse_energy_uj);
  py::class_<OaProbe>(m, "OaProbe", "The 3 kHz OA probe with measurement noise and energy jitter.")
      .def(py::init<const OaProbeParams&>(), py::arg("params"))
      .def("Fire", &OaProbe::Fire, py::arg("temperature_c"));

  py::class_<LaserParams>(m, "LaserParams")
      .def(py::init<>())
      .def_readwrite("aom", &LaserParams::aom)
      .def_readwrite("watchdog_ms", &LaserParams::watchdog_ms);
  py::class_<SitePlant>(m, "SitePlant", "Simulated site, laser (AOM, watchdog) and probe, exact between events.")
      .def(py::init<const ThermalSiteParams&, const LaserParams&, const OaProbeParams&>(), py::arg("site"),
           py::arg("laser"), py::arg("probe"))
      .def("Command", &SitePlant::Command, py::arg("drive_level"), py::arg("now_us"), py::arg("valid_for_us") = 0)
      .def("Pulse", &SitePlant::Pulse, py::arg("now_us"))
      .def("temperature_c", &SitePlant::temperature_c)
      .def("power_mw", &SitePlant::power_mw)
      .def("watchdog_trips", &SitePlant::watchdog_trips)
      .def("lease_expiries", &SitePlant::lease_expiries)
      .def("laser_on", &SitePlant::laser_on);
}

}  // namespace retherm::bindings
