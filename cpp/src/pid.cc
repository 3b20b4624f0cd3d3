#include "retherm/control/pid.h"

#include <algorithm>
#include <cmath>

#include "validation.h"

namespace retherm::control {

using internal::RequireRange;

const char* ToString(IntegratorForm form) { return NameOf(kIntegratorFormNames, form); }
const char* ToString(DerivativeForm form) { return NameOf(kDerivativeFormNames, form); }
const char* ToString(AntiWindup mode) { return NameOf(kAntiWindupNames, mode); }

void PidConfig::Validate() const {
  RequireRange("pid.kp_mw_per_c", kp_mw_per_c, 0.0, 1e3, true);
  RequireRange("pid.ti_s", ti_s, 0.0, 1e3, true);
  RequireRange("pid.td_s", td_s, -1.0, 1.0);
  RequireRange("controller.ts_s", ts_s, 1e-5, 1.0);
  RequireRange("pid.u_min_mw", u_min_mw, -1e4, 1e4);
  RequireRange("pid.u_max_mw", u_max_mw, u_min_mw, 1e4, true);
  if (anti_windup == AntiWindup::kBackCalculation) {
    RequireRange("pid.tt_s (back_calculation)", tt_s, ts_s, 1e3);
  }
}

Pid::Pid(const PidConfig& config) : config_(config) {
  config_.Validate();
  ki_ = config_.kp_mw_per_c * config_.ts_s / config_.ti_s;
  kd_ = config_.kp_mw_per_c * config_.td_s / config_.ts_s;
}

void Pid::Reset() {
  e_prev_c_ = 0.0;
  i_mw_ = 0.0;
  backcalc_mw_ = 0.0;
}

void Pid::Preset(double u_mw, double error_c) noexcept {
  if (!std::isfinite(u_mw) || !std::isfinite(error_c)) return;
  e_prev_c_ = error_c;
  i_mw_ = u_mw - (config_.kp_mw_per_c + ki_) * error_c;
  backcalc_mw_ = 0.0;
}

PidOutput Pid::Step(double error_c) noexcept {
  PidOutput out;
  if (!std::isfinite(error_c)) {
    out.u_mw = config_.u_min_mw;
    out.unclamped_mw = config_.u_min_mw;
    out.saturated = true;
    return out;
  }
  const double e = error_c;
  // Integral increment of the chosen discretisation.
  double di = 0.0;
  switch (config_.integrator) {
    case IntegratorForm::kTrapezoidal:
      di = 0.5 * ki_ * (e + e_prev_c_);
      break;
    case IntegratorForm::kForwardEuler:
      di = ki_ * e_prev_c_;
      break;
    case IntegratorForm::kBackwardEuler:
      di = ki_ * e;
      break;
  }
  out.p_mw = config_.kp_mw_per_c * e;
  double i = i_mw_ + di + backcalc_mw_;
  if (config_.anti_windup == AntiWindup::kIntegralSumCorrection) {
    if (out.p_mw + i > config_.u_max_mw) i = config_.u_max_mw - out.p_mw;
    if (out.p_mw + i < config_.u_min_mw) i = config_.u_min_mw - out.p_mw;
  }
  out.i_mw = i;
  out.d_mw = kd_ * (e - e_prev_c_);
  out.unclamped_mw = out.p_mw + out.i_mw + out.d_mw;
  out.u_mw = std::clamp(out.unclamped_mw, config_.u_min_mw, config_.u_max_mw);
  out.saturated = out.u_mw != out.unclamped_mw;
  backcalc_mw_ = config_.anti_windup == AntiWindup::kBackCalculation
                     ? config_.ts_s / config_.tt_s * (out.u_mw - out.unclamped_mw)
                     : 0.0;
  i_mw_ = i;
  e_prev_c_ = e;
  return out;
}

}  // namespace retherm::control
