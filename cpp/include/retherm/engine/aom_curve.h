#pragma once

namespace retherm::engine {

/// Calibration of the acousto-optic modulator: treatment power against the
/// drive level v in [0, 1],
///
///   P(v) = power_full_drive_mw * sin^2(pi/2 * v),
///
/// and its inverse v(P) = (2/pi) asin(sqrt(P / power_full_drive_mw)).
struct AomCurve {
  double power_full_drive_mw = 150.0;

  /// Throws std::invalid_argument unless finite and > 0.
  void Validate() const;

  /// Power in mW at drive level v (v is clamped to [0, 1]).
  double PowerMw(double drive_level) const noexcept;
  /// Drive level for power P (P is clamped to [0, power_full_drive_mw]).
  double DriveLevel(double power_mw) const noexcept;
};

}  // namespace retherm::engine
