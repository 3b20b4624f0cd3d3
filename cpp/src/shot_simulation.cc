#include "retherm/sim/shot_simulation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "validation.h"

namespace retherm::sim {

ShotSimulationResult SimulateShot(const engine::EngineConfig& config, const plant::ThermalSiteParams& site,
                                  const plant::OaProbeParams& probe, const engine::ShotRequest& request,
                                  const ShotSimulationOptions& options) {
  engine::Engine eng(config);
  if (options.oa_per_step < 1 || options.oa_per_step > 16) {
    throw std::invalid_argument("oa_per_step = " + std::to_string(options.oa_per_step) +
                                " is invalid: must be in [1, 16]");
  }
  internal::RequireRange("options.slow_mode_fraction", options.slow_mode_fraction, 0.0, 1.0, false, true);
  internal::RequireRange("options.slow_mode_tau_factor", options.slow_mode_tau_factor, 1.0, 1000.0);
  internal::RequireRange("options.power_scale", options.power_scale, 0.0, 10.0, true);
  internal::RequireRange("options.kappa_drift_rel", options.kappa_drift_rel, -0.9, 10.0);
  internal::RequireRange("options.probe_gain", options.probe_gain, 0.0, 10.0, true);
  // The fast mode carries (1 - f) of the gain, the slow one f (none if f = 0).
  const double f = options.slow_mode_fraction;
  plant::ThermalSiteParams fast = site;
  if (f > 0.0) fast.kappa_c_per_mw = site.kappa_c_per_mw * (1.0 - f);
  plant::ThermalSite thermal(fast);
  plant::ThermalSiteParams slow_p = site;
  slow_p.kappa_c_per_mw = site.kappa_c_per_mw * (f > 0.0 ? f : 1.0);
  slow_p.tau_ms = f > 0.0 ? site.tau_ms * options.slow_mode_tau_factor : site.tau_ms;
  slow_p.start_temperature_c = 0.0;
  plant::ThermalSite slow(slow_p);
  auto true_c = [&]() { return f > 0.0 ? thermal.temperature_c() + slow.rise_c() : thermal.temperature_c(); };
  plant::OaProbe oa(probe);
  if (options.calibration_noise_free) oa.SetNoiseC(0.0);
  const std::string why = engine::ValidateShotRequest(request, eng.config());
  if (!why.empty()) throw std::invalid_argument(why);

  const double ts_s = eng.config().ts_s;
  const std::int64_t ts_us = std::llround(ts_s * 1e6);
  const double h_s = ts_s / options.oa_per_step;
  const int idle_steps = static_cast<int>(std::lround(options.idle_ms_before * 1e-3 / ts_s));
  const int extra_steps = static_cast<int>(std::lround(options.extra_ms_after * 1e-3 / ts_s));
  const engine::ShotRequest resolved = engine::ResolveShotRequest(request, eng.config());
  const int max_steps = idle_steps + static_cast<int>(std::ceil(resolved.max_irradiation_ms * 1e-3 / ts_s)) +
                        config.calibration.samples + 64 + extra_steps;
  const double t0_c = site.start_temperature_c;

  ShotSimulationResult res;
  res.t_ms.reserve(max_steps);
  double power_mw = 0.0;  // held command
  std::int64_t pulse = 0, seq = 0;
  int ended_at = -1;
  int loop_start = -1;
  for (int n = 1; n <= max_steps; ++n) {
    if (n == idle_steps + 1 && !eng.StartShot(resolved, (n - 1) * ts_us)) {
      throw std::logic_error("engine refused a validated shot request");
    }
    // The power the site receives in this period (the same as commanded by default).
    double delivered_mw = power_mw;
    if (options.power_scale != 1.0) delivered_mw *= options.power_scale;
    if (options.kappa_drift_rel != 0.0 && loop_start >= 0) {
      const double t_ms = (n - 1 - loop_start) * ts_s * 1e3;  // period start, from loop start
      delivered_mw *= 1.0 + options.kappa_drift_rel * std::min(t_ms / resolved.duration_ms, 1.0);
    }
    for (int m = 1; m <= options.oa_per_step; ++m) {
      thermal.Advance(delivered_mw, h_s);
      if (f > 0.0) slow.Advance(delivered_mw, h_s);
      double seen_c = true_c();
      if (options.probe_gain != 1.0 && loop_start >= 0) seen_c = t0_c + options.probe_gain * (seen_c - t0_c);
      const plant::OaReading r = oa.Fire(seen_c);
      const bool deliver =
          pulse != options.drop_pulse && (options.stop_pulses_at < 0 || pulse < options.stop_pulses_at);
      if (deliver) {
        oa::OaSample s;
        s.seq = seq;
        s.amplitude = r.amplitude;
        s.pulse_energy_uj = r.pulse_energy_uj;
        s.receipt_us = (n - 1) * ts_us + std::llround(m * h_s * 1e6);
        eng.PushOaSample(s);
      }
      ++seq;
      ++pulse;
    }
    const engine::EngineState before = eng.state();
    const engine::StepOutput out = eng.Step(n * ts_us);
    if (before == engine::EngineState::kCalibrating && out.state == engine::EngineState::kControlling) {
      loop_start = n;
      if (options.calibration_noise_free) oa.SetNoiseC(probe.noise_c);
    }
    power_mw = out.power_mw;
    res.true_temperature_c.push_back(true_c());
    res.measured_temperature_c.push_back(out.temperature_c);
    res.power_mw.push_back(out.power_mw);
    res.state.push_back(static_cast<int>(out.state));
    res.t_ms.push_back(n * ts_s * 1e3);
    if (out.shot_ended && ended_at < 0) ended_at = n;
    if (ended_at >= 0 && n >= ended_at + extra_steps) break;
  }
  const double offset_ms = (loop_start >= 0 ? loop_start : (ended_at >= 0 ? ended_at : 0)) * ts_s * 1e3;
  for (double& t : res.t_ms) t -= offset_ms;
  res.record = eng.record();
  return res;
}

std::vector<std::array<double, kNumShotBatchColumns>> SimulateShotBatch(
    const engine::EngineConfig& config, const std::vector<double>& tau_ms, const std::vector<double>& kappa_c_per_mw,
    const std::vector<double>& aim_c, const std::vector<std::uint64_t>& seed, double noise_c, double duration_ms,
    const ShotSimulationOptions& options) {
  const size_t n = tau_ms.size();
  if (kappa_c_per_mw.size() != n || aim_c.size() != n || seed.size() != n) {
    throw std::invalid_argument("tau_ms, kappa_c_per_mw, aim_c and seed must have equal length: " + std::to_string(n) +
                                ", " + std::to_string(kappa_c_per_mw.size()) + ", " + std::to_string(aim_c.size()) +
                                ", " + std::to_string(seed.size()));
  }
  engine::EngineConfig c = config;
  c.Validate();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const double start_c = c.calibration.start_temperature_c;
  std::vector<std::array<double, kNumShotBatchColumns>> rows(n);
  engine::ShotMetricsAccumulator truth;
  for (size_t i = 0; i < n; ++i) {
    plant::ThermalSiteParams sp;
    sp.tau_ms = tau_ms[i];
    sp.kappa_c_per_mw = kappa_c_per_mw[i];
    sp.start_temperature_c = start_c;
    plant::OaProbeParams pp;
    pp.grueneisen = c.calibration.grueneisen;
    pp.noise_c = noise_c;
    pp.seed = seed[i];
    engine::ShotRequest req;
    req.shot_id = static_cast<std::int64_t>(i) + 1;
    req.aim_c = aim_c[i];
    req.duration_ms = duration_ms;
    req.start_temperature_c = start_c;
    const ShotSimulationResult r = SimulateShot(c, sp, pp, req, options);
    const double rise = aim_c[i] - start_c;
    double t99 = inf, peak = -inf, sum_after = 0.0, peak_power = 0.0, above = 0.0;
    int n_after = 0;
    truth.Begin(aim_c[i], c.ts_s);
    for (size_t k = 0; k < r.t_ms.size(); ++k) {
      if (r.state[k] != static_cast<int>(engine::EngineState::kControlling)) continue;
      const double t = r.true_temperature_c[k];
      truth.Add(t, r.power_mw[k]);
      peak = std::max(peak, t - start_c);
      if (!std::isfinite(t99) && t - start_c >= 0.99 * rise) t99 = r.t_ms[k];
      if (std::isfinite(t99)) {
        sum_after += t;
        ++n_after;
      }
      peak_power = std::max(peak_power, r.power_mw[k]);
      if (r.power_mw[k] > c.limits.power_max_mw) above += 1.0;
    }
    const engine::ShotMetrics tm = truth.Finish();
    const engine::ShotRecord& rec = r.record;
    rows[i] = {t99,
               peak - rise,
               n_after > 0 ? sum_after / n_after / aim_c[i] * 100.0 : nan,
               tm.overshoot_pct,
               tm.t_ratio_pct,
               rec.metrics.t_rise_ms,
               rec.metrics.overshoot_pct,
               rec.metrics.t_ratio_pct,
               peak_power,
               above,
               static_cast<double>(rec.fault),
               static_cast<double>(rec.controller_used),
               rec.fallback_ms,
               rec.estimated_tau_ms,
               rec.estimated_kappa_c_per_mw};
  }
  return rows;
}

std::vector<std::array<double, kNumShotMetricsColumns>> SimulateShotMetrics(const engine::EngineConfig& config,
                                                                            const std::vector<double>& tau_ms,
                                                                            const std::vector<double>& kappa_c_per_mw,
                                                                            const std::vector<double>& aim_c,
                                                                            double duration_ms) {
  if (tau_ms.size() != kappa_c_per_mw.size() || tau_ms.size() != aim_c.size()) {
    throw std::invalid_argument(
        "tau_ms, kappa_c_per_mw and aim_c must have equal length: |tau| = " + std::to_string(tau_ms.size()) +
        ", |kappa| = " + std::to_string(kappa_c_per_mw.size()) + ", |aim| = " + std::to_string(aim_c.size()));
  }
  engine::EngineConfig c = config;
  c.Validate();
  engine::Engine eng(c);
  const double ts_s = c.ts_s;
  const std::int64_t ts_us = std::llround(ts_s * 1e6);
  const int per = 3;
  const double h_s = ts_s / per;
  std::vector<std::array<double, kNumShotMetricsColumns>> rows(tau_ms.size());
  engine::ShotMetricsAccumulator truth;
  for (size_t i = 0; i < tau_ms.size(); ++i) {
    plant::ThermalSiteParams sp;
    sp.tau_ms = tau_ms[i];
    sp.kappa_c_per_mw = kappa_c_per_mw[i];
    sp.start_temperature_c = c.calibration.start_temperature_c;
    plant::ThermalSite thermal(sp);
    plant::OaProbeParams pp;
    pp.grueneisen = c.calibration.grueneisen;
    const double gamma_unit = 1.0;
    engine::ShotRequest req;
    req.shot_id = static_cast<std::int64_t>(i) + 1;
    req.aim_c = aim_c[i];
    req.duration_ms = duration_ms;
    const std::string why = engine::ValidateShotRequest(req, c);
    if (!why.empty()) throw std::invalid_argument("shot " + std::to_string(i) + ": " + why);
    (void)eng.Reset();
    if (!eng.StartShot(req, 0)) throw std::logic_error("engine refused a validated shot request");
    double power = 0.0;
    std::int64_t seq = 0;
    truth.Begin(req.aim_c, ts_s);
    const double level_c = c.calibration.start_temperature_c + 0.95 * (req.aim_c - c.calibration.start_temperature_c);
    double t95_ms = std::numeric_limits<double>::infinity();
    int k = 0;
    for (int n = 1;; ++n) {
      for (int m = 1; m <= per; ++m) {
        thermal.Advance(power, h_s);
        oa::OaSample s;
        s.seq = seq++;
        s.pulse_energy_uj = gamma_unit;
        s.amplitude = pp.grueneisen.Gamma(thermal.temperature_c());  // noise-free probe, unit scale
        s.receipt_us = (n - 1) * ts_us + std::llround(m * h_s * 1e6);
        eng.PushOaSample(s);
      }
      const engine::StepOutput out = eng.Step(n * ts_us);
      if (out.state == engine::EngineState::kControlling) {
        truth.Add(thermal.temperature_c(), out.power_mw);
        if (!std::isfinite(t95_ms) && thermal.temperature_c() >= level_c) t95_ms = k * ts_s * 1e3;
        ++k;
      }
      power = out.power_mw;
      if (out.shot_ended) break;
    }
    const engine::ShotRecord& r = eng.record();
    const engine::ShotMetrics t = truth.Finish();
    rows[i] = {r.metrics.t_rise_ms,
               r.metrics.overshoot_pct,
               r.metrics.t_ratio_pct,
               r.metrics.peak_power_mw,
               static_cast<double>(r.fault),
               t.t_rise_ms,
               t.overshoot_pct,
               t.t_ratio_pct,
               t95_ms};
  }
  return rows;
}

}  // namespace retherm::sim
