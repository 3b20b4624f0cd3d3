#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "retherm/enum_names.h"

namespace retherm::control {

/// What the engine does when the loop's dead time is above
/// ModelBasedConfig::max_dead_time_us, or not measured, at a shot's request.
enum class DeadTimePolicy : std::int8_t {
  kPid = 0,     ///< the shot runs on the PID (the reason says why)
  kReject = 1,  ///< the shot is refused (REJECTED, with the reason)
};

/// The names of the policies as config files spell them ([model_based] dead_time_policy).
inline constexpr EnumName<DeadTimePolicy> kDeadTimePolicyNames[] = {
    {DeadTimePolicy::kPid, "pid"},
    {DeadTimePolicy::kReject, "reject"},
};

const char* ToString(DeadTimePolicy policy);

/// Parameters of the model-based (multiple-model) controller.
///
/// Plant (the paper's Eq. 2): tau d(dT)/dt = -dT + kappa P_L, dT the rise
/// over the start temperature (degC), P_L in mW. Sampled as the engine sees
/// it (command u(k) applied at step k and held for Ts; measurement y(k) the
/// mean of the n = oa_per_step OA samples at the end of each n-th of the
/// period before step k), with x(k) the true rise at step k,
///
///   x(k+1) = a x(k) + (1 - a) kappa u(k),          a = exp(-Ts/tau),
///   y(k+1) = c x(k) + (1 - c) kappa u(k),          c = mean_{m=1..n} exp(-m Ts/(n tau)),
///
/// i.e. y/u = q^-1 (b0 + b1 q^-1)/(1 - a q^-1), b0 = kappa (1 - c),
/// b1 = c kappa (1 - a) - a b0 (the paper's identified structure, nk = 1).
///
/// Candidates: n_tau log-spaced time constants tau_i over
/// [tau_min / (1 + margin_rel), tau_max (1 + margin_rel)]; at each, every gain
/// kappa of the band of the paper's Eq. 4, kappa = slope tau_s + intercept
/// +- band clipped to [kappa_min, kappa_max] (at tau clipped to the band),
/// widened to [lo_i, hi_i] = [lo (1 - margin_rel), hi (1 + margin_rel)].
///
/// The site starts at rest, so a candidate's simulated state on the applied
/// command is kappa times that of the unit-gain model of tau_i, xt_i, and its
/// prediction kappa z_i with z_i(k) = c_i xt_i(k-1) + (1 - c_i) u(k-1). Its
/// normalised residual cost is then an exact quadratic in kappa,
///
///   J_i(kappa) = (S_yy - 2 kappa S_zy + kappa^2 S_zz) / sigma_y^2,
///   S_zy(k) = lambda S_zy(k-1) + z_i(k) y(k), ... ,
///
/// with lambda = exp(-Ts/memory) and sigma_y = noise_c / sqrt(n): recursive
/// least squares in kappa with forgetting, O(1) per tau. (The offset d below
/// is kept out of the fit: with it inside, d and kappa could trade against
/// each other in a steady hold and d would drift with the noise.) The band is
/// the prior: outside [lo, hi] (unwidened) the cost gains
/// prior_weight ((kappa - hi)/(margin_rel hi))^2 (likewise below lo), so the
/// widening is plausible only when the data show it. J_i stays convex and
/// piecewise quadratic: kappa*_i (its minimiser on [lo_i, hi_i]) and the
/// plausible interval are closed form. J*_i = J_i(kappa*_i), J_min = min_i
/// J*_i. With n_eff(k) = sum_{m<=k}
/// lambda^m the expected cost of the true site, the noise scale is
/// s = clamp((J_min + 1) / n_eff, 1, (noise_max_c/noise_c)^2) (+1: the fitted
/// kappa), so that a noisier probe than configured widens the plausible set.
/// The plausible set is {(tau_i, kappa): J_i(kappa) <= J_min + plausibility s,
/// kappa in [lo_i, hi_i]}, an interval of kappa per tau; tau_i is weighted
/// w_i = (1 - (J*_i - J_min) / (plausibility s))^2 if plausible.
///
/// Command: with A = sum w kappa* a xt / sum w, B = sum w kappa* (1 - a) / sum w
/// (the weighted prediction x(k+1) = A + B u) and R the aim rise,
///
///   u_track = (R + beta - d - A) / B          (deadbeat on the estimate)
///   u_safe  = min_{plausible (i, kappa)} (R + margin - d - a_i kappa xt_i) / ((1 - a_i) kappa)
///   u(k)    = clamp(min(u_track, u_safe), 0, power_max_mw),
///
/// margin = overshoot_margin_rel R + overshoot_margin_c, and the approach bias
/// beta = target_bias_rel R + target_bias_c (< margin) until holding, then
/// decaying with trim_time: landing a little above the aim rather than a
/// little short of it, where a slow site would need many ms to creep up,
/// while u_safe still caps every plausible candidate at R + margin. The minimum over
/// kappa is at the upper end of each plausible interval. A first-order site
/// peaks at the end of a step, and a candidate held at R/kappa from then on
/// never rises further, so u_safe is the largest power that no plausible
/// candidate predicts to overshoot R + margin; it is full power until the last
/// moment. Once u < power_max_mw for the first time (holding), the offset d
/// follows the weighted residual, d += (Ts/trim_time) (y - yhat - d), which
/// keeps the hold offset-free under a mismatch the fit cannot absorb (a gain
/// outside the widened band, a second slow mode).
///
/// Dead time (SetDeadTime(), default 0, the lock-step convention above): the
/// command decided at step k acts from t_k + d until t_{k+1} + d, t_k the
/// instant of the newest sample of y(k). With e(s) = exp(-s/tau) and h = Ts/n,
///
///   x(k+1) = a x(k) + (e(Ts - d) - a) kappa u(k-1) + (1 - e(Ts - d)) kappa u(k),
///   y(k+1) = c x(k) + p kappa u(k-1) + q kappa u(k),
///   p = mean_m [m h <= d ? 1 - e(m h) : e(m h - d) - e(m h)],  q = 1 - c - p,
///
/// exact for d < Ts; the fit and u_track (which then brings the estimate to
/// R + beta at t_{k+1} + d) use the nominal d. The bound u_safe holds for every
/// dead time in [d_lo, d_hi], drawn anew at each step: the switch from u(k-1)
/// to u(k) at t_k + s and the end of u(k) at t_k + E, s in [d_lo, d_hi] and
/// E in [Ts + d_lo, Ts + d_hi], the site's rise at t_k + E is
///
///   kappa (e(E) x(k) + (e(E - s) - e(E)) u(k-1) + (1 - e(E - s)) u(k)),
///
/// monotone in s and in E (a first-order site under a held input moves
/// monotonically towards kappa u), so its largest value over the box is at
/// one of the four corners and u_safe is the smallest of the four linear
/// bounds. The rise is largest at a switch instant, so bounding every
/// interval's end bounds the whole trajectory. When the laser bridge has
/// reported when it applied the previous command (Step()'s
/// `previous_dead_time_us`), the model takes that switch instant instead of
/// the nominal one, and x(k) is exact; when it has not, x(k) is uncertain by
/// that switch: the bound then uses x(k) + delta(k), delta(k) = a delta(k-1) +
/// max(0, max_{s in {d_lo, d_hi}} (e(Ts - s) - e(Ts - d)) (u(k-2) - u(k-1))),
/// the largest excess of any switch time in the interval over the nominal
/// one (delta decays with the site; a reported switch adds nothing to it).
///
/// Safety: the controller gives up (explained() false, the engine falls back
/// to its PID) when J_min exceeds (noise_max_c/noise_c)^2 (n_eff + 5 sqrt(2
/// n_eff)) (no candidate explains the measurements at any tolerated noise
/// level: a site outside the widened band, a probe that lies) or when
/// |d| > offset_max_rel R + 1 degC (a hold that needs a larger correction than
/// a model mismatch would).
struct ModelBasedConfig {
  double tau_min_ms = 7.27;  ///< band, paper Table 1
  double tau_max_ms = 77.65;
  double kappa_min_c_per_mw = 0.33;
  double kappa_max_c_per_mw = 1.86;
  double slope_c_per_mw_s = 17.33;  ///< paper Eq. 4: kappa = slope tau_s + intercept +- band
  double intercept_c_per_mw = 0.36;
  double band_c_per_mw = 0.2;
  double margin_rel = 0.25;            ///< candidate set = band widened by this fraction
  int n_tau = 64;                      ///< candidate time constants
  double noise_c = 0.5;                ///< OA noise std per sample, degC
  double noise_max_c = 1.5;            ///< highest noise level still explained, degC
  double memory_ms = 30.0;             ///< residual forgetting time, ms
  double plausibility = 6.0;           ///< chi-square distance to the best still plausible
  double prior_weight = 12.0;          ///< cost of a gain at the widened edge of the band (0: flat prior)
  double overshoot_margin_rel = 0.02;  ///< of the rise
  double overshoot_margin_c = 0.2;     ///< degC
  double target_bias_rel = 0.01;       ///< approach bias, of the rise
  double target_bias_c = 0.1;          ///< approach bias, degC
  double trim_time_ms = 8.0;           ///< time constant of the offset trim (and of the bias decay), ms
  double offset_max_rel = 0.4;         ///< largest trim, of the rise (+ 1 degC)
  /// The engine runs this controller only while the dead time it plans with
  /// (the estimate's p99 + dead_time_margin_us) is at most this, us; above
  /// it, dead_time_policy decides. The plan's model is exact below one period
  /// (Validate() allows up to 0.9 Ts); 850 us covers a bridge 0.4 ms slower
  /// than a loaded host's loopback transport (~0.1-0.45 ms at p99).
  double max_dead_time_us = 850.0;
  double dead_time_margin_us = 10.0;  ///< added to the estimate's p99 (and taken off its minimum), us
  DeadTimePolicy dead_time_policy = DeadTimePolicy::kPid;
  // Set by the engine from [controller], [calibration], [limits]:
  double ts_s = 1e-3;           ///< sample time, s
  int oa_per_step = 3;          ///< OA samples averaged per step
  double power_max_mw = 120.0;  ///< command limit, mW
  // The range of n_tau (Validate() and the TOML reader refuse others).
  static constexpr int kNTauMin = 1;
  static constexpr int kNTauMax = 1000;

  /// Throws std::invalid_argument naming the field, its value and the range.
  void Validate() const;
};

/// One step's command and what the controller believes.
struct ModelBasedOutput {
  double u_mw = 0.0;            ///< command, in [0, power_max_mw] (0 if not explained)
  double track_mw = 0.0;        ///< deadbeat command on the estimate (unclamped)
  double safe_mw = 0.0;         ///< largest command no plausible candidate overshoots with
  double tau_ms = 0.0;          ///< weighted estimate of tau
  double kappa_c_per_mw = 0.0;  ///< weighted estimate of kappa
  double offset_c = 0.0;        ///< trim d
  double cost_min = 0.0;        ///< J_min
  int plausible = 0;            ///< plausible candidates
  bool holding = false;         ///< past the first command below the limit
  bool explained = true;        ///< false: no candidate explains (fallback)
};

/// Why the controller gave up.
enum class ModelBasedVerdict : std::int8_t {
  kExplained = 0,
  kNoCandidate = 1,     ///< J_min above the fallback threshold
  kOffsetTooLarge = 2,  ///< |d| above offset_max_rel R + 1 degC
  kNonFinite = 3,       ///< non-finite measurement
};

const char* ToString(ModelBasedVerdict verdict);

/// The multiple-model controller. Begin() and Step() neither allocate, throw,
/// lock nor do I/O; every array is sized at construction.
class ModelBasedController {
 public:
  /// Validates `config` (throws std::invalid_argument) and builds the candidates.
  explicit ModelBasedController(const ModelBasedConfig& config);

  /// A new shot with aim rise `rise_c` (> 0) over the start temperature.
  void Begin(double rise_c) noexcept;

  /// The dead time to plan with, us: the nominal (the model's) and the
  /// interval [lo, hi] the safety bound holds for (see above). Clamped to
  /// [0, kMaxDeadTimeRel Ts], lo <= nominal <= hi. Takes effect from the next Step();
  /// kept across Begin(). Recomputes the candidates' coefficients (64 x 9
  /// exponentials), allocation-free.
  void SetDeadTime(double nominal_us, double lo_us, double hi_us) noexcept;

  /// One sample: measured rise y(k) over the start temperature, degC; the
  /// returned command is meant to act from t_k + d until t_{k+1} + d (d the
  /// dead time of SetDeadTime(), 0 by default: at once, held for Ts).
  /// `previous_dead_time_us`: when the previous command was applied, us after
  /// t_{k-1}, as the laser bridge reported it (NaN: not reported; the plan
  /// then holds for any instant in [d_lo, d_hi]). After a verdict other than
  /// kExplained, returns u = 0 and explained = false.
  [[nodiscard]] ModelBasedOutput Step(double measured_rise_c, double previous_dead_time_us = kUnknownDeadTime) noexcept;
  static constexpr double kUnknownDeadTime = std::numeric_limits<double>::quiet_NaN();
  /// The largest dead time the model holds for, of Ts (SetDeadTime() clamps to it).
  static constexpr double kMaxDeadTimeRel = 0.95;

  const ModelBasedConfig& config() const { return config_; }
  int candidates() const { return static_cast<int>(cand_.size()); }
  double candidate_tau_ms(int i) const { return cand_[static_cast<std::size_t>(i)].tau_ms; }
  /// This step's least-squares kappa*_i and its cost J*_i.
  double candidate_kappa_c_per_mw(int i) const { return kappa_[static_cast<std::size_t>(i)]; }
  double candidate_cost(int i) const { return cost_[static_cast<std::size_t>(i)]; }
  /// This step's state of candidate (tau_i, kappa*_i): its true rise at step k, degC.
  double candidate_rise_c(int i) const {
    return kappa_[static_cast<std::size_t>(i)] * xt_[static_cast<std::size_t>(i)];
  }
  /// This step's weight of tau_i (-1: not plausible).
  double candidate_weight(int i) const { return weight_[static_cast<std::size_t>(i)]; }
  ModelBasedVerdict verdict() const { return verdict_; }
  double dead_time_nominal_us() const { return d_nom_us_; }
  double dead_time_lo_us() const { return d_lo_us_; }
  double dead_time_hi_us() const { return d_hi_us_; }
  int steps() const { return k_; }
  double offset_c() const { return offset_c_; }
  const ModelBasedOutput& last() const { return last_; }

 private:
  struct Candidate {
    double tau_ms;
    double a, c;        // exp(-Ts/tau), mean of exp(-m Ts/(n tau))
    double lo, hi;      // widened band of kappa at tau
    double lo_b, hi_b;  // the band itself
    double p_lo, p_hi;  // prior curvature outside the band, per kappa^2
    // Dead-time coefficients (SetDeadTime()): at the nominal d,
    double bp, bc;  // x(k+1) = a x + bp u(k-1) + bc u(k)
    double p, q;    // y(k+1) = c x + p u(k-1) + q u(k)
    double e_tr;    // e(Ts + d): the tracking prediction at t_{k+1} + d
    // the four corners (s, E) of the safety bound: e(E) and e(E - s),
    std::array<double, 4> e_end, e_run;
    double ex_lo, ex_hi;  // e(Ts - s) - e(Ts - d) at s = d_lo, d_hi (the envelope delta)
  };
  void Coefficients(Candidate* cd) const noexcept;
  /// J_i(kappa) with the prior: the fit's cost plus prior_weight ((kappa - hi_b)/(margin hi_b))^2 above
  /// the band (and likewise below), 0 inside it.
  double Cost(std::size_t i, double kappa) const noexcept;
  /// The largest kappa in [lo_i, hi_i] with Cost(i, kappa) <= limit (kappa_i* is below it).
  double UpperPlausible(std::size_t i, double limit) const noexcept;
  ModelBasedConfig config_;
  std::vector<Candidate> cand_;
  std::vector<double> xt_;         // unit-gain true rise at step k
  std::vector<double> szz_, szy_;  // forgetting sums
  std::vector<double> kappa_;      // this step's kappa*
  std::vector<double> cost_;       // this step's J*
  std::vector<double> weight_;     // this step's weight, -1 if not plausible
  std::vector<double> z_;          // this step's unit-gain predicted measurement
  std::vector<double> dx_;         // unit-gain envelope delta of the state (dead-time uncertainty)
  double syy_ = 0.0;
  double lambda_ = 0.0, inv_var_ = 0.0, s_max_ = 1.0, trim_gain_ = 0.0;
  double rise_c_ = 0.0, margin_c_ = 0.0, bias_c_ = 0.0, bias_decay_ = 0.0;
  double u_prev_ = 0.0, u_prev2_ = 0.0, offset_c_ = 0.0, n_eff_ = 0.0;
  double d_nom_us_ = 0.0, d_lo_us_ = 0.0, d_hi_us_ = 0.0;
  int corners_ = 1;  // distinct corners of the bound (1 when d_lo == d_hi)
  bool holding_ = false;
  int k_ = 0;
  ModelBasedVerdict verdict_ = ModelBasedVerdict::kExplained;
  ModelBasedOutput last_;
};

}  // namespace retherm::control
