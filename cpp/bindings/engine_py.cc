#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "bindings.h"
#include "retherm/engine/aom_curve.h"
#include "retherm/engine/engine.h"
#include "retherm/engine/engine_config.h"
#include "retherm/engine/shot.h"
#include "retherm/engine/supervisor.h"

namespace retherm::bindings {
namespace {

// The trace as a dict of numpy arrays (t_ms, temperature_c, reference_c, power_mw, state, dose).
py::dict TraceToDict(const std::vector<engine::TracePoint>& trace) {
  const py::ssize_t n = static_cast<py::ssize_t>(trace.size());
  py::array_t<double> t(n), temp(n), ref(n), p(n), dose(n);
  py::array_t<int> st(n);
  auto tm = t.mutable_unchecked<1>();
  auto te = temp.mutable_unchecked<1>();
  auto re = ref.mutable_unchecked<1>();
  auto po = p.mutable_unchecked<1>();
  auto s = st.mutable_unchecked<1>();
  auto om = dose.mutable_unchecked<1>();
  for (py::ssize_t i = 0; i < n; ++i) {
    tm(i) = trace[i].t_ms;
    te(i) = trace[i].temperature_c;
    re(i) = trace[i].reference_c;
    po(i) = trace[i].power_mw;
    s(i) = static_cast<int>(trace[i].state);
    om(i) = trace[i].dose;
  }
  py::dict d;
  d["t_ms"] = t;
  d["temperature_c"] = temp;
  d["reference_c"] = ref;
  d["power_mw"] = p;
  d["state"] = st;
  d["dose"] = dose;
  return d;
}

}  // namespace

void DefineEngine(py::module_& m) {
  using namespace retherm::engine;
  py::class_<AomCurve> aom_curve_py(m, "AomCurve", "P(v) = power_full_drive_mw * sin^2(pi/2 v).");
  Copyable(aom_curve_py)
      .def(py::init<>())
      .def(py::init([](double p) { return AomCurve{p}; }), py::arg("power_full_drive_mw"))
      .def_readwrite("power_full_drive_mw", &AomCurve::power_full_drive_mw)
      .def("Validate", &AomCurve::Validate)
      .def("PowerMw", &AomCurve::PowerMw, py::arg("drive_level"))
      .def("DriveLevel", &AomCurve::DriveLevel, py::arg("power_mw"));

  py::enum_<EngineState>(m, "EngineState")
      .value("kIdle", EngineState::kIdle)
      .value("kCalibrating", EngineState::kCalibrating)
      .value("kControlling", EngineState::kControlling)
      .value("kDone", EngineState::kDone)
      .value("kFault", EngineState::kFault);
  py::enum_<Fault>(m, "Fault")
      .value("kNone", Fault::kNone)
      .value("kOaTimeout", Fault::kOaTimeout)
      .value("kNonFinite", Fault::kNonFinite)
      .value("kOverTemperature", Fault::kOverTemperature)
      .value("kIrradiationTime", Fault::kIrradiationTime)
      .value("kCalibration", Fault::kCalibration)
      .value("kDeadline", Fault::kDeadline)
      .value("kAborted", Fault::kAborted)
      .value("kOaSequence", Fault::kOaSequence)
      .value("kForeignCommand", Fault::kForeignCommand)
      .value("kImplausibleSample", Fault::kImplausibleSample)
      .value("kInterlock", Fault::kInterlock);
  py::enum_<Readiness>(m, "Readiness").value("kStandby", Readiness::kStandby).value("kReady", Readiness::kReady);
  py::enum_<InterlockVerdict>(m, "InterlockVerdict")
      .value("kEmit", InterlockVerdict::kEmit)
      .value("kStop", InterlockVerdict::kStop)
      .value("kFault", InterlockVerdict::kFault);

  py::enum_<ControllerType>(m, "ControllerType")
      .value("kPid", ControllerType::kPid)
      .value("kModelBased", ControllerType::kModelBased);
  py::enum_<ControllerUsed>(m, "ControllerUsed")
      .value("kPid", ControllerUsed::kPid)
      .value("kModelBased", ControllerUsed::kModelBased)
      .value("kModelBasedThenPid", ControllerUsed::kModelBasedThenPid)
      .value("kPidDeadTime", ControllerUsed::kPidDeadTime);
  py::class_<DeadTimeEstimate>(m, "DeadTimeEstimate", "What the engine knows of the loop's dead time (dead_time.h).")
      .def(py::init<>())
      .def_readonly("observations", &DeadTimeEstimate::observations)
      .def_readonly("mean_us", &DeadTimeEstimate::mean_us)
      .def_readonly("p50_us", &DeadTimeEstimate::p50_us)
      .def_readonly("p99_us", &DeadTimeEstimate::p99_us)
      .def_readonly("min_us", &DeadTimeEstimate::min_us)
      .def_readonly("max_us", &DeadTimeEstimate::max_us)
      .def_readonly("last_us", &DeadTimeEstimate::last_us)
      .def_readonly("total", &DeadTimeEstimate::total)
      .def_readonly("refused", &DeadTimeEstimate::refused)
      .def_readonly("late", &DeadTimeEstimate::late)
      .def_readonly_static("kLateUs", &DeadTimeEstimate::kLateUs)
      .def_readonly_static("kLateShareMax", &DeadTimeEstimate::kLateShareMax);
  py::class_<DeadTimeEstimator>(m, "DeadTimeEstimator", "Running estimate of the dead time (dead_time.h).")
      .def(py::init<>())
      .def("Reset", &DeadTimeEstimator::Reset)
      .def("Add", &DeadTimeEstimator::Add, py::arg("dead_time_us"), py::arg("now_us"))
      .def("Estimate", &DeadTimeEstimator::Estimate);
  py::class_<DeadTimePlan>(m, "DeadTimePlan")
      .def(py::init<>())
      .def_readonly("valid", &DeadTimePlan::valid)
      .def_readonly("nominal_us", &DeadTimePlan::nominal_us)
      .def_readonly("lo_us", &DeadTimePlan::lo_us)
      .def_readonly("hi_us", &DeadTimePlan::hi_us);
  m.def("PlanFor", &PlanFor, py::arg("e"), py::arg("margin_us"), py::arg("min_observations"), py::arg("max_age_us"),
        py::arg("now_us"));

  py::class_<PrefilterConfig> prefilterconfig_py(m, "PrefilterConfig");
  Copyable(prefilterconfig_py)
      .def(py::init<>())
      .def_readwrite("num", &PrefilterConfig::num)
      .def_readwrite("den", &PrefilterConfig::den)
      .def("Validate", &PrefilterConfig::Validate);
  py::class_<LimitsConfig> limitsconfig_py(m, "LimitsConfig");
  Copyable(limitsconfig_py)
      .def(py::init<>())
      .def_readwrite("power_max_mw", &LimitsConfig::power_max_mw)
      .def_readwrite("temperature_max_c", &LimitsConfig::temperature_max_c)
      .def_readwrite("irradiation_max_ms", &LimitsConfig::irradiation_max_ms)
      .def_readwrite("command_lease_max_ms", &LimitsConfig::command_lease_max_ms)
      .def_readwrite("lease_margin_c", &LimitsConfig::lease_margin_c)
      .def("Validate", &LimitsConfig::Validate);
  py::class_<CalibrationConfig> calibrationconfig_py(m, "CalibrationConfig");
  Copyable(calibrationconfig_py)
      .def(py::init<>())
      .def_readwrite("start_temperature_c", &CalibrationConfig::start_temperature_c)
      .def_readwrite("samples", &CalibrationConfig::samples)
      .def_readwrite("max_relative_spread", &CalibrationConfig::max_relative_spread)
      .def_readwrite("grueneisen", &CalibrationConfig::grueneisen)
      .def_readwrite("average_window", &CalibrationConfig::average_window)
      .def("Validate", &CalibrationConfig::Validate);
  py::class_<SupervisorConfig> supervisorconfig_py(m, "SupervisorConfig");
  Copyable(supervisorconfig_py)
      .def(py::init<>())
      .def_readwrite("oa_timeout_ms", &SupervisorConfig::oa_timeout_ms)
      .def_readwrite("step_gap_max_ms", &SupervisorConfig::step_gap_max_ms)
      .def_readwrite("expired_lease_is_fault", &SupervisorConfig::expired_lease_is_fault)
      .def("Validate", &SupervisorConfig::Validate);
  py::class_<InterlockConfig> interlockconfig_py(m, "InterlockConfig");
  Copyable(interlockconfig_py)
      .def(py::init<>())
      .def_readwrite("required", &InterlockConfig::required)
      .def_readwrite("timeout_ms", &InterlockConfig::timeout_ms)
      .def_readwrite("arming_delay_ms", &InterlockConfig::arming_delay_ms)
      .def("Validate", &InterlockConfig::Validate);
  py::class_<InterlockReading>(m, "InterlockReading", "One interlock message (interlock_t).")
      .def(py::init<>())
      .def(py::init([](std::int64_t seq, bool key_on, bool estop_released, bool foot_switch, std::int64_t utime_us) {
             return InterlockReading{utime_us, seq, key_on, estop_released, foot_switch};
           }),
           py::arg("seq"), py::arg("key_on") = true, py::arg("estop_released") = true, py::arg("foot_switch") = true,
           py::arg("utime_us") = 0)
      .def_readwrite("utime_us", &InterlockReading::utime_us)
      .def_readwrite("seq", &InterlockReading::seq)
      .def_readwrite("key_on", &InterlockReading::key_on)
      .def_readwrite("estop_released", &InterlockReading::estop_released)
      .def_readwrite("foot_switch", &InterlockReading::foot_switch);
  py::class_<InterlockView>(m, "InterlockView", "The interlocks as the engine knows them at one instant.")
      .def_readonly("required", &InterlockView::required)
      .def_readonly("received", &InterlockView::received)
      .def_readonly("age_ms", &InterlockView::age_ms)
      .def_readonly("fresh", &InterlockView::fresh)
      .def_readonly("key_on", &InterlockView::key_on)
      .def_readonly("armed", &InterlockView::armed)
      .def_readonly("estop_released", &InterlockView::estop_released)
      .def_readonly("foot_switch", &InterlockView::foot_switch)
      .def_readonly("readiness", &InterlockView::readiness)
      .def_readonly("ignored", &InterlockView::ignored);
  py::class_<DoseConfig> doseconfig_py(m, "DoseConfig", "[dose]: the Arrhenius constants (thermal_dose.h).");
  Copyable(doseconfig_py)
      .def(py::init<>())
      .def_readwrite("arrhenius_a_per_s", &DoseConfig::arrhenius_a_per_s)
      .def_readwrite("activation_energy_j_per_mol", &DoseConfig::activation_energy_j_per_mol)
      .def_readwrite("tissue_rise_factor", &DoseConfig::tissue_rise_factor)
      .def_readwrite("tissue_offset_c", &DoseConfig::tissue_offset_c)
      .def_readwrite("calibration_samples", &DoseConfig::calibration_samples)
      .def("Validate", &DoseConfig::Validate);
  m.def("TissueTemperatureC", &TissueTemperatureC, py::arg("config"), py::arg("measured_c"), py::arg("start_c"));
  m.def("ArrheniusRatePerS", &ArrheniusRatePerS, py::arg("config"), py::arg("tissue_c"));
  m.def("TimeToDoseMs", &TimeToDoseMs, py::arg("config"), py::arg("omega"), py::arg("measured_c"), py::arg("start_c"));
  py::class_<DoseAccumulator>(m, "DoseAccumulator", "Omega over a shot's steps (thermal_dose.h).")
      .def(py::init<>())
      .def("Begin", &DoseAccumulator::Begin, py::arg("config"), py::arg("start_c"), py::arg("ts_s"),
           py::arg("gamma_offset_over_slope_c") = 0.0)
      .def("Add", &DoseAccumulator::Add, py::arg("measured_c"))
      .def("CalibrationSensitivity", &DoseAccumulator::CalibrationSensitivity)
      .def("Reached", py::overload_cast<double>(&DoseAccumulator::Reached, py::const_), py::arg("target"))
      .def("Reached", py::overload_cast<double, double>(&DoseAccumulator::Reached, py::const_), py::arg("target"),
           py::arg("lead_s"))
      .def("LeadDose", &DoseAccumulator::LeadDose, py::arg("lead_s"))
      .def("omega", &DoseAccumulator::omega);
  py::class_<EngineConfig> engine_config_py(m, "EngineConfig", "The whole engine configuration.");
  Copyable(engine_config_py)
      .def(py::init<>())
      .def_readwrite("ts_s", &EngineConfig::ts_s)
      .def_readwrite("controller_type", &EngineConfig::controller_type)
      .def_readwrite("pid", &EngineConfig::pid)
      .def_readwrite("model_based", &EngineConfig::model_based)
      .def_readwrite("prefilter", &EngineConfig::prefilter)
      .def_readwrite("limits", &EngineConfig::limits)
      .def_readwrite("calibration", &EngineConfig::calibration)
      .def_readwrite("aom", &EngineConfig::aom)
      .def_readwrite("supervisor", &EngineConfig::supervisor)
      .def_readwrite("interlock", &EngineConfig::interlock)
      .def_readwrite("dose", &EngineConfig::dose)
      .def_readwrite("source", &EngineConfig::source)
      .def_readwrite("provenance", &EngineConfig::provenance)
      .def("Validate", &EngineConfig::Validate)
      .def_static("Paper", &EngineConfig::Paper);

  py::class_<ShotRequest>(m, "ShotRequest")
      .def(py::init<>())
      .def(py::init([](std::int64_t shot_id, double aim_c, double duration_ms, double max_irradiation_ms,
                       double start_temperature_c, double dose_target) {
             return ShotRequest{shot_id, aim_c, duration_ms, max_irradiation_ms, start_temperature_c, dose_target};
           }),
           py::arg("shot_id") = 1, py::arg("aim_c") = 40.0, py::arg("duration_ms") = 100.0,
           py::arg("max_irradiation_ms") = 0.0, py::arg("start_temperature_c") = 0.0, py::arg("dose_target") = 0.0)
      .def_readwrite("shot_id", &ShotRequest::shot_id)
      .def_readwrite("aim_c", &ShotRequest::aim_c)
      .def_readwrite("duration_ms", &ShotRequest::duration_ms)
      .def_readwrite("max_irradiation_ms", &ShotRequest::max_irradiation_ms)
      .def_readwrite("start_temperature_c", &ShotRequest::start_temperature_c)
      .def_readwrite("dose_target", &ShotRequest::dose_target);
  m.def("ValidateShotRequest", &ValidateShotRequest, py::arg("request"), py::arg("config"));
  m.def("ResolveShotRequest", &ResolveShotRequest, py::arg("request"), py::arg("config"));

  py::class_<ShotMetrics>(m, "ShotMetrics", "The paper's metrics of one shot (Sec. 4).")
      .def(py::init<>())
      .def_readonly("t_rise_ms", &ShotMetrics::t_rise_ms)
      .def_readonly("overshoot_pct", &ShotMetrics::overshoot_pct)
      .def_readonly("t_ratio_pct", &ShotMetrics::t_ratio_pct)
      .def_readonly("peak_temperature_c", &ShotMetrics::peak_temperature_c)
      .def_readonly("peak_power_mw", &ShotMetrics::peak_power_mw)
      .def_readonly("energy_mj", &ShotMetrics::energy_mj)
      .def_readonly("samples", &ShotMetrics::samples);
  py::class_<ShotMetricsAccumulator>(m, "ShotMetricsAccumulator")
      .def(py::init<>())
      .def("Begin", &ShotMetricsAccumulator::Begin, py::arg("aim_c"), py::arg("ts_s"))
      .def("Add", &ShotMetricsAccumulator::Add, py::arg("temperature_c"), py::arg("power_mw"))
      .def("Finish", &ShotMetricsAccumulator::Finish);

  py::class_<SupervisorInput>(m, "SupervisorInput")
      .def(py::init<>())
      .def_readwrite("now_us", &SupervisorInput::now_us)
      .def_readwrite("last_sample_us", &SupervisorInput::last_sample_us)
      .def_readwrite("armed_us", &SupervisorInput::armed_us)
      .def_readwrite("previous_step_us", &SupervisorInput::previous_step_us)
      .def_readwrite("max_sample_temperature_c", &SupervisorInput::max_sample_temperature_c)
      .def_readwrite("values_finite", &SupervisorInput::values_finite)
      .def_readwrite("irradiation_ms", &SupervisorInput::irradiation_ms)
      .def_readwrite("irradiation_cap_ms", &SupervisorInput::irradiation_cap_ms)
      .def_readwrite("check_temperature", &SupervisorInput::check_temperature)
      .def_readwrite("sequence_ok", &SupervisorInput::sequence_ok)
      .def_readwrite("sequence_from", &SupervisorInput::sequence_from)
      .def_readwrite("sequence_to", &SupervisorInput::sequence_to);
  py::class_<Supervisor>(m, "Supervisor", "The safety supervisor of an active shot.")
      .def(py::init<const SupervisorConfig&, const LimitsConfig&>(), py::arg("supervisor"), py::arg("limits"))
      .def("Check", &Supervisor::Check, py::arg("input"))
      .def("reason", &Supervisor::reason);

  py::class_<StepOutput>(m, "StepOutput")
      .def_readonly("power_mw", &StepOutput::power_mw)
      .def_readonly("drive_level", &StepOutput::drive_level)
      .def_readonly("state", &StepOutput::state)
      .def_readonly("temperature_c", &StepOutput::temperature_c)
      .def_readonly("reference_c", &StepOutput::reference_c)
      .def_readonly("samples", &StepOutput::samples)
      .def_readonly("shot_ended", &StepOutput::shot_ended)
      .def_readonly("step_index", &StepOutput::step_index)
      .def_readonly("valid_for_us", &StepOutput::valid_for_us);

  py::class_<ShotRecord>(m, "ShotRecord", "Everything about the current or last shot.")
      .def_readonly("request", &ShotRecord::request)
      .def_readonly("metrics", &ShotRecord::metrics)
      .def_readonly("fault", &ShotRecord::fault)
      .def_property_readonly("reason", [](const ShotRecord& r) { return std::string(r.reason.data()); })
      .def_property_readonly("trace", [](const ShotRecord& r) { return TraceToDict(r.trace); })
      .def_readonly("trace_truncated", &ShotRecord::trace_truncated)
      .def_readonly("ended", &ShotRecord::ended)
      .def_readonly("stopped", &ShotRecord::stopped)
      .def_readonly("dose", &ShotRecord::dose)
      .def_readonly("dose_reached", &ShotRecord::dose_reached)
      .def_readonly("t_dose_ms", &ShotRecord::t_dose_ms)
      .def_readonly("dose_lead_us", &ShotRecord::dose_lead_us)
      .def_readonly("dose_rel_sd", &ShotRecord::dose_rel_sd)
      .def_readonly("calibration_scale", &ShotRecord::calibration_scale)
      .def_readonly("calibration_spread", &ShotRecord::calibration_spread)
      .def_readonly("controller_used", &ShotRecord::controller_used)
      .def_readonly("fallback_ms", &ShotRecord::fallback_ms)
      .def_property_readonly("controller_reason",
                             [](const ShotRecord& r) { return std::string(r.controller_reason.data()); })
      .def_readonly("estimated_tau_ms", &ShotRecord::estimated_tau_ms)
      .def_readonly("estimated_kappa_c_per_mw", &ShotRecord::estimated_kappa_c_per_mw)
      .def_readonly("dead_time_at_start", &ShotRecord::dead_time_at_start)
      .def_readonly("dead_time_at_end", &ShotRecord::dead_time_at_end)
      .def_readonly("planned_dead_time_us", &ShotRecord::planned_dead_time_us)
      .def_readonly("planned_dead_time_lo_us", &ShotRecord::planned_dead_time_lo_us)
      .def_readonly("planned_dead_time_hi_us", &ShotRecord::planned_dead_time_hi_us);

  py::class_<Engine>(m, "Engine", "The 1 kHz closed-loop engine, driven by the caller's clock.")
      .def(py::init<const EngineConfig&>(), py::arg("config"))
      .def("StartShot", &Engine::StartShot, py::arg("request"), py::arg("now_us"))
      .def("start_refusal", &Engine::start_refusal)
      .def("ObserveDeadTime", &Engine::ObserveDeadTime, py::arg("dead_time_us"), py::arg("now_us"),
           py::arg("step_index") = -1)
      .def("dead_time", &Engine::dead_time)
      .def("PushOaSample", &Engine::PushOaSample, py::arg("sample"))
      .def("Step", &Engine::Step, py::arg("now_us"))
      .def("PushInterlock", &Engine::PushInterlock, py::arg("reading"), py::arg("receipt_us"))
      .def("CheckInterlockTimeout", &Engine::CheckInterlockTimeout, py::arg("now_us"))
      .def("interlock_stale_at_us", &Engine::interlock_stale_at_us)
      .def("interlock", &Engine::interlock, py::arg("now_us"))
      .def("CommandLeaseUs", &Engine::CommandLeaseUs, py::arg("power_mw"), py::arg("temperature_c"),
           py::arg("slope_c_per_ms"), py::arg("power_increase_mw"))
      .def(
          "Abort", [](Engine& e, const std::string& reason) { e.Abort(reason.c_str()); },
          py::arg("reason") = "aborted by the operator")
      .def("ReportForeignCommand", &Engine::ReportForeignCommand)
      .def("Reset", &Engine::Reset)
      .def("state", &Engine::state)
      .def("fault", &Engine::fault)
      .def("fault_reason", &Engine::fault_reason)
      .def("record", &Engine::record, py::return_value_policy::reference_internal)
      .def("config", &Engine::config, py::return_value_policy::reference_internal)
      .def("oa_samples_received", &Engine::oa_samples_received)
      .def("oa_samples_lost", &Engine::oa_samples_lost)
      .def("oa_samples_dropped", &Engine::oa_samples_dropped);
}

}  // namespace retherm::bindings
