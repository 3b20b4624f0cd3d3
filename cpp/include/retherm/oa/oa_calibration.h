#pragma once

#include <cstdint>

#include "retherm/oa/grueneisen.h"
#include "retherm/oa/oa_sample.h"

namespace retherm::oa {

/// Result of adding a sample to a calibration.
enum class CalibrationStatus : std::int8_t {
  kCollecting = 0,     ///< fewer than the required samples so far
  kComplete = 1,       ///< scale available
  kInvalidSample = 2,  ///< non-finite amplitude or energy, or energy <= 0
  kTooScattered = 3,   ///< relative spread of the normalised amplitudes too large
  kNonPositive = 4,    ///< mean normalised amplitude <= 0
};

const char* ToString(CalibrationStatus status);

/// Per-site OA calibration at a known temperature with the treatment laser off.
///
/// Each sample gives a normalised amplitude s_i = A_i / E_i (amplitude per uJ).
/// With n samples at the known start temperature T0 the site scale is
///
///   k = mean(s_i) / Gamma(T0),
///
/// and afterwards a sample converts to temperature as
///
///   T = Gamma^-1( A / (E k) ).
///
/// Allocation- and exception-free after construction.
class OaCalibration {
 public:
  /// The range of `samples_required` (300 = 100 ms at 3 kHz).
  static constexpr int kSamplesMin = 1;
  static constexpr int kSamplesMax = 300;

  /// `samples_required` in [kSamplesMin, kSamplesMax]; `max_relative_spread` > 0 bounds
  /// std(s_i)/mean(s_i). Throws std::invalid_argument on bad values.
  OaCalibration(const GrueneisenModel& model, int samples_required, double max_relative_spread);

  /// Start a calibration at the known temperature `start_temperature_c`, on
  /// the constructor's `samples_required` samples.
  void Begin(double start_temperature_c) noexcept;
  /// The same on `samples_required` samples (this calibration only; clamped
  /// to [kSamplesMin, kSamplesMax]): e.g. a longer one for a dose-guided shot.
  void Begin(double start_temperature_c, int samples_required) noexcept;

  /// Add one sample taken at the start temperature.
  [[nodiscard]] CalibrationStatus Add(const OaSample& sample) noexcept;

  bool complete() const { return complete_; }
  int count() const { return count_; }
  int samples_required() const { return required_; }
  /// Site scale k, amplitude per uJ per unit Gamma (valid once complete).
  double scale() const { return scale_; }
  /// std(s_i)/mean(s_i) of the samples of the completed calibration.
  double relative_spread() const { return spread_; }
  double start_temperature_c() const { return t0_c_; }

  /// Temperature in degC of a sample, using the completed calibration.
  /// NaN for an invalid sample.
  double TemperatureC(const OaSample& sample) const noexcept;

 private:
  GrueneisenModel model_;
  int default_required_;
  int required_;
  double max_spread_;
  double t0_c_ = 20.0;
  int count_ = 0;
  double sum_ = 0.0, sum_sq_ = 0.0;
  bool complete_ = false;
  double scale_ = 0.0;
  double spread_ = 0.0;
};

}  // namespace retherm::oa
