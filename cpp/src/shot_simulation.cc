#include "retherm/sim/shot_simulation.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>

#include "retherm/engine/probe_lock.h"
#include "retherm/plant/heated_site.h"
#include "retherm/plant/probe_fault.h"
#include "validation.h"

namespace retherm::sim {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

/// One random stream per kind of draw, so that changing one option (say the
/// loss) does not change the draws of another (the jitters).
std::mt19937_64 Stream(std::uint64_t seed, std::uint64_t which) {
  std::seed_seq seq{seed, which, std::uint64_t{0x5245544845524dULL}};
  return std::mt19937_64(seq);
}

/// A delay's jitter, us.
double Jitter(std::mt19937_64* rng, double scale_us, JitterKind kind) {
  if (!(scale_us > 0.0)) return 0.0;
  if (kind == JitterKind::kExponential) {
    return std::min(10.0 * scale_us, std::exponential_distribution<double>(1.0 / scale_us)(*rng));
  }
  return std::uniform_real_distribution<double>(0.0, scale_us)(*rng);
}

/// The simulation's laser bridge holds the interlocks in "fire" (the key
/// armed, the E-stop released, the foot switch pressed) when the config
/// requires them: a reading at every step, the first ones spanning the arming
/// delay before it (the key turned on in time).
class HeldInterlock {
 public:
  explicit HeldInterlock(const engine::EngineConfig& c)
      : required_(c.interlock.required), arming_us_(std::llround(c.interlock.arming_delay_ms * 1e3)) {}

  void At(engine::Engine* e, std::int64_t now_us) {
    if (!required_) return;
    if (now_us < last_us_ || seq_ == 0) {  // the first reading of a run: the key on since before the delay
      for (std::int64_t t = now_us - arming_us_ - kEveryUs; t < now_us; t += kEveryUs) Push(e, t);
    }
    Push(e, now_us);
  }

 private:
  static constexpr std::int64_t kEveryUs = 5000;  // the bridge's 200 Hz
  void Push(engine::Engine* e, std::int64_t t_us) {
    engine::InterlockReading r;
    r.utime_us = t_us;
    r.seq = seq_++;
    r.key_on = r.estop_released = r.foot_switch = true;
    (void)e->PushInterlock(r, t_us);
    last_us_ = t_us;
  }
  bool required_;
  std::int64_t arming_us_;
  std::int64_t seq_ = 0, last_us_ = 0;
};

struct Stall {
  double start_s, end_s;
  bool engine;  // else the samples' transport
};

/// The stalls of a Poisson process over [0, horizon_s].
std::vector<Stall> DrawStalls(const ShotSimulationOptions& o, double horizon_s) {
  std::vector<Stall> out;
  if (o.engine_stall_at_ms >= 0.0 && o.engine_stall_ms > 0.0) {  // the one the caller placed
    out.push_back({o.engine_stall_at_ms * 1e-3, (o.engine_stall_at_ms + o.engine_stall_ms) * 1e-3, true});
  }
  if (!(o.stall_rate_hz > 0.0)) return out;
  std::mt19937_64 rng = Stream(o.timing_seed, 4);
  std::exponential_distribution<double> gap(o.stall_rate_hz);
  std::uniform_real_distribution<double> len(o.stall_min_ms * 1e-3, o.stall_max_ms * 1e-3);
  std::bernoulli_distribution coin(0.5);
  for (double t = gap(rng); t < horizon_s; t += gap(rng)) {
    const double d = len(rng);
    const bool engine = o.stall_kind == StallKind::kEngine || (o.stall_kind == StallKind::kEither && coin(rng));
    out.push_back({t, t + d, engine});
    t += d;
  }
  return out;
}

/// The end of the stall (of the kinds asked for) that holds `t_s`, or `t_s`.
double AfterStalls(const std::vector<Stall>& stalls, double t_s, bool engine_only) {
  for (const Stall& st : stalls) {
    if ((!engine_only || st.engine) && t_s >= st.start_s && t_s < st.end_s) t_s = st.end_s;
  }
  return t_s;
}

/// The site's deviation from the first-order model, as the options give it
/// (the drift runs over the shot's duration).
plant::SiteDeviation Deviation(const ShotSimulationOptions& o, double duration_ms) {
  plant::SiteDeviation d;
  d.slow_mode_fraction = o.slow_mode_fraction;
  d.slow_mode_tau_factor = o.slow_mode_tau_factor;
  d.power_scale = o.power_scale;
  d.kappa_drift_rel = o.kappa_drift_rel;
  d.drift_over_s = duration_ms * 1e-3;
  return d;
}

void CheckOptions(const ShotSimulationOptions& o) {
  if (o.oa_per_step < 1 || o.oa_per_step > 16) {
    throw std::invalid_argument("oa_per_step = " + std::to_string(o.oa_per_step) + " is invalid: must be in [1, 16]");
  }
  Deviation(o, 1.0).Validate("options.");
  internal::RequireRange("options.probe_gain", o.probe_gain, 0.0, 10.0, true);
  internal::RequireRange("options.sample_latency_us", o.sample_latency_us, 0.0, 1e5);
  internal::RequireRange("options.sample_jitter_us", o.sample_jitter_us, 0.0, 1e5);
  internal::RequireRange("options.actuation_delay_us", o.actuation_delay_us, 0.0, 1e5);
  internal::RequireRange("options.actuation_jitter_us", o.actuation_jitter_us, 0.0, 1e5);
  internal::RequireRange("options.pulse_loss", o.pulse_loss, 0.0, 1.0, false, true);
  internal::RequireRange("options.stall_rate_hz", o.stall_rate_hz, 0.0, 1000.0);
  internal::RequireRange("options.stall_min_ms", o.stall_min_ms, 0.0, 1000.0);
  internal::RequireRange("options.stall_max_ms", o.stall_max_ms, o.stall_min_ms, 1000.0);
  internal::RequireRange("options.watchdog_ms", o.watchdog_ms, 0.0, 1e4);
  if (o.engine_stall_at_ms >= 0.0) internal::RequireRange("options.engine_stall_at_ms", o.engine_stall_at_ms, 0.0, 1e6);
  internal::RequireRange("options.engine_stall_ms", o.engine_stall_ms, 0.0, 1e4);
  internal::RequireRange("options.backstop_slack_us", o.backstop_slack_us, 0.0, 1e5);
  internal::RequireRange("options.reported_dead_time_error_us", o.reported_dead_time_error_us, -1e5, 1e5);
  // The probe fault: retherm-plant's ranges of --inject-at-ms, --inject-count, --inject-resume-ms.
  const plant::ProbeFaultPlan& f = o.probe_fault;
  if (std::string(plant::ToString(f.kind)) == "unknown") {
    internal::Invalid("options.probe_fault.kind", static_cast<double>(f.kind),
                      std::string("one of none, ") + plant::ProbeFaultKindNames());
  }
  internal::RequireRange("options.probe_fault.at_ms", f.at_ms, 0.0, 1e6);
  internal::RequireRange("options.probe_fault.count", f.count, 1.0, 1e6);
  internal::RequireRange("options.probe_fault.resume_ms", f.resume_ms, 0.0, 1e6);
}

/// A sample on its way to the engine.
struct InFlight {
  double arrive_s;
  engine::ReceivedSample sample;
};

/// A command on its way to the laser.
struct Command {
  double apply_s;
  double power_mw;
  double lease_s;    // its lease (StepOutput::valid_for_us); 0: none
  bool controlling;  // sent in state CONTROLLING (arms the probe fault)
};

}  // namespace

double FirstCrossingMs(const std::vector<double>& t_ms, const std::vector<double>& y, double level) {
  if (t_ms.size() != y.size()) {
    throw std::invalid_argument("t_ms and y must have equal length: " + std::to_string(t_ms.size()) + ", " +
                                std::to_string(y.size()));
  }
  for (size_t k = 0; k < y.size(); ++k) {
    if (!(y[k] >= level)) continue;
    if (k == 0 || !std::isfinite(y[k - 1])) return t_ms[k];
    return t_ms[k - 1] + (level - y[k - 1]) / (y[k] - y[k - 1]) * (t_ms[k] - t_ms[k - 1]);
  }
  return std::numeric_limits<double>::infinity();
}

ShotSimulationResult SimulateShot(const engine::EngineConfig& config, const plant::ThermalSiteParams& site,
                                  const plant::OaProbeParams& probe, const engine::ShotRequest& request,
                                  const ShotSimulationOptions& options) {
  engine::Engine eng(config);
  const ShotSimulationOptions& o = options;
  CheckOptions(o);
  const std::string why = engine::ValidateShotRequest(request, eng.config());
  if (!why.empty()) throw std::invalid_argument(why);
  plant::OaProbe oa(probe);
  if (o.calibration_noise_free) oa.SetNoiseC(0.0);

  const engine::EngineConfig& c = eng.config();
  const double ts_s = c.ts_s;
  const std::int64_t ts_ns = std::llround(ts_s * 1e9);
  const int per = o.oa_per_step;
  const double h_s = ts_s / per;
  const int idle_steps = static_cast<int>(std::lround(o.idle_ms_before * 1e-3 / ts_s));
  const int extra_steps = static_cast<int>(std::lround(o.extra_ms_after * 1e-3 / ts_s));
  const engine::ShotRequest resolved = engine::ResolveShotRequest(request, c);
  const int max_steps = idle_steps + static_cast<int>(std::ceil(resolved.max_irradiation_ms * 1e-3 / ts_s)) +
                        c.calibration.samples + 64 + extra_steps;
  const double t0_c = site.start_temperature_c;
  const double horizon_s = (max_steps + 20) * ts_s;
  const std::vector<Stall> stalls = DrawStalls(o, horizon_s);

  std::mt19937_64 rng_sample = Stream(o.timing_seed, 1), rng_command = Stream(o.timing_seed, 2),
                  rng_loss = Stream(o.timing_seed, 3), rng_prime = Stream(o.timing_seed, 5);
  std::bernoulli_distribution lost(o.pulse_loss);
  plant::HeatedSite plant(site, o.watchdog_ms, Deviation(o, resolved.duration_ms));
  bool drifting = false;  // the laser applies CONTROLLING commands: the gain's drift runs
  engine::ProbeLock lock(per, ts_ns, std::llround(o.backstop_slack_us * 1e3), 0, true);
  std::vector<engine::ReceivedSample> taken(engine::ProbeLock::kCapacity);
  std::deque<InFlight> in_flight;
  std::deque<Command> commands;  // sent, not yet applied
  struct Report {
    double arrive_s, dead_time_us;
    std::int64_t step_index;
  };
  std::deque<Report> reports;        // of the laser's power monitor, on their way
  std::vector<double> pulse_true_c;  // true temperature at each pulse, by seq
  plant::ProbeFaultInjector fault(o.probe_fault);
  double fault_armed_s = kNaN, fault_first_s = kNaN;
  auto us = [](double t_s) { return static_cast<std::int64_t>(std::llround(t_s * 1e6)); };

  // An engine that has been running against this bridge: a full window of reports.
  if (o.report_dead_time) {
    for (int i = 0; i < engine::DeadTimeEstimator::kWindow; ++i) {
      const double d = o.sample_latency_us + Jitter(&rng_prime, o.sample_jitter_us, o.jitter_kind) +
                       o.actuation_delay_us + Jitter(&rng_prime, o.actuation_jitter_us, o.jitter_kind);
      eng.ObserveDeadTime(d + o.reported_dead_time_error_us, 0);
    }
  }

  ShotSimulationResult res;
  res.stalls = static_cast<int>(stalls.size());
  res.t_ms.reserve(static_cast<size_t>(max_steps));
  std::int64_t next_pulse = 0;  // seq of the next pulse to fire (fires at (seq + 1) h)
  double last_arrival_s = -1.0, last_apply_s = 0.0, shot_started_s = 0.0, checked_timeout_s = -1.0;
  int steps = 0, loop_start_step = -1, ended_step = -1;
  bool shot_requested = false;

  auto send = [&](double power_mw, engine::EngineState state, double at_s, double lease_us = 0.0) {
    double apply = at_s + (o.actuation_delay_us + Jitter(&rng_command, o.actuation_jitter_us, o.jitter_kind)) * 1e-6;
    apply = std::max(apply, last_apply_s);  // in the order sent
    last_apply_s = apply;
    const double lease_s =
        o.ignore_lease ? 0.0 : (lease_us > 0.0 ? lease_us : c.limits.command_lease_max_ms * 1e3) * 1e-6;
    commands.push_back({apply, power_mw, lease_s, state == engine::EngineState::kControlling});
    return apply;
  };
  // The laser applies the oldest command on its way (at its instant, or later when drained at the end).
  auto apply_command = [&](double at_s) {
    const Command& cmd = commands.front();
    plant.Apply(cmd.power_mw, at_s, cmd.lease_s);
    if (cmd.controlling && !drifting) plant.StartDrift(at_s);  // as retherm-plant: the first heating command
    drifting = cmd.controlling;
    if (!fault.armed()) {
      fault.OnCommand(cmd.controlling, us(at_s));
      if (fault.armed()) fault_armed_s = at_s;
    }
    commands.pop_front();
  };
  HeldInterlock interlock(c);
  auto start_shot = [&](double at_s) {
    shot_requested = true;
    interlock.At(&eng, us(at_s));
    if (!eng.StartShot(resolved, us(at_s))) {
      if (eng.start_refusal()[0] == '\0') throw std::logic_error("engine refused a validated shot request");
      res.refused = eng.start_refusal();
      return false;
    }
    shot_started_s = at_s;
    return true;
  };
  if (idle_steps == 0 && !start_shot(0.0)) {
    res.true_peak_c = kNaN;
    res.record = eng.record();
    return res;
  }

  while (steps < max_steps) {
    // The engine's next wake-up: its backstop deadline or its OA timeout,
    // held until the end of an engine stall; earlier if a sample makes a
    // step due on arrival.
    const bool active =
        eng.state() == engine::EngineState::kCalibrating || eng.state() == engine::EngineState::kControlling;
    double wake_s = lock.deadline_ns() * 1e-9;
    // (2 us after the limit: the engine judges on whole microseconds.)
    const double timeout_s = std::max(last_arrival_s, shot_started_s) + c.supervisor.oa_timeout_ms * 1e-3 + 2e-6;
    const bool watch = active && timeout_s > checked_timeout_s;
    if (watch) wake_s = std::min(wake_s, timeout_s);
    wake_s = AfterStalls(stalls, wake_s, true);
    const double fire_s = (next_pulse + 1) * h_s;
    const double arrive_s = in_flight.empty() ? std::numeric_limits<double>::infinity() : in_flight.front().arrive_s;
    const double apply_s = commands.empty() ? std::numeric_limits<double>::infinity() : commands.front().apply_s;

    if (apply_s <= fire_s && apply_s <= arrive_s && apply_s <= wake_s) {  // the laser applies a command
      apply_command(apply_s);
      continue;
    }
    if (fire_s <= arrive_s && fire_s <= wake_s) {  // the probe fires
      plant.AdvanceTo(fire_s);
      double seen_c = plant.temperature_c();
      pulse_true_c.push_back(seen_c);
      if (o.probe_gain != 1.0 && loop_start_step >= 0) seen_c = t0_c + o.probe_gain * (seen_c - t0_c);
      const plant::OaReading r = oa.Fire(seen_c);
      const std::int64_t seq = next_pulse++;
      InFlight f;
      f.sample.sample.seq = seq;
      f.sample.sample.amplitude = r.amplitude;
      f.sample.sample.pulse_energy_uj = r.pulse_energy_uj;
      f.sample.probe_us = us(fire_s);
      // The probe fault acts on every pulse fired, as the plant's does on every pulse it takes.
      const plant::ProbeFaultAction act = fault.Apply(f.sample.probe_us, &f.sample.sample);
      if (act.injected) {
        ++res.probe_fault_samples;
        if (std::isnan(fault_first_s)) fault_first_s = fire_s;
      }
      const bool dropped = seq == o.drop_pulse || (o.stop_pulses_at >= 0 && seq >= o.stop_pulses_at);
      const bool gone = o.pulse_loss > 0.0 && lost(rng_loss);
      double at = fire_s + (o.sample_latency_us + Jitter(&rng_sample, o.sample_jitter_us, o.jitter_kind)) * 1e-6;
      if (dropped || gone) {
        ++res.lost_pulses;
        continue;
      }
      if (!act.send) continue;  // withheld by the fault (silence, gap)
      at = AfterStalls(stalls, at, false);
      if (!in_flight.empty()) at = std::max(at, in_flight.back().arrive_s);  // in the order fired
      f.arrive_s = at;
      in_flight.push_back(f);
      if (act.send_twice) in_flight.push_back(f);  // the same sample again, right behind it
      continue;
    }
    double now_s = wake_s;
    if (arrive_s <= wake_s) {  // a sample reaches the engine
      InFlight f = in_flight.front();
      in_flight.pop_front();
      f.sample.sample.receipt_us = us(f.arrive_s);
      f.sample.receipt_ns = std::llround(f.arrive_s * 1e9);
      // Judged on arrival, as the engine app does: an invalid sample or a counter that went back turns the
      // laser off at once (the next step reports the shot's end).
      if (eng.CheckSampleNow(f.sample.sample)) (void)send(0.0, eng.state(), f.arrive_s);
      lock.Add(f.sample);
      last_arrival_s = std::max(last_arrival_s, f.arrive_s);
      now_s = f.arrive_s;
    }
    const std::int64_t now_ns = std::llround(now_s * 1e9);
    const engine::StepTrigger trigger = lock.Due(now_ns);
    if (trigger == engine::StepTrigger::kNone) {
      if (watch && now_s >= timeout_s) {
        checked_timeout_s = timeout_s;
        if (eng.CheckOaTimeout(us(now_s), us(last_arrival_s))) {
          (void)send(0.0, eng.state(), now_s);  // the laser off now; the next step reports the shot's end
        }
      }
      continue;
    }

    // One control step at now_s.
    const int n = lock.Take(trigger, now_ns, taken.data());
    for (int i = 0; i < n; ++i) eng.PushOaSample(taken[static_cast<size_t>(i)].sample);
    while (!reports.empty() && reports.front().arrive_s <= now_s) {
      eng.ObserveDeadTime(reports.front().dead_time_us, us(now_s), reports.front().step_index);
      reports.pop_front();
    }
    const engine::EngineState before = eng.state();
    interlock.At(&eng, us(now_s));
    const engine::StepOutput out = eng.Step(us(now_s));
    const double applied_s = send(out.power_mw, out.state, now_s, out.valid_for_us);
    // The step's instant: the probe's stamp of its newest sample (its group's last pulse).
    const bool on_sample = lock.has_trigger_sample();
    std::int64_t newest = -1;
    for (int i = 0; i < n; ++i) newest = std::max(newest, taken[static_cast<size_t>(i)].sample.seq);
    const double d_us = on_sample ? (applied_s - lock.trigger_sample().probe_us * 1e-6) * 1e6 : kNaN;
    if (on_sample && o.report_dead_time) {
      // The bridge reports at its next pulse after applying; the report travels as a sample does.
      const double next_pulse_s = (std::floor(applied_s / h_s) + 1.0) * h_s;
      reports.push_back(
          {next_pulse_s + o.sample_latency_us * 1e-6, d_us + o.reported_dead_time_error_us, out.step_index});
    }
    if (before == engine::EngineState::kCalibrating && out.state == engine::EngineState::kControlling) {
      loop_start_step = steps;
      (void)plant.TakePeakC();  // the true peak of the loop, from its start
      if (o.calibration_noise_free) oa.SetNoiseC(probe.noise_c);
    }
    const double true_c = newest >= 0 && newest < static_cast<std::int64_t>(pulse_true_c.size())
                              ? pulse_true_c[static_cast<size_t>(newest)]
                              : (plant.AdvanceTo(now_s), plant.temperature_c());
    res.true_temperature_c.push_back(true_c);
    res.measured_temperature_c.push_back(out.temperature_c);
    res.power_mw.push_back(out.power_mw);
    res.state.push_back(static_cast<int>(out.state));
    res.dead_time_us.push_back(d_us);
    res.step_ms.push_back(now_s * 1e3);
    res.t_ms.push_back(steps * ts_s * 1e3);
    if (out.shot_ended && ended_step < 0) ended_step = steps;
    ++steps;
    if (!shot_requested && steps == idle_steps && !start_shot(now_s)) break;
    if (ended_step >= 0 && steps > ended_step + extra_steps) break;
  }
  // The commands still on their way (the last one switches the laser off).
  while (!commands.empty()) apply_command(commands.front().apply_s);
  const int origin = loop_start_step >= 0 ? loop_start_step : (ended_step >= 0 ? ended_step : 0);
  const double origin_ms = origin * ts_s * 1e3, origin_step_ms = origin < steps ? res.step_ms[origin] : 0.0;
  for (double& t : res.t_ms) t -= origin_ms;
  for (double& t : res.step_ms) t -= origin_step_ms;
  res.probe_fault_armed_ms = fault_armed_s * 1e3 - origin_step_ms;
  res.probe_fault_first_ms = fault_first_s * 1e3 - origin_step_ms;
  res.true_peak_c = loop_start_step >= 0 ? plant.peak_c() : kNaN;
  res.watchdog_trips = static_cast<int>(plant.watchdog_trips());
  res.lease_expiries = static_cast<int>(plant.lease_expiries());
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
  std::vector<double> loop_t_ms, loop_true_c;  // the loop's trace, as retherm.campaign.figures takes it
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
    const double level_c = start_c + kT99Fraction * rise;
    double peak = -inf, sum_after = 0.0, peak_power = 0.0, above = 0.0;
    int n_after = 0;
    bool reached = false;
    loop_t_ms.clear();
    loop_true_c.clear();
    truth.Begin(aim_c[i], c.ts_s);
    for (size_t k = 0; k < r.t_ms.size(); ++k) {
      if (r.state[k] != static_cast<int>(engine::EngineState::kControlling)) continue;
      const double t = r.true_temperature_c[k];
      truth.Add(t, r.power_mw[k]);
      peak = std::max(peak, t - start_c);
      if (r.t_ms[k] >= 0.0 && std::isfinite(t)) {
        loop_t_ms.push_back(r.t_ms[k]);
        loop_true_c.push_back(t);
      }
      reached = reached || t >= level_c;
      if (reached) {
        sum_after += t;
        ++n_after;
      }
      peak_power = std::max(peak_power, r.power_mw[k]);
      if (r.power_mw[k] > c.limits.power_max_mw) above += 1.0;
    }
    const engine::ShotMetrics tm = truth.Finish();
    const engine::ShotRecord& rec = r.record;
    if (!r.refused.empty()) {
      rows[i].fill(nan);
      rows[i][kBatchRefused] = 1.0;
      continue;
    }
    if (std::isfinite(r.true_peak_c)) peak = std::max(peak, r.true_peak_c - start_c);  // between the instants too
    double dead_sum = 0.0;
    int dead_n = 0;
    for (size_t k = 0; k < r.dead_time_us.size(); ++k) {
      if (r.state[k] == static_cast<int>(engine::EngineState::kControlling) && std::isfinite(r.dead_time_us[k])) {
        dead_sum += r.dead_time_us[k];
        ++dead_n;
      }
    }
    rows[i] = {FirstCrossingMs(loop_t_ms, loop_true_c, level_c),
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
               rec.estimated_kappa_c_per_mw,
               dead_n > 0 ? dead_sum / dead_n : nan,
               rec.planned_dead_time_hi_us,
               0.0};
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
  for (int i = 0; i < engine::DeadTimeEstimator::kWindow; ++i) eng.ObserveDeadTime(0.0, 0);
  const double ts_s = c.ts_s;
  const std::int64_t ts_us = std::llround(ts_s * 1e6);
  const int per = c.calibration.average_window;  // OA pulses per period: one step averages one period's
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
    HeldInterlock interlock(c);
    interlock.At(&eng, 0);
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
      interlock.At(&eng, n * ts_us);
      const engine::StepOutput out = eng.Step(n * ts_us);
      eng.ObserveDeadTime(0.0, n * ts_us);  // lock-step: the laser applies each command at once, and says so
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
