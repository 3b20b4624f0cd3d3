#include "retherm/sim/shot_simulation.h"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace retherm::sim {

ShotSimulationResult SimulateShot(const engine::EngineConfig& config, const plant::ThermalSiteParams& site,
                                  const plant::OaProbeParams& probe, const engine::ShotRequest& request,
                                  const ShotSimulationOptions& options) {
  engine::Engine eng(config);
  plant::ThermalSite thermal(site);
  plant::OaProbe oa(probe);
  if (options.oa_per_step < 1 || options.oa_per_step > 16) {
    throw std::invalid_argument("oa_per_step = " + std::to_string(options.oa_per_step) +
                                " is invalid: must be in [1, 16]");
  }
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

  ShotSimulationResult res;
  res.t_ms.reserve(max_steps);
  double power_mw = 0.0;  // held command
  std::int64_t pulse = 0, seq = 0;
  int ended_at = -1;
  int loop_start = -1;
  std::vector<int> steps_index;
  for (int n = 1; n <= max_steps; ++n) {
    if (n == idle_steps + 1 && !eng.StartShot(resolved, (n - 1) * ts_us)) {
      throw std::logic_error("engine refused a validated shot request");
    }
    for (int m = 1; m <= options.oa_per_step; ++m) {
      thermal.Advance(power_mw, h_s);
      const plant::OaReading r = oa.Fire(thermal.temperature_c());
      const bool deliver = pulse != options.drop_pulse &&
                           (options.stop_pulses_at < 0 || pulse < options.stop_pulses_at);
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
    }
    power_mw = out.power_mw;
    res.true_temperature_c.push_back(thermal.temperature_c());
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

std::vector<std::array<double, kNumShotMetricsColumns>> SimulateShotMetrics(const engine::EngineConfig& config,
                                                      const std::vector<double>& tau_ms,
                                                      const std::vector<double>& kappa_c_per_mw,
                                                      const std::vector<double>& aim_c, double duration_ms) {
  if (tau_ms.size() != kappa_c_per_mw.size() || tau_ms.size() != aim_c.size()) {
    throw std::invalid_argument("tau_ms, kappa_c_per_mw and aim_c must have equal length: |tau| = " +
                                std::to_string(tau_ms.size()) + ", |kappa| = " +
                                std::to_string(kappa_c_per_mw.size()) + ", |aim| = " + std::to_string(aim_c.size()));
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
    rows[i] = {r.metrics.t_rise_ms, r.metrics.overshoot_pct, r.metrics.t_ratio_pct, r.metrics.peak_power_mw,
               static_cast<double>(r.fault), t.t_rise_ms, t.overshoot_pct, t.t_ratio_pct, t95_ms};
  }
  return rows;
}

}  // namespace retherm::sim
