#include <pybind11/stl.h>

#include <chrono>
#include <cmath>
#include <random>

#include "bindings.h"
#include "retherm/control/discrete_filter.h"
#include "retherm/control/model_based.h"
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

  py::class_<PidConfig> pid_config_py(m, "PidConfig", "Parameters of the discrete PID (see retherm/control/pid.h).");
  Copyable(pid_config_py)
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
      .def("Preset", &Pid::Preset, py::arg("u_mw"), py::arg("error_c"))
      .def("config", &Pid::config)
      .def("integral_mw", &Pid::integral_mw)
      .def("previous_error_c", &Pid::previous_error_c);

  py::enum_<DeadTimePolicy>(m, "DeadTimePolicy")
      .value("kPid", DeadTimePolicy::kPid)
      .value("kReject", DeadTimePolicy::kReject);
  py::class_<ModelBasedConfig> model_based_config_py(
      m, "ModelBasedConfig", "Parameters of the model-based controller (see retherm/control/model_based.h).");
  Copyable(model_based_config_py)
      .def(py::init<>())
      .def_readwrite("tau_min_ms", &ModelBasedConfig::tau_min_ms)
      .def_readwrite("tau_max_ms", &ModelBasedConfig::tau_max_ms)
      .def_readwrite("kappa_min_c_per_mw", &ModelBasedConfig::kappa_min_c_per_mw)
      .def_readwrite("kappa_max_c_per_mw", &ModelBasedConfig::kappa_max_c_per_mw)
      .def_readwrite("slope_c_per_mw_s", &ModelBasedConfig::slope_c_per_mw_s)
      .def_readwrite("intercept_c_per_mw", &ModelBasedConfig::intercept_c_per_mw)
      .def_readwrite("band_c_per_mw", &ModelBasedConfig::band_c_per_mw)
      .def_readwrite("margin_rel", &ModelBasedConfig::margin_rel)
      .def_readwrite("n_tau", &ModelBasedConfig::n_tau)
      .def_readwrite("noise_c", &ModelBasedConfig::noise_c)
      .def_readwrite("noise_max_c", &ModelBasedConfig::noise_max_c)
      .def_readwrite("memory_ms", &ModelBasedConfig::memory_ms)
      .def_readwrite("plausibility", &ModelBasedConfig::plausibility)
      .def_readwrite("prior_weight", &ModelBasedConfig::prior_weight)
      .def_readwrite("overshoot_margin_rel", &ModelBasedConfig::overshoot_margin_rel)
      .def_readwrite("overshoot_margin_c", &ModelBasedConfig::overshoot_margin_c)
      .def_readwrite("target_bias_rel", &ModelBasedConfig::target_bias_rel)
      .def_readwrite("target_bias_c", &ModelBasedConfig::target_bias_c)
      .def_readwrite("trim_time_ms", &ModelBasedConfig::trim_time_ms)
      .def_readwrite("offset_max_rel", &ModelBasedConfig::offset_max_rel)
      .def_readwrite("max_dead_time_us", &ModelBasedConfig::max_dead_time_us)
      .def_readwrite("dead_time_margin_us", &ModelBasedConfig::dead_time_margin_us)
      .def_readwrite("dead_time_policy", &ModelBasedConfig::dead_time_policy)
      .def_readwrite("ts_s", &ModelBasedConfig::ts_s)
      .def_readwrite("oa_per_step", &ModelBasedConfig::oa_per_step)
      .def_readwrite("power_max_mw", &ModelBasedConfig::power_max_mw)
      .def("Validate", &ModelBasedConfig::Validate);
  py::class_<ModelBasedOutput>(m, "ModelBasedOutput")
      .def(py::init<>())
      .def_readonly("u_mw", &ModelBasedOutput::u_mw)
      .def_readonly("track_mw", &ModelBasedOutput::track_mw)
      .def_readonly("safe_mw", &ModelBasedOutput::safe_mw)
      .def_readonly("tau_ms", &ModelBasedOutput::tau_ms)
      .def_readonly("kappa_c_per_mw", &ModelBasedOutput::kappa_c_per_mw)
      .def_readonly("offset_c", &ModelBasedOutput::offset_c)
      .def_readonly("cost_min", &ModelBasedOutput::cost_min)
      .def_readonly("plausible", &ModelBasedOutput::plausible)
      .def_readonly("holding", &ModelBasedOutput::holding)
      .def_readonly("explained", &ModelBasedOutput::explained);
  py::enum_<ModelBasedVerdict>(m, "ModelBasedVerdict")
      .value("kExplained", ModelBasedVerdict::kExplained)
      .value("kNoCandidate", ModelBasedVerdict::kNoCandidate)
      .value("kOffsetTooLarge", ModelBasedVerdict::kOffsetTooLarge)
      .value("kNonFinite", ModelBasedVerdict::kNonFinite);
  py::class_<ModelBasedController>(m, "ModelBasedController", "The multiple-model controller of one site.")
      .def(py::init<const ModelBasedConfig&>(), py::arg("config"))
      .def("Begin", &ModelBasedController::Begin, py::arg("rise_c"))
      .def("SetDeadTime", &ModelBasedController::SetDeadTime, py::arg("nominal_us"), py::arg("lo_us"), py::arg("hi_us"))
      .def("Step", &ModelBasedController::Step, py::arg("measured_rise_c"),
           py::arg_v("previous_dead_time_us", ModelBasedController::kUnknownDeadTime, "nan"))
      .def("dead_time_nominal_us", &ModelBasedController::dead_time_nominal_us)
      .def("dead_time_lo_us", &ModelBasedController::dead_time_lo_us)
      .def("dead_time_hi_us", &ModelBasedController::dead_time_hi_us)
      .def("config", &ModelBasedController::config)
      .def("candidates", &ModelBasedController::candidates)
      .def("candidate_tau_ms", &ModelBasedController::candidate_tau_ms, py::arg("i"))
      .def("candidate_kappa_c_per_mw", &ModelBasedController::candidate_kappa_c_per_mw, py::arg("i"))
      .def("candidate_cost", &ModelBasedController::candidate_cost, py::arg("i"))
      .def("candidate_rise_c", &ModelBasedController::candidate_rise_c, py::arg("i"))
      .def("candidate_weight", &ModelBasedController::candidate_weight, py::arg("i"))
      .def("verdict", &ModelBasedController::verdict)
      .def("steps", &ModelBasedController::steps)
      .def("offset_c", &ModelBasedController::offset_c)
      .def("last", &ModelBasedController::last);

  m.def(
      "ModelBasedStepTimesNs",
      [](const ModelBasedConfig& config, double tau_ms, double kappa_c_per_mw, double rise_c, int shots, int steps,
         double noise_c, std::uint64_t seed, double dead_time_us) {
        // Closed loop on the exact 1 kHz model; each Step() timed alone with steady_clock. With a dead
        // time, the plan holds for +-50 us around it and every step is told a previous switch instant
        // off the nominal one: each step then recomputes its coefficients (the worst case of the cost).
        ModelBasedController c(config);
        std::mt19937_64 rng(seed);
        std::normal_distribution<double> n(0.0, 1.0);
        std::uniform_real_distribution<double> jitter(-50.0, 50.0);
        if (dead_time_us > 0.0) c.SetDeadTime(dead_time_us, std::max(0.0, dead_time_us - 50.0), dead_time_us + 50.0);
        std::vector<double> ns;
        ns.reserve(static_cast<size_t>(shots) * static_cast<size_t>(steps));
        const double a3 = std::exp(-config.ts_s * 1e3 / (config.oa_per_step * tau_ms));
        {
          py::gil_scoped_release release;
          for (int s = 0; s < shots; ++s) {
            c.Begin(rise_c);
            double x = 0.0, y = 0.0;
            for (int k = 0; k < steps; ++k) {
              const auto t0 = std::chrono::steady_clock::now();
              const double reported =
                  dead_time_us > 0.0 ? dead_time_us + jitter(rng) : ModelBasedController::kUnknownDeadTime;
              const ModelBasedOutput o = c.Step(y, reported);
              const auto t1 = std::chrono::steady_clock::now();
              ns.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count());
              double sum = 0.0;
              for (int m = 0; m < config.oa_per_step; ++m) {
                x = a3 * x + (1.0 - a3) * kappa_c_per_mw * o.u_mw;
                sum += x + noise_c * n(rng);
              }
              y = sum / config.oa_per_step;
            }
          }
        }
        return ns;
      },
      py::arg("config"), py::arg("tau_ms"), py::arg("kappa_c_per_mw"), py::arg("rise_c"), py::arg("shots"),
      py::arg("steps"), py::arg("noise_c"), py::arg("seed") = 1, py::arg("dead_time_us") = 0.0,
      "Benchmark helper: the time of each ModelBasedController.Step() in closed loop, ns (timed in C++).");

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
