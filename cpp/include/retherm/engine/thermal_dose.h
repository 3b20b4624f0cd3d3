#pragma once

#include <limits>

namespace retherm::engine {

/// [dose]: the thermal dose, the Arrhenius damage integral
///
///   Omega(t) = integral of A exp(-E_a / (R T(s))) ds,  T in kelvin,
///
/// of the tissue temperature T, taken from the measured OA temperature as
/// T = T_start + tissue_rise_factor (T_OA - T_start) + tissue_offset_c (the
/// OA temperature is a depth average over the absorbing layer; the constants
/// refer to the tissue they were fitted on). Defaults: Schlott et al., "Automatic
/// temperature controlled retinal photocoagulation", J. Biomed. Opt. 17(6),
/// 061223 (2012): A = 3e44 1/s, E_a = 273 kJ/mol, fitted on rabbits in vivo;
/// the factor 1 and offset 0 (the OA temperature taken as the tissue's).
struct DoseConfig {
  double arrhenius_a_per_s = 3e44;
  double activation_energy_j_per_mol = 273e3;
  double tissue_rise_factor = 1.0;
  double tissue_offset_c = 0.0;
  /// OA calibration samples of a dose-guided shot (0: [calibration] samples, as every shot): the calibration's
  /// error is the dose's largest term, and a longer one costs its milliseconds with the laser off (docs/dose.md).
  int calibration_samples = 0;
  void Validate() const;
};

inline constexpr double kGasConstantJPerMolK = 8.314462618;  ///< R (CODATA 2018)
inline constexpr double kZeroCelsiusK = 273.15;

/// The tissue temperature the constants refer to, degC, from a measured one.
double TissueTemperatureC(const DoseConfig& c, double measured_c, double start_c) noexcept;

/// The damage rate dOmega/dt at tissue temperature `tissue_c`, 1/s
/// (exp(ln A - E_a / (R T)): no overflow; 0 below absolute zero or for NaN).
double ArrheniusRatePerS(const DoseConfig& c, double tissue_c) noexcept;

/// The time a measured temperature held at `measured_c` takes to give
/// `omega`, ms (inf when its rate is 0).
double TimeToDoseMs(const DoseConfig& c, double omega, double measured_c, double start_c) noexcept;

/// Omega over a shot's control steps: each step adds the trapezoid of the
/// rate at its measured temperature and the previous step's, times the
/// period (the first step its own rate times the period). Add() is O(1),
/// allocation- and exception-free.
class DoseAccumulator {
 public:
  /// `gamma_offset_over_slope_c`: the Grueneisen model's offset / slope, degC (GrueneisenModel), for
  /// CalibrationSensitivity().
  void Begin(const DoseConfig& config, double start_c, double ts_s, double gamma_offset_over_slope_c = 0.0) noexcept;
  /// One step at measured temperature `measured_c` (NaN: the rate of the
  /// previous step is held).
  void Add(double measured_c) noexcept;
  double omega() const noexcept { return omega_; }
  /// d ln(Omega) / d epsilon: how the dose moves with a relative error epsilon of the OA calibration's scale
  /// (the amplitude per unit Grueneisen coefficient). A scale too high by epsilon reads every temperature
  /// low by epsilon (offset / slope + T), degC, and the tissue's by tissue_rise_factor times that, so this is
  /// the dose-weighted mean of E_a / (R T_K^2) tissue_rise_factor (offset / slope + T) (0 before any dose).
  /// With the calibration's standard error epsilon_sd (relative spread / sqrt(samples)), the dose's relative
  /// standard deviation from the calibration is epsilon_sd times this.
  double CalibrationSensitivity() const noexcept { return omega_ > 0.0 ? weighted_ / omega_ : 0.0; }
  /// The rate at the last step's temperature, 1/s.
  double rate_per_s() const noexcept { return last_rate_; }
  /// Whether a dose given now comes closer to `target` than one more period
  /// would: omega + rate * Ts / 2 >= target (the laser's last period, ending
  /// the irradiation in the step nearest to the target, not the one past it).
  bool Reached(double target) const noexcept { return Reached(target, 0.0); }
  /// The same for a laser that goes off `lead_s` after the instant the last measurement stands for (the
  /// samples' mean lags the step, and the command reaches the laser a dead time later): the dose the site
  /// gets in that lead is added, at the rate of the temperature extrapolated along the last step's slope
  /// (trapezoid from the measured to the extrapolated; the extrapolation at most kLeadExtrapolationMaxC).
  /// With lead_s = 0 it is Reached(target).
  bool Reached(double target, double lead_s) const noexcept;
  /// The dose the site gets in `lead_s` after the last measurement, as Reached(target, lead_s) counts it.
  double LeadDose(double lead_s) const noexcept;
  static constexpr double kLeadExtrapolationMaxC = 5.0;

 private:
  DoseConfig config_{};
  double start_c_ = 0.0, ts_s_ = 1e-3;
  double omega_ = 0.0;
  double weighted_ = 0.0;  // sum of each increment times its temperature's sensitivity
  double gamma_c_ = 0.0;   // offset / slope of the Grueneisen model, degC
  double last_rate_ = 0.0;
  double last_sensitivity_ = 0.0;
  double last_c_ = std::numeric_limits<double>::quiet_NaN();  // the last finite measurement, degC
  double slope_c_per_s_ = 0.0;                                // between the last two finite measurements
  bool first_ = true;
};

}  // namespace retherm::engine
