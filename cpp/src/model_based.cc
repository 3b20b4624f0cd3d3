#include "retherm/control/model_based.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "validation.h"

namespace retherm::control {

using internal::RequireRange;

const char* ToString(ModelBasedVerdict verdict) {
  switch (verdict) {
    case ModelBasedVerdict::kExplained:
      return "explained";
    case ModelBasedVerdict::kNoCandidate:
      return "no_candidate";
    case ModelBasedVerdict::kOffsetTooLarge:
      return "offset_too_large";
    case ModelBasedVerdict::kNonFinite:
      return "non_finite";
  }
  return "unknown";
}

const char* ToString(DeadTimePolicy policy) { return NameOf(kDeadTimePolicyNames, policy); }

void ModelBasedConfig::Validate() const {
  RequireRange("model_based.tau_min_ms", tau_min_ms, 0.1, 1e4);
  RequireRange("model_based.tau_max_ms", tau_max_ms, tau_min_ms, 1e4);
  RequireRange("model_based.kappa_min_c_per_mw", kappa_min_c_per_mw, 0.0, 100.0, true);
  RequireRange("model_based.kappa_max_c_per_mw", kappa_max_c_per_mw, kappa_min_c_per_mw, 100.0);
  RequireRange("model_based.slope_c_per_mw_s", slope_c_per_mw_s, -1e4, 1e4);
  RequireRange("model_based.intercept_c_per_mw", intercept_c_per_mw, -100.0, 100.0);
  RequireRange("model_based.band_c_per_mw", band_c_per_mw, 0.0, 100.0);
  RequireRange("model_based.margin_rel", margin_rel, 0.0, 0.9);
  RequireRange("model_based.n_tau", n_tau, kNTauMin, kNTauMax);
  RequireRange("model_based.noise_c", noise_c, 0.0, 20.0, true);
  RequireRange("model_based.noise_max_c", noise_max_c, noise_c, 50.0);
  RequireRange("model_based.memory_ms", memory_ms, 1.0, 1e4);
  RequireRange("model_based.plausibility", plausibility, 0.0, 1e4, true);
  RequireRange("model_based.prior_weight", prior_weight, 0.0, 1e4);
  RequireRange("model_based.overshoot_margin_rel", overshoot_margin_rel, 0.0, 0.5);
  RequireRange("model_based.overshoot_margin_c", overshoot_margin_c, 0.0, 10.0);
  RequireRange("model_based.target_bias_rel", target_bias_rel, 0.0, overshoot_margin_rel);
  RequireRange("model_based.target_bias_c", target_bias_c, 0.0, overshoot_margin_c);
  RequireRange("model_based.trim_time_ms", trim_time_ms, ts_s * 1e3, 1e4);
  RequireRange("model_based.offset_max_rel", offset_max_rel, 0.0, 10.0, true);
  RequireRange("controller.ts_s", ts_s, 1e-5, 1.0);
  // The plan's model is exact for dead times below one period.
  RequireRange("model_based.max_dead_time_us", max_dead_time_us, 0.0, 0.9 * ts_s * 1e6);
  RequireRange("model_based.dead_time_margin_us", dead_time_margin_us, 0.0, 0.5 * ts_s * 1e6);
  RequireRange("calibration.average_window (model_based oa_per_step)", oa_per_step, 1, 16);
  RequireRange("limits.power_max_mw (model_based)", power_max_mw, 0.0, 1e4, true);
  // The band must hold a gain at every time constant.
  for (int i = 0; i <= 100; ++i) {
    const double tau = tau_min_ms + (tau_max_ms - tau_min_ms) * i / 100.0;
    const double centre = slope_c_per_mw_s * tau * 1e-3 + intercept_c_per_mw;
    const double lo = std::max(centre - band_c_per_mw, kappa_min_c_per_mw);
    const double hi = std::min(centre + band_c_per_mw, kappa_max_c_per_mw);
    if (hi < lo) {
      internal::Invalid("model_based band at tau_ms", tau,
                        "a time constant where slope tau_s + intercept +- band meets [kappa_min, kappa_max]");
    }
  }
}

ModelBasedController::ModelBasedController(const ModelBasedConfig& config) : config_(config) {
  config_.Validate();
  const ModelBasedConfig& c = config_;
  const double w = 1.0 + c.margin_rel;
  const double t_lo = c.tau_min_ms / w, t_hi = c.tau_max_ms * w;
  const double ts_ms = c.ts_s * 1e3;
  cand_.reserve(static_cast<size_t>(c.n_tau));
  for (int i = 0; i < c.n_tau; ++i) {
    Candidate cd{};
    cd.tau_ms = c.n_tau == 1 ? std::sqrt(t_lo * t_hi) : t_lo * std::pow(t_hi / t_lo, i / (c.n_tau - 1.0));
    const double tb = std::clamp(cd.tau_ms, c.tau_min_ms, c.tau_max_ms);
    const double centre = c.slope_c_per_mw_s * tb * 1e-3 + c.intercept_c_per_mw;
    cd.lo_b = std::max(centre - c.band_c_per_mw, c.kappa_min_c_per_mw);
    cd.hi_b = std::min(centre + c.band_c_per_mw, c.kappa_max_c_per_mw);
    cd.lo = cd.lo_b * (1.0 - c.margin_rel);
    cd.hi = cd.hi_b * w;
    const double w_lo = c.margin_rel * cd.lo_b, w_hi = c.margin_rel * cd.hi_b;
    cd.p_lo = w_lo > 0.0 ? c.prior_weight / (w_lo * w_lo) : 0.0;
    cd.p_hi = w_hi > 0.0 ? c.prior_weight / (w_hi * w_hi) : 0.0;
    cd.a = std::exp(-ts_ms / cd.tau_ms);
    double mean = 0.0;
    for (int m = 1; m <= c.oa_per_step; ++m) mean += std::exp(-m * ts_ms / (c.oa_per_step * cd.tau_ms));
    cd.c = mean / c.oa_per_step;
    cand_.push_back(cd);
  }
  for (Candidate& cd : cand_) Coefficients(&cd);
  const size_t n = cand_.size();
  xt_.assign(n, 0.0);
  szz_.assign(n, 0.0);
  szy_.assign(n, 0.0);
  kappa_.assign(n, 0.0);
  cost_.assign(n, 0.0);
  weight_.assign(n, -1.0);
  z_.assign(n, 0.0);
  dx_.assign(n, 0.0);
  lambda_ = std::exp(-ts_ms / c.memory_ms);
  const double sigma_y = c.noise_c / std::sqrt(static_cast<double>(c.oa_per_step));
  inv_var_ = 1.0 / (sigma_y * sigma_y);
  s_max_ = (c.noise_max_c / c.noise_c) * (c.noise_max_c / c.noise_c);
  trim_gain_ = ts_ms / c.trim_time_ms;
  bias_decay_ = std::exp(-ts_ms / c.trim_time_ms);
  Begin(1.0);
}

void ModelBasedController::Coefficients(Candidate* cd) const noexcept {
  const double ts_us = config_.ts_s * 1e6;
  const double tau_us = cd->tau_ms * 1e3;
  auto e = [tau_us](double s_us) { return std::exp(-s_us / tau_us); };
  const double d = d_nom_us_, lo = d_lo_us_, hi = d_hi_us_;
  const double ed = e(ts_us - d);
  cd->bp = ed - cd->a;
  cd->bc = 1.0 - ed;
  const int n = config_.oa_per_step;
  double p = 0.0;
  for (int m = 1; m <= n; ++m) {
    const double t = m * ts_us / n;
    p += t <= d ? 1.0 - e(t) : e(t - d) - e(t);
  }
  cd->p = p / n;
  cd->q = 1.0 - cd->c - cd->p;
  cd->e_tr = e(ts_us + d);
  const double w = hi - lo;
  // (s, E) = (lo, Ts + lo), (lo, Ts + hi), (hi, Ts + lo), (hi, Ts + hi).
  cd->e_end = {e(ts_us + lo), e(ts_us + hi), e(ts_us + lo), e(ts_us + hi)};
  cd->e_run = {cd->a, e(ts_us + w), e(ts_us - w), cd->a};
  cd->ex_lo = e(ts_us - lo) - ed;
  cd->ex_hi = e(ts_us - hi) - ed;
}

void ModelBasedController::SetDeadTime(double nominal_us, double lo_us, double hi_us) noexcept {
  const double top = kMaxDeadTimeRel * config_.ts_s * 1e6;
  auto clamp = [top](double v) { return std::isfinite(v) ? std::clamp(v, 0.0, top) : 0.0; };
  const double nom = clamp(nominal_us);
  const double lo = std::min(clamp(lo_us), nom);
  const double hi = std::max(clamp(hi_us), nom);
  if (nom == d_nom_us_ && lo == d_lo_us_ && hi == d_hi_us_) return;
  d_nom_us_ = nom;
  d_lo_us_ = lo;
  d_hi_us_ = hi;
  corners_ = hi > lo ? 4 : 1;
  for (Candidate& cd : cand_) Coefficients(&cd);
}

double ModelBasedController::Cost(std::size_t i, double k) const noexcept {
  const Candidate& cd = cand_[i];
  double j = (syy_ - 2.0 * k * szy_[i] + k * k * szz_[i]) * inv_var_;
  if (k > cd.hi_b) j += cd.p_hi * (k - cd.hi_b) * (k - cd.hi_b);
  if (k < cd.lo_b) j += cd.p_lo * (cd.lo_b - k) * (cd.lo_b - k);
  return std::max(0.0, j);
}

double ModelBasedController::UpperPlausible(std::size_t i, double limit) const noexcept {
  const Candidate& cd = cand_[i];
  if (Cost(i, cd.hi) <= limit) return cd.hi;
  // Cost is convex and piecewise quadratic: a k^2 + b k + c on the piece that holds the upper root.
  const double zz = szz_[i] * inv_var_, zy = szy_[i] * inv_var_, yy = syy_ * inv_var_;
  double a = zz, b = -2.0 * zy, cc = yy;
  if (kappa_[i] >= cd.hi_b || Cost(i, cd.hi_b) <= limit) {
    a += cd.p_hi;
    b -= 2.0 * cd.p_hi * cd.hi_b;
    cc += cd.p_hi * cd.hi_b * cd.hi_b;
  } else if (!(kappa_[i] >= cd.lo_b || Cost(i, cd.lo_b) <= limit)) {
    a += cd.p_lo;
    b -= 2.0 * cd.p_lo * cd.lo_b;
    cc += cd.p_lo * cd.lo_b * cd.lo_b;
  }
  if (!(a > 1e-300)) return cd.hi;
  const double disc = b * b - 4.0 * a * (cc - limit);
  const double root = (-b + std::sqrt(std::max(0.0, disc))) / (2.0 * a);
  return std::clamp(root, kappa_[i], cd.hi);
}

void ModelBasedController::Begin(double rise_c) noexcept {
  rise_c_ = std::isfinite(rise_c) && rise_c > 0.0 ? rise_c : 0.0;
  margin_c_ = config_.overshoot_margin_rel * rise_c_ + config_.overshoot_margin_c;
  bias_c_ = config_.target_bias_rel * rise_c_ + config_.target_bias_c;
  std::fill(xt_.begin(), xt_.end(), 0.0);
  std::fill(szz_.begin(), szz_.end(), 0.0);
  std::fill(szy_.begin(), szy_.end(), 0.0);
  std::fill(weight_.begin(), weight_.end(), -1.0);
  std::fill(dx_.begin(), dx_.end(), 0.0);
  for (size_t i = 0; i < cand_.size(); ++i) {
    kappa_[i] = 0.5 * (cand_[i].lo + cand_[i].hi);
    cost_[i] = 0.0;
  }
  syy_ = 0.0;
  u_prev_ = 0.0;
  u_prev2_ = 0.0;
  offset_c_ = 0.0;
  n_eff_ = 0.0;
  holding_ = false;
  k_ = 0;
  verdict_ = ModelBasedVerdict::kExplained;
  last_ = ModelBasedOutput{};
}

ModelBasedOutput ModelBasedController::Step(double y, double previous_dead_time_us) noexcept {
  ModelBasedOutput out;
  if (verdict_ == ModelBasedVerdict::kExplained && !std::isfinite(y)) verdict_ = ModelBasedVerdict::kNonFinite;
  if (verdict_ != ModelBasedVerdict::kExplained || rise_c_ <= 0.0) {
    out.explained = verdict_ == ModelBasedVerdict::kExplained;
    last_ = out;
    return out;
  }
  const size_t n = cand_.size();
  n_eff_ = lambda_ * n_eff_ + 1.0;
  const double yd = y;  // kappa is fitted on the raw measurement: d takes only what it cannot explain
  syy_ = lambda_ * syy_ + yd * yd;

  // 1. Unit-gain prediction of this measurement per tau, the least-squares
  //    kappa and its cost; advance the unit-gain state to step k, with the
  //    previous command's reported switch instant when there is one.
  const double ts_us = config_.ts_s * 1e6;
  const bool reported = std::isfinite(previous_dead_time_us);
  const double s_us = reported ? std::clamp(previous_dead_time_us, 0.0, kMaxDeadTimeRel * ts_us) : d_nom_us_;
  const bool exact = reported && std::fabs(s_us - d_nom_us_) > 0.5;  // else the nominal coefficients are exact
  const double du = u_prev2_ - u_prev_;
  const int per = config_.oa_per_step;
  double j_min = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < n; ++i) {
    const Candidate& cd = cand_[i];
    double p = cd.p, q = cd.q, bp = cd.bp, bc = cd.bc;
    if (exact && du != 0.0) {
      const double tau_us = cd.tau_ms * 1e3;
      const double es = std::exp(-(ts_us - s_us) / tau_us);
      bp = es - cd.a;
      bc = 1.0 - es;
      p = 0.0;
      for (int m = 1; m <= per; ++m) {
        const double t = m * ts_us / per;
        const double em = std::exp(-t / tau_us);
        p += t <= s_us ? 1.0 - em : std::exp(-(t - s_us) / tau_us) - em;
      }
      p /= per;
      q = 1.0 - cd.c - p;
    }
    const double z = cd.c * xt_[i] + p * u_prev2_ + q * u_prev_;
    z_[i] = z;
    szz_[i] = lambda_ * szz_[i] + z * z;
    szy_[i] = lambda_ * szy_[i] + z * yd;
    xt_[i] = cd.a * xt_[i] + bp * u_prev2_ + bc * u_prev_;
    dx_[i] = cd.a * dx_[i] + (reported ? 0.0 : std::max({0.0, cd.ex_lo * du, cd.ex_hi * du}));
    double k = 0.5 * (cd.lo_b + cd.hi_b);
    if (szz_[i] > 1e-12) {
      // The minimiser of the fit plus the prior, in closed form on its piece.
      const double kls = szy_[i] / szz_[i], zz = szz_[i] * inv_var_;
      k = kls;
      if (kls > cd.hi_b) k = (zz * kls + cd.p_hi * cd.hi_b) / (zz + cd.p_hi);
      if (kls < cd.lo_b) k = (zz * kls + cd.p_lo * cd.lo_b) / (zz + cd.p_lo);
      k = std::clamp(k, cd.lo, cd.hi);
    }
    kappa_[i] = k;
    const double j = Cost(i, k);
    cost_[i] = j;
    j_min = std::min(j_min, j);
  }
  const double spread = std::sqrt(2.0 * n_eff_);
  const double s = std::clamp((j_min + 1.0) / n_eff_, 1.0, s_max_);
  out.cost_min = j_min;
  if (!(j_min <= s_max_ * (n_eff_ + 5.0 * spread))) {
    verdict_ = ModelBasedVerdict::kNoCandidate;
    out.explained = false;
    last_ = out;
    return out;
  }

  // 2. Plausible taus and their weights.
  const double width = config_.plausibility * s;
  double sw = 0.0, sa = 0.0, sb = 0.0, sy = 0.0, st = 0.0, sk = 0.0;
  int plausible = 0;
  for (size_t i = 0; i < n; ++i) {
    const double dj = cost_[i] - j_min;
    if (dj > width) {
      weight_[i] = -1.0;
      continue;
    }
    const double q = 1.0 - dj / width;
    const double w = q * q;
    weight_[i] = w;
    ++plausible;
    const Candidate& cd = cand_[i];
    const double k = kappa_[i];
    sw += w;
    sa += w * k * (cd.e_tr * xt_[i] + (cd.a - cd.e_tr) * u_prev_);
    sb += w * k * (1.0 - cd.a);
    sy += w * k * z_[i];
    st += w * cd.tau_ms;
    sk += w * k;
  }
  // sw >= 1: the best tau has weight 1.
  if (holding_) {
    offset_c_ += trim_gain_ * (y - sy / sw - offset_c_);
    bias_c_ *= bias_decay_;
  }
  if (std::fabs(offset_c_) > config_.offset_max_rel * rise_c_ + 1.0) {
    verdict_ = ModelBasedVerdict::kOffsetTooLarge;
    out.explained = false;
    last_ = out;
    return out;
  }

  // 3. The largest command no plausible candidate overshoots with: at each
  //    plausible tau the highest plausible kappa (the bound falls with kappa).
  const double top = rise_c_ + margin_c_ - offset_c_;
  double safe = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < n; ++i) {
    if (weight_[i] < 0.0) continue;
    const Candidate& cd = cand_[i];
    const double k_up = UpperPlausible(i, j_min + width);
    const double x = xt_[i] + dx_[i];
    const double room = top / k_up;
    for (int j = 0; j < corners_; ++j) {
      const double ee = cd.e_end[static_cast<std::size_t>(j)], er = cd.e_run[static_cast<std::size_t>(j)];
      safe = std::min(safe, (room - ee * x - (er - ee) * u_prev_) / (1.0 - er));
    }
  }
  const double track = (rise_c_ + bias_c_ - offset_c_ - sa / sw) / (sb / sw);
  double u = std::min(track, safe);
  if (!std::isfinite(u)) u = 0.0;
  u = std::clamp(u, 0.0, config_.power_max_mw);
  if (u < config_.power_max_mw) holding_ = true;

  out.u_mw = u;
  out.track_mw = track;
  out.safe_mw = safe;
  out.tau_ms = st / sw;
  out.kappa_c_per_mw = sk / sw;
  out.offset_c = offset_c_;
  out.plausible = plausible;
  out.holding = holding_;
  out.explained = true;
  u_prev2_ = u_prev_;
  u_prev_ = u;
  ++k_;
  last_ = out;
  return out;
}

}  // namespace retherm::control
