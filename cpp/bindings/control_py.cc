#include <pybind11/stl.h>

#include "bindings.h"
#include "retherm/control/discrete_filter.h"
#include "retherm/control/pid.h"

namespace retherm::bindings {

void DefineControl(py::module_& m) {
  using namespace retherm::control;
  py::enum_<IntegratorForm>(m, "IntegratorForm")
      .value("kTrapezoidal", IntegratorForm::kTrapezoidal)
      .value("kForwardEuler", IntegratorForm::kForwardEuler)
      .value("kBackwardEuler", IntegratorForm::kBackwardEuler);
  py::enum_<DerivativeForm>(m, "DerivativeForm").value("kBackwardDifference", DerivativeForm::kBackwardDifference);
  py::enum_<AntiWindup>(m, "AntiWindup")
      .value("kNone", AntiWindup::kNone)
      .value("kIntegralSumCorrection", AntiWindup::kIntegralSumCorrection)
      .value("kBackCalculation", AntiWindup::kBackCalculation);

  py::class_<PidConfig>(m, "PidConfig", "Parameters of the discrete PID (see retherm/control/pid.h).")
      .def(py::init<>())
      .def_readwrite("kp_mw_per_c", &PidConfig::kp_mw_per_c)
      .def_readwrite("ti_s", &PidConfig::ti_s)
      .def_readwrite("td_s", &PidConfig::td_s)
      .def_readwrite("ts_s", &PidConfig::ts_s)
      .def_readwrite("integrator", &PidConfig::integrator)
      .def_readwrite("derivative", &PidConfig::derivative)
      .def_readwrite("anti_windup", &PidConfig::anti_windup)
      .def_readwrite("tt_s", &PidConfig::tt_s)
      .def_readwrite("u_min_mw", &PidConfig::u_min_mw)
      .def_readwrite("u_max_mw", &PidConfig::u_max_mw)
      .def("Validate", &PidConfig::Validate);

  py::class_<PidOutput>(m, "PidOutput")
      .def(py::init<>())
      .def_readonly("p_mw", &PidOutput::p_mw)
      .def_readonly("i_mw", &PidOutput::i_mw)
      .def_readonly("d_mw", &PidOutput::d_mw)
      .def_readonly("unclamped_mw", &PidOutput::unclamped_mw)
      .def_readonly("u_mw", &PidOutput::u_mw)
      .def_readonly("saturated", &PidOutput::saturated);

  py::class_<Pid>(m, "Pid", "Discrete PID with anti-windup.")
      .def(py::init<const PidConfig&>(), py::arg("config"))
      .def("Reset", &Pid::Reset)
      .def("Step", &Pid::Step, py::arg("error_c"))
      .def("config", &Pid::config)
      .def("integral_mw", &Pid::integral_mw)
      .def("previous_error_c", &Pid::previous_error_c);

  py::class_<DiscreteFilter>(m, "DiscreteFilter", "SISO discrete transfer function in z (descending powers).")
      .def(py::init<>())
      .def(py::init<const std::vector<double>&, const std::vector<double>&>(), py::arg("num"), py::arg("den"))
      .def("Reset", &DiscreteFilter::Reset)
      .def("ResetToSteadyState", &DiscreteFilter::ResetToSteadyState, py::arg("u"))
      .def("Step", &DiscreteFilter::Step, py::arg("u"))
      .def("DcGain", &DiscreteFilter::DcGain)
      .def("IsStable", &DiscreteFilter::IsStable)
      .def("order", &DiscreteFilter::order)
      .def("num", &DiscreteFilter::num)
      .def("den", &DiscreteFilter::den);
}

}  // namespace retherm::bindings
