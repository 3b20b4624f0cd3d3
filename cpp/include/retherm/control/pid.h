#pragma once

#include <cstdint>
#include <string>

#include "retherm/enum_names.h"

namespace retherm::control {

/// Discretisation of the integral term.
enum class IntegratorForm : std::int8_t {
  /// Tustin: I(z) = (Ts/Ti) (z + 1) / (2 (z - 1)); the form of the paper.
  kTrapezoidal = 0,
  /// Forward Euler: I(z) = (Ts/Ti) / (z - 1).
  kForwardEuler = 1,
  /// Backward Euler: I(z) = (Ts/Ti) z / (z - 1).
  kBackwardEuler = 2,
};

/// Discretisation of the derivative term.
enum class DerivativeForm : std::int8_t {
  /// Backward difference: D(z) = (Td/Ts) (z - 1) / z.
  kBackwardDifference = 0,
};

/// How the integral state is kept from winding up at the power limits.
enum class AntiWindup : std::int8_t {
  /// No correction (the output is still clamped).
  kNone = 0,
  /// The paper's integral sum correction: if u_p + u_i leaves
  /// [u_min, u_max], reset u_i so that u_p + u_i equals the bound it crossed.
  /// The derivative part is not considered.
  kIntegralSumCorrection = 1,
  /// Back-calculation: u_i(k+1) += (Ts/Tt) (u(k) - v(k)), with v the
  /// unclamped and u the clamped output, Tt the tracking time constant.
  kBackCalculation = 2,
};

/// The names of the forms as config files spell them ([pid] integrator,
/// derivative, anti_windup), in the order the loader lists them.
inline constexpr EnumName<IntegratorForm> kIntegratorFormNames[] = {
    {IntegratorForm::kTrapezoidal, "trapezoidal"},
    {IntegratorForm::kForwardEuler, "forward_euler"},
    {IntegratorForm::kBackwardEuler, "backward_euler"},
};
inline constexpr EnumName<DerivativeForm> kDerivativeFormNames[] = {
    {DerivativeForm::kBackwardDifference, "backward_difference"},
};
inline constexpr EnumName<AntiWindup> kAntiWindupNames[] = {
    {AntiWindup::kIntegralSumCorrection, "integral_sum_correction"},
    {AntiWindup::kBackCalculation, "back_calculation"},
    {AntiWindup::kNone, "none"},
};

/// The name in the tables above ("unknown" for a value outside the enum).
const char* ToString(IntegratorForm form);
const char* ToString(DerivativeForm form);
const char* ToString(AntiWindup mode);

/// Parameters of the discrete PID in parallel ("ideal") form
///
///   u = Kp (1 + I(z) + D(z)) e,
///
/// with I(z) and D(z) chosen by `integrator` and `derivative`. With the
/// defaults (trapezoidal, backward difference) the difference equations are
///
///   u_p(k) = Kp e(k)
///   u_i(k) = u_i(k-1) + Kp Ts / (2 Ti) (e(k) + e(k-1))
///   u_d(k) = Kp Td / Ts (e(k) - e(k-1))
///   v(k)   = u_p(k) + u_i(k) + u_d(k),   u(k) = clamp(v(k), u_min, u_max).
struct PidConfig {
  double kp_mw_per_c = 0.0;  ///< proportional gain, mW per degC of error
  double ti_s = 1.0;         ///< integral time, s (> 0)
  double td_s = 0.0;         ///< derivative time, s (may be negative)
  double ts_s = 1e-3;        ///< sample time, s
  IntegratorForm integrator = IntegratorForm::kTrapezoidal;
  DerivativeForm derivative = DerivativeForm::kBackwardDifference;
  AntiWindup anti_windup = AntiWindup::kIntegralSumCorrection;
  double tt_s = 0.0;        ///< back-calculation tracking time, s (> 0 if used)
  double u_min_mw = 0.0;    ///< lower output limit, mW
  double u_max_mw = 120.0;  ///< upper output limit, mW

  /// Throws std::invalid_argument naming the field, its value and the range.
  void Validate() const;
};

/// The parts of one PID output, mW.
struct PidOutput {
  double p_mw = 0.0;
  double i_mw = 0.0;
  double d_mw = 0.0;
  double unclamped_mw = 0.0;  ///< v = p + i + d
  double u_mw = 0.0;          ///< clamped to [u_min, u_max]
  bool saturated = false;
};

/// Discrete PID with anti-windup. Step() is allocation- and exception-free.
class Pid {
 public:
  /// Validates `config` (throws std::invalid_argument).
  explicit Pid(const PidConfig& config);

  /// Zero error history and integral state.
  void Reset();

  /// Bumpless transfer: set the state so that the next Step(error_c) returns
  /// `u_mw` before clamping (e(k-1) = error_c, so the derivative part is 0,
  /// and the integral u_i = u_mw - (Kp + Kp Ts/Ti) error_c for every
  /// integrator form).
  void Preset(double u_mw, double error_c) noexcept;

  /// One sample: error e(k) in degC, returns the command parts in mW.
  /// A non-finite error gives u = u_min and leaves the state untouched.
  [[nodiscard]] PidOutput Step(double error_c) noexcept;

  const PidConfig& config() const { return config_; }
  double integral_mw() const { return i_mw_; }
  double previous_error_c() const { return e_prev_c_; }

 private:
  PidConfig config_;
  double ki_ = 0.0;  // Kp Ts / Ti
  double kd_ = 0.0;  // Kp Td / Ts
  double e_prev_c_ = 0.0;
  double i_mw_ = 0.0;
  double backcalc_mw_ = 0.0;  // (Ts/Tt)(u - v) of the previous sample
};

}  // namespace retherm::control
