#include "retherm/oa/oa_calibration.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "validation.h"

namespace retherm::oa {

const char* ToString(CalibrationStatus status) {
  switch (status) {
    case CalibrationStatus::kCollecting:
      return "collecting";
    case CalibrationStatus::kComplete:
      return "complete";
    case CalibrationStatus::kInvalidSample:
      return "invalid sample (non-finite amplitude or energy, or energy <= 0)";
    case CalibrationStatus::kTooScattered:
      return "calibration samples too scattered";
    case CalibrationStatus::kNonPositive:
      return "mean normalised amplitude <= 0";
  }
  return "unknown";
}

OaCalibration::OaCalibration(const GrueneisenModel& model, int samples_required, double max_relative_spread)
    : model_(model),
      default_required_(samples_required),
      required_(samples_required),
      max_spread_(max_relative_spread) {
  model_.Validate();
  internal::RequireRange("calibration.samples", samples_required, kSamplesMin, kSamplesMax);
  internal::RequireRange("calibration.max_relative_spread", max_relative_spread, 0.0, 10.0, true);
}

void OaCalibration::Begin(double start_temperature_c) noexcept { Begin(start_temperature_c, default_required_); }

void OaCalibration::Begin(double start_temperature_c, int samples_required) noexcept {
  required_ = std::clamp(samples_required, kSamplesMin, kSamplesMax);
  t0_c_ = start_temperature_c;
  count_ = 0;
  sum_ = sum_sq_ = 0.0;
  complete_ = false;
  scale_ = 0.0;
  spread_ = 0.0;
}

CalibrationStatus OaCalibration::Add(const OaSample& sample) noexcept {
  if (complete_) return CalibrationStatus::kComplete;
  if (!std::isfinite(sample.amplitude) || !std::isfinite(sample.pulse_energy_uj) || sample.pulse_energy_uj <= 0.0) {
    return CalibrationStatus::kInvalidSample;
  }
  const double s = sample.amplitude / sample.pulse_energy_uj;
  sum_ += s;
  sum_sq_ += s * s;
  ++count_;
  if (count_ < required_) return CalibrationStatus::kCollecting;
  const double mean = sum_ / count_;
  if (!(mean > 0.0)) return CalibrationStatus::kNonPositive;
  const double var = count_ > 1 ? std::max(0.0, (sum_sq_ - count_ * mean * mean) / (count_ - 1)) : 0.0;
  spread_ = std::sqrt(var) / mean;
  if (spread_ > max_spread_) return CalibrationStatus::kTooScattered;
  const double gamma0 = model_.Gamma(t0_c_);
  if (!(gamma0 > 0.0)) return CalibrationStatus::kNonPositive;
  scale_ = mean / gamma0;
  complete_ = true;
  return CalibrationStatus::kComplete;
}

double OaCalibration::TemperatureC(const OaSample& sample) const noexcept {
  if (!complete_ || !std::isfinite(sample.amplitude) || !std::isfinite(sample.pulse_energy_uj) ||
      sample.pulse_energy_uj <= 0.0) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  return model_.TemperatureC(sample.amplitude / (sample.pulse_energy_uj * scale_));
}

}  // namespace retherm::oa
