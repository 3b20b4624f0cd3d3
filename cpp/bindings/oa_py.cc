#include "bindings.h"
#include "retherm/oa/grueneisen.h"
#include "retherm/oa/oa_averager.h"
#include "retherm/oa/oa_calibration.h"
#include "retherm/oa/oa_sample.h"

namespace retherm::bindings {

void DefineOa(py::module_& m) {
  using namespace retherm::oa;
  py::class_<GrueneisenModel> grueneisen_py(m, "GrueneisenModel", "Gamma(T) = offset + slope_per_c * T, T in degC.");
  Copyable(grueneisen_py)
      .def(py::init<>())
      .def(py::init([](double offset, double slope_per_c) {
             return GrueneisenModel{offset, slope_per_c};
           }),
           py::arg("offset"), py::arg("slope_per_c"))
      .def_readwrite("offset", &GrueneisenModel::offset)
      .def_readwrite("slope_per_c", &GrueneisenModel::slope_per_c)
      .def("Validate", &GrueneisenModel::Validate)
      .def("Gamma", &GrueneisenModel::Gamma, py::arg("temperature_c"))
      .def("TemperatureC", &GrueneisenModel::TemperatureC, py::arg("gamma"));

  py::class_<OaSample>(m, "OaSample")
      .def(py::init<>())
      .def(py::init([](std::int64_t seq, double amplitude, double pulse_energy_uj, std::int64_t receipt_us) {
             return OaSample{seq, amplitude, pulse_energy_uj, receipt_us};
           }),
           py::arg("seq"), py::arg("amplitude"), py::arg("pulse_energy_uj"), py::arg("receipt_us"))
      .def_readwrite("seq", &OaSample::seq)
      .def_readwrite("amplitude", &OaSample::amplitude)
      .def_readwrite("pulse_energy_uj", &OaSample::pulse_energy_uj)
      .def_readwrite("receipt_us", &OaSample::receipt_us);

  py::enum_<CalibrationStatus>(m, "CalibrationStatus")
      .value("kCollecting", CalibrationStatus::kCollecting)
      .value("kComplete", CalibrationStatus::kComplete)
      .value("kInvalidSample", CalibrationStatus::kInvalidSample)
      .value("kTooScattered", CalibrationStatus::kTooScattered)
      .value("kNonPositive", CalibrationStatus::kNonPositive);

  py::class_<OaCalibration>(m, "OaCalibration", "Per-site OA calibration at a known temperature.")
      .def(py::init<const GrueneisenModel&, int, double>(), py::arg("model"), py::arg("samples_required"),
           py::arg("max_relative_spread"))
      .def("Begin", py::overload_cast<double>(&OaCalibration::Begin), py::arg("start_temperature_c"))
      .def("Begin", py::overload_cast<double, int>(&OaCalibration::Begin), py::arg("start_temperature_c"),
           py::arg("samples_required"))
      .def("Add", &OaCalibration::Add, py::arg("sample"))
      .def("complete", &OaCalibration::complete)
      .def("count", &OaCalibration::count)
      .def("scale", &OaCalibration::scale)
      .def("relative_spread", &OaCalibration::relative_spread)
      .def("TemperatureC", &OaCalibration::TemperatureC, py::arg("sample"));

  py::class_<OaAverager::Measurement>(m, "OaMeasurement")
      .def_readonly("temperature_c", &OaAverager::Measurement::temperature_c)
      .def_readonly("samples", &OaAverager::Measurement::samples)
      .def_readonly("fresh", &OaAverager::Measurement::fresh);
  py::class_<OaAverager>(m, "OaAverager", "Mean of the newest OA temperatures of one control step.")
      .def(py::init<int>(), py::arg("window") = 3)
      .def("Reset", &OaAverager::Reset)
      .def("Add", &OaAverager::Add, py::arg("temperature_c"))
      .def("Take", &OaAverager::Take)
      .def("window", &OaAverager::window);
}

}  // namespace retherm::bindings
