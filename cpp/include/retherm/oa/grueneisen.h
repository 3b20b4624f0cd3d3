#pragma once

namespace retherm::oa {

/// The Grueneisen coefficient as a linear function of temperature,
///
///   Gamma(T) = offset + slope_per_c * T,   T in degC,
///
/// water's being close to Gamma(T) ~ 0.0043 + 0.0053 T (paper, Sec. 2.1).
/// The OA peak amplitude of a site is proportional to Gamma(T) times the
/// probe pulse energy.
struct GrueneisenModel {
  double offset = 0.0043;
  double slope_per_c = 0.0053;

  /// Throws std::invalid_argument unless both are finite, slope > 0 and
  /// Gamma(0 degC) = offset > 0 (not strictly needed, but true of tissue).
  void Validate() const;

  double Gamma(double temperature_c) const { return offset + slope_per_c * temperature_c; }
  /// Inverse: the temperature in degC whose coefficient is `gamma`.
  double TemperatureC(double gamma) const { return (gamma - offset) / slope_per_c; }
};

}  // namespace retherm::oa
