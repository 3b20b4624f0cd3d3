#pragma once

namespace retherm::plant {

/// One irradiated retinal site: the first-order thermal model of the paper
/// (Eq. 2),
///
///   tau d(dT)/dt = -dT + kappa P_L,
///
/// with dT the temperature rise over the start temperature, degC, and P_L the
/// treatment power, mW. With P_L held constant over a step h the exact
/// solution is
///
///   dT(t + h) = a dT(t) + (1 - a) kappa P_L,   a = exp(-h / tau).
struct ThermalSiteParams {
  double tau_ms = 22.0;           ///< time constant, ms (> 0)
  double kappa_c_per_mw = 0.837;  ///< static gain, degC/mW (> 0)
  double start_temperature_c = 20.0;
  void Validate() const;
};

class ThermalSite {
 public:
  explicit ThermalSite(const ThermalSiteParams& params);

  /// Advance by `dt_s` seconds with power held at `power_mw`.
  void Advance(double power_mw, double dt_s) noexcept;
  void Reset() { rise_c_ = 0.0; }

  double rise_c() const { return rise_c_; }
  double temperature_c() const { return params_.start_temperature_c + rise_c_; }
  const ThermalSiteParams& params() const { return params_; }

 private:
  ThermalSiteParams params_;
  double rise_c_ = 0.0;
};

}  // namespace retherm::plant
