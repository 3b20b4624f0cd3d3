#include "retherm/engine/thermal_dose.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "retherm/oa/oa_calibration.h"
#include "validation.h"

namespace retherm::engine {

void DoseConfig::Validate() const {
  internal::RequireRange("dose.arrhenius_a_per_s", arrhenius_a_per_s, 0.0, 1e300, true);
  internal::RequireRange("dose.activation_energy_j_per_mol", activation_energy_j_per_mol, 1e3, 1e7);
  internal::RequireRange("dose.tissue_rise_factor", tissue_rise_factor, 0.1, 10.0);
  internal::RequireRange("dose.tissue_offset_c", tissue_offset_c, -20.0, 20.0);
  if (calibration_samples != 0) {
    internal::RequireRange("dose.calibration_samples", calibration_samples, oa::OaCalibration::kSamplesMin,
                           oa::OaCalibration::kSamplesMax);
  }
}

double TissueTemperatureC(const DoseConfig& c, double measured_c, double start_c) noexcept {
  return start_c + c.tissue_rise_factor * (measured_c - start_c) + c.tissue_offset_c;
}

double ArrheniusRatePerS(const DoseConfig& c, double tissue_c) noexcept {
  const double t_k = tissue_c + kZeroCelsiusK;
  if (!(t_k > 0.0)) return 0.0;
  return std::exp(std::log(c.arrhenius_a_per_s) - c.activation_energy_j_per_mol / (kGasConstantJPerMolK * t_k));
}

double TimeToDoseMs(const DoseConfig& c, double omega, double measured_c, double start_c) noexcept {
  const double rate = ArrheniusRatePerS(c, TissueTemperatureC(c, measured_c, start_c));
  if (!(rate > 0.0)) return std::numeric_limits<double>::infinity();
  return omega / rate * 1e3;
}

void DoseAccumulator::Begin(const DoseConfig& config, double start_c, double ts_s,
                            double gamma_offset_over_slope_c) noexcept {
  config_ = config;
  start_c_ = start_c;
  ts_s_ = ts_s;
  gamma_c_ = gamma_offset_over_slope_c;
  omega_ = 0.0;
  weighted_ = 0.0;
  last_sensitivity_ = 0.0;
  last_rate_ = 0.0;
  last_c_ = std::numeric_limits<double>::quiet_NaN();
  slope_c_per_s_ = 0.0;
  first_ = true;
}

void DoseAccumulator::Add(double measured_c) noexcept {
  const bool finite = std::isfinite(measured_c);
  const double tissue_c = finite ? TissueTemperatureC(config_, measured_c, start_c_) : 0.0;
  const double rate = finite ? ArrheniusRatePerS(config_, tissue_c) : last_rate_;
  const double increment = (first_ ? rate : 0.5 * (rate + last_rate_)) * ts_s_;
  omega_ += increment;
  if (finite) {
    const double t_k = tissue_c + kZeroCelsiusK;
    weighted_ += increment * config_.activation_energy_j_per_mol / (kGasConstantJPerMolK * t_k * t_k) *
                 config_.tissue_rise_factor * (gamma_c_ + measured_c);
    last_sensitivity_ = weighted_ / std::max(omega_, 1e-300);
  } else {
    weighted_ += increment * last_sensitivity_;
  }
  if (finite) {
    slope_c_per_s_ = std::isfinite(last_c_) ? (measured_c - last_c_) / ts_s_ : 0.0;
    last_c_ = measured_c;
  }
  last_rate_ = rate;
  first_ = false;
}

double DoseAccumulator::LeadDose(double lead_s) const noexcept {
  if (!(lead_s > 0.0) || !std::isfinite(last_c_)) return last_rate_ * std::max(lead_s, 0.0);
  const double rise_c = std::clamp(slope_c_per_s_ * lead_s, -kLeadExtrapolationMaxC, kLeadExtrapolationMaxC);
  const double ahead = ArrheniusRatePerS(config_, TissueTemperatureC(config_, last_c_ + rise_c, start_c_));
  return 0.5 * (last_rate_ + ahead) * lead_s;
}

bool DoseAccumulator::Reached(double target, double lead_s) const noexcept {
  return omega_ + LeadDose(lead_s) + 0.5 * last_rate_ * ts_s_ >= target;
}

}  // namespace retherm::engine
