#include "retherm/engine/shot.h"

#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "validation.h"

namespace retherm::engine {

ShotRequest ResolveShotRequest(const ShotRequest& request, const EngineConfig& config) {
  ShotRequest r = request;
  if (r.max_irradiation_ms == 0.0) r.max_irradiation_ms = config.limits.irradiation_max_ms;
  // Only NaN and 0 mean "the config's default" (shot_request_t): an infinite
  // start temperature is an error for ValidateShotRequest to name.
  if (std::isnan(r.start_temperature_c) || r.start_temperature_c == 0.0) {
    r.start_temperature_c = config.calibration.start_temperature_c;
  }
  return r;
}

std::string ValidateShotRequest(const ShotRequest& request, const EngineConfig& config) {
  try {
    const ShotRequest r = ResolveShotRequest(request, config);
    if (r.shot_id <= 0) internal::Invalid("shot.shot_id", static_cast<double>(r.shot_id), "> 0");
    internal::RequireRange("shot.start_temperature_c", r.start_temperature_c, CalibrationConfig::kStartTemperatureMinC,
                           CalibrationConfig::kStartTemperatureMaxC);
    internal::RequireRange("shot.aim_c", r.aim_c, r.start_temperature_c, config.limits.temperature_max_c, true, true);
    internal::RequireRange("shot.max_irradiation_ms", r.max_irradiation_ms, 1.0, config.limits.irradiation_max_ms);
    internal::RequireRange("shot.duration_ms", r.duration_ms, config.ts_s * 1e3, r.max_irradiation_ms);
    internal::RequireRange("shot.dose_target", r.dose_target, 0.0, ShotRequest::kDoseTargetMax);
    if (r.dose_target > 0.0) {
      // The most the aim can give: held from the first step to the cap (the rise only gives less).
      const double most =
          ArrheniusRatePerS(config.dose, TissueTemperatureC(config.dose, r.aim_c, r.start_temperature_c)) *
          r.max_irradiation_ms * 1e-3;
      if (!(most >= r.dose_target)) {
        std::ostringstream s;
        s.precision(4);
        s << "shot.dose_target = " << r.dose_target << " cannot be reached at shot.aim_c = " << r.aim_c
          << " degC within shot.max_irradiation_ms = " << r.max_irradiation_ms << " (at most Omega = " << most
          << " there; the aim would need " << TimeToDoseMs(config.dose, r.dose_target, r.aim_c, r.start_temperature_c)
          << " ms)";
        throw std::invalid_argument(s.str());
      }
    }
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return {};
}

void ShotMetricsAccumulator::Begin(double aim_c, double ts_s) {
  *this = ShotMetricsAccumulator();
  aim_c_ = aim_c;
  ts_s_ = ts_s;
  max_c_ = -std::numeric_limits<double>::infinity();
}

void ShotMetricsAccumulator::Add(double temperature_c, double power_mw) noexcept {
  const double ts_ms = ts_s_ * 1e3;
  if (!risen_ && temperature_c >= aim_c_) {
    risen_ = true;
    if (k_ == 0) {
      t_rise_ms_ = 0.0;
    } else {
      const double frac = (aim_c_ - prev_c_) / (temperature_c - prev_c_);
      t_rise_ms_ = (k_ - 1 + frac) * ts_ms;
    }
  }
  if (risen_) {
    sum_after_ += temperature_c;
    ++n_after_;
  }
  if (temperature_c > max_c_) max_c_ = temperature_c;
  if (power_mw > peak_power_mw_) peak_power_mw_ = power_mw;
  energy_mj_ += power_mw * ts_s_;  // mW * s = mJ
  prev_c_ = temperature_c;
  ++k_;
}

ShotMetrics ShotMetricsAccumulator::Finish() const noexcept {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  ShotMetrics m;
  m.samples = k_;
  m.t_rise_ms = risen_ ? t_rise_ms_ : kNaN;
  m.overshoot_pct = k_ > 0 ? (max_c_ - aim_c_) / aim_c_ * 100.0 : kNaN;
  m.t_ratio_pct = n_after_ > 0 ? sum_after_ / n_after_ / aim_c_ * 100.0 : kNaN;
  m.peak_temperature_c = k_ > 0 ? max_c_ : kNaN;
  m.peak_power_mw = peak_power_mw_;
  m.energy_mj = energy_mj_;
  return m;
}

}  // namespace retherm::engine
