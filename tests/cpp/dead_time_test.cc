// Tests of the loop's dead time: the running estimate (engine/dead_time.h),
// the engine's policy when it is too large or not measured, and the
// simulation's timing (sim/shot_simulation.h) against a trajectory computed
// by hand.

#include "retherm/engine/dead_time.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>

#include "retherm/engine/engine.h"
#include "retherm/io/config_toml.h"
#include "retherm/sim/shot_simulation.h"

namespace retherm {
namespace {

using ::testing::HasSubstr;

TEST(DeadTimeEstimatorTest, FiguresOfTheWindow) {
  engine::DeadTimeEstimator e;
  EXPECT_EQ(e.Estimate().observations, 0);
  for (int i = 0; i < 100; ++i) e.Add(100.0 + i, 1000 + i);  // 100 .. 199 us
  const engine::DeadTimeEstimate s = e.Estimate();
  EXPECT_EQ(s.observations, 100);
  EXPECT_EQ(s.total, 100);
  EXPECT_DOUBLE_EQ(s.mean_us, 149.5);
  EXPECT_DOUBLE_EQ(s.min_us, 100.0);
  EXPECT_DOUBLE_EQ(s.max_us, 199.0);
  EXPECT_EQ(s.last_us, 1099);
  // Quantiles are upper edges of 5 us bins, capped by the largest observation.
  EXPECT_NEAR(s.p50_us, 150.0, 5.0);
  EXPECT_GE(s.p50_us, 149.0);
  EXPECT_NEAR(s.p99_us, 199.0, 5.0);
  EXPECT_LE(s.p99_us, 199.0);
}

TEST(DeadTimeEstimatorTest, TheOldestLeaveTheWindow) {
  engine::DeadTimeEstimator e;
  for (int i = 0; i < engine::DeadTimeEstimator::kWindow; ++i) e.Add(900.0, i);
  for (int i = 0; i < engine::DeadTimeEstimator::kWindow; ++i) e.Add(200.0, 1000 + i);
  const engine::DeadTimeEstimate s = e.Estimate();
  EXPECT_EQ(s.observations, engine::DeadTimeEstimator::kWindow);
  EXPECT_EQ(s.total, 2 * engine::DeadTimeEstimator::kWindow);
  EXPECT_DOUBLE_EQ(s.mean_us, 200.0);
  EXPECT_DOUBLE_EQ(s.max_us, 200.0);
  EXPECT_DOUBLE_EQ(s.p99_us, 200.0);
}

TEST(DeadTimeEstimatorTest, ImpossibleObservationsAreRefusedAndCounted) {
  engine::DeadTimeEstimator e;
  for (double v : {-1.0, std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(), 2e6}) {
    e.Add(v, 0);
  }
  EXPECT_EQ(e.Estimate().observations, 0);
  EXPECT_EQ(e.Estimate().refused, 4);
  e.Add(5000.0, 0);  // beyond the histogram: its quantile reads the histogram's end (2 ms) or more
  EXPECT_GE(e.Estimate().p99_us, 2000.0);
}

TEST(DeadTimeEstimatorTest, LateCommandsAreCountedApartFromTheRegularTiming) {
  engine::DeadTimeEstimator e;
  for (int i = 0; i < 250; ++i) e.Add(200.0 + (i % 11), 0);  // 200 .. 210 us
  for (int i = 0; i < 4; ++i) e.Add(3000.0, 0);              // a host stall held four commands
  engine::DeadTimeEstimate s = e.Estimate();
  EXPECT_EQ(s.late, 4);
  EXPECT_LE(s.p99_us, 210.0);  // the regular timing
  EXPECT_DOUBLE_EQ(s.max_us, 3000.0);
  EXPECT_NEAR(s.mean_us, 205.0, 0.1);
  EXPECT_TRUE(engine::PlanFor(s, 10.0, 32, 1000, 0).valid);  // 4 of 254: under 5 %
  for (int i = 0; i < 10; ++i) e.Add(3000.0, 0);
  s = e.Estimate();
  EXPECT_EQ(s.late, 14);
  EXPECT_FALSE(engine::PlanFor(s, 10.0, 32, 1000, 0).valid);  // 14 of 256: a host with no regular timing
}

TEST(DeadTimePlanTest, IntervalAndValidity) {
  engine::DeadTimeEstimator e;
  for (int i = 0; i < 40; ++i) e.Add(i % 2 ? 300.0 : 200.0, 10'000);
  const engine::DeadTimeEstimate s = e.Estimate();
  const engine::DeadTimePlan p = engine::PlanFor(s, 10.0, 32, 200'000, 20'000);
  EXPECT_TRUE(p.valid);
  EXPECT_DOUBLE_EQ(p.nominal_us, 250.0);
  EXPECT_DOUBLE_EQ(p.lo_us, 190.0);
  EXPECT_DOUBLE_EQ(p.hi_us, 310.0);
  EXPECT_FALSE(engine::PlanFor(s, 10.0, 41, 200'000, 20'000).valid);   // too few
  EXPECT_FALSE(engine::PlanFor(s, 10.0, 32, 200'000, 220'000).valid);  // too old
}

// The model-based config of the checkout, with a dead-time policy.
engine::EngineConfig ModelBased(control::DeadTimePolicy policy = control::DeadTimePolicy::kPid, double max_us = 850.0) {
  engine::EngineConfig c = io::LoadEngineConfigFile(RETHERM_PAPER_PID_TOML);
  c.controller_type = engine::ControllerType::kModelBased;
  c.model_based.dead_time_policy = policy;
  c.model_based.max_dead_time_us = max_us;
  c.Validate();
  return c;
}

engine::ShotRequest Request() {
  engine::ShotRequest r;
  r.shot_id = 7;
  r.aim_c = 40.0;
  r.duration_ms = 50.0;
  return r;
}

void Observe(engine::Engine* eng, double us, int n, std::int64_t at_us) {
  for (int i = 0; i < n; ++i) eng->ObserveDeadTime(us, at_us);
}

TEST(DeadTimePolicyTest, WithoutAMeasurementThePidRunsTheShotAndSaysWhy) {
  engine::Engine eng(ModelBased());
  ASSERT_TRUE(eng.StartShot(Request(), 0));
  EXPECT_EQ(eng.record().controller_used, engine::ControllerUsed::kPidDeadTime);
  EXPECT_THAT(std::string(eng.record().controller_reason.data()),
              HasSubstr("dead time not measured (0 of 32 laser-monitor reports)"));
  EXPECT_TRUE(std::isnan(eng.record().planned_dead_time_hi_us));
}

TEST(DeadTimePolicyTest, AboveTheBoundThePidRunsOrTheShotIsRefused) {
  engine::Engine pid(ModelBased(control::DeadTimePolicy::kPid, 300.0));
  Observe(&pid, 350.0, 64, 0);
  ASSERT_TRUE(pid.StartShot(Request(), 1000));
  EXPECT_EQ(pid.record().controller_used, engine::ControllerUsed::kPidDeadTime);
  EXPECT_THAT(std::string(pid.record().controller_reason.data()),
              HasSubstr("dead time 360 us (p99 350 + margin 10) above model_based.max_dead_time_us 300"));

  engine::Engine reject(ModelBased(control::DeadTimePolicy::kReject, 300.0));
  Observe(&reject, 350.0, 64, 0);
  EXPECT_FALSE(reject.StartShot(Request(), 1000));
  EXPECT_EQ(reject.state(), engine::EngineState::kIdle);
  EXPECT_THAT(std::string(reject.start_refusal()), HasSubstr("above model_based.max_dead_time_us 300"));
  EXPECT_THAT(std::string(reject.start_refusal()), HasSubstr("dead_time_policy = \"reject\""));
  // A stale measurement is none.
  engine::Engine stale(ModelBased(control::DeadTimePolicy::kReject));
  Observe(&stale, 100.0, 64, 0);
  EXPECT_FALSE(stale.StartShot(Request(), 300'000));
  EXPECT_THAT(std::string(stale.start_refusal()), HasSubstr("no laser-monitor report for 300 ms"));
}

// A host stall's late commands and a dead time above the bound: the bound is the reason (it holds without
// the stall); late commands alone make the measurement irregular.
TEST(DeadTimePolicyTest, AboveTheBoundIsTheReasonEvenWhenAStallMadeTheWindowIrregular) {
  engine::Engine both(ModelBased(control::DeadTimePolicy::kReject, 300.0));
  Observe(&both, 350.0, 200, 0);
  for (int i = 0; i < 40; ++i) both.ObserveDeadTime(350.0 + 2000.0, 0);  // 40 of 240 late: irregular
  EXPECT_FALSE(both.StartShot(Request(), 1000));
  EXPECT_THAT(std::string(both.start_refusal()),
              HasSubstr("dead time 360 us (p99 350 + margin 10) above model_based.max_dead_time_us 300"));
  engine::Engine late(ModelBased(control::DeadTimePolicy::kReject, 850.0));
  Observe(&late, 350.0, 200, 0);
  for (int i = 0; i < 40; ++i) late.ObserveDeadTime(350.0 + 2000.0, 0);
  EXPECT_FALSE(late.StartShot(Request(), 1000));
  EXPECT_THAT(std::string(late.start_refusal()), HasSubstr("dead time irregular: 40 of the last 240 commands"));
}

TEST(DeadTimePolicyTest, WithinTheBoundTheControllerPlansWithTheMeasurement) {
  engine::Engine eng(ModelBased());
  for (int i = 0; i < 64; ++i) eng.ObserveDeadTime(i % 2 ? 300.0 : 200.0, 0);
  ASSERT_TRUE(eng.StartShot(Request(), 1000));
  EXPECT_EQ(eng.record().controller_used, engine::ControllerUsed::kModelBased);
  EXPECT_DOUBLE_EQ(eng.record().planned_dead_time_us, 250.0);
  EXPECT_DOUBLE_EQ(eng.record().planned_dead_time_lo_us, 190.0);
  EXPECT_DOUBLE_EQ(eng.record().planned_dead_time_hi_us, 310.0);
  EXPECT_EQ(eng.record().dead_time_at_start.observations, 64);
}

// A shot through the engine alone on a noise-free first-order site in lock-step, the laser
// reporting each command's dead time as `report_us(step)` (the step counted from the request).
template <typename Report>
engine::ShotRecord DriveShot(const engine::EngineConfig& c, Report report_us, double duration_ms = 50.0) {
  engine::Engine eng(c);
  Observe(&eng, report_us(0), engine::DeadTimeEstimator::kWindow, 0);
  plant::ThermalSiteParams sp;
  sp.tau_ms = 20.0;
  sp.kappa_c_per_mw = 0.55;
  plant::ThermalSite site(sp);
  engine::ShotRequest req = Request();
  req.duration_ms = duration_ms;
  if (!eng.StartShot(req, 0)) return eng.record();
  double power = 0.0;
  std::int64_t seq = 0;
  for (int n = 1; n < 400; ++n) {
    for (int m = 1; m <= 3; ++m) {
      site.Advance(power, 1e-3 / 3);
      oa::OaSample s;
      s.seq = seq++;
      s.pulse_energy_uj = 1.0;
      s.amplitude = c.calibration.grueneisen.Gamma(site.temperature_c());
      s.receipt_us = (n - 1) * 1000 + (m * 1000) / 3;
      eng.PushOaSample(s);
    }
    const engine::StepOutput out = eng.Step(n * 1000);
    eng.ObserveDeadTime(report_us(n), n * 1000, out.step_index);
    power = out.power_mw;
    if (out.shot_ended) break;
  }
  return eng.record();
}

TEST(DeadTimePolicyTest, ADeadTimeRisingMidShotHandsTheShotToThePidOnlyBeyondTheModel) {
  const engine::EngineConfig c = ModelBased();
  // 0 us, then 990 us from the 20th step on: first late commands (a host stall, as far as the engine can
  // tell: they do not stop the plan), then, once they are the window's median, a dead time beyond the
  // model's 950 us: the PID takes the shot over.
  const engine::ShotRecord r = DriveShot(
      c, [](int n) { return n < 20 ? 0.0 : 990.0; }, 250.0);
  EXPECT_EQ(r.controller_used, engine::ControllerUsed::kModelBasedThenPid);
  EXPECT_THAT(std::string(r.controller_reason.data()),
              HasSubstr("dead time 1000 us (p99 990 + margin 10) beyond the model's 950 us"));
  EXPECT_GT(r.fallback_ms, 100.0);  // when the 990s became the median, 128 reports after the 20th step
  EXPECT_LT(r.fallback_ms, 160.0);
  EXPECT_EQ(r.fault, engine::Fault::kNone);
  // A rise above the admission bound (850) but within the model widens the plan instead: handing a fast
  // shot to the PID would be the larger risk.
  const engine::ShotRecord w = DriveShot(c, [](int n) { return n < 20 ? 0.0 : 300.0; });
  EXPECT_EQ(w.controller_used, engine::ControllerUsed::kModelBased);
  EXPECT_DOUBLE_EQ(w.planned_dead_time_lo_us, 0.0);
  EXPECT_DOUBLE_EQ(w.planned_dead_time_hi_us, 310.0);
  EXPECT_DOUBLE_EQ(w.planned_dead_time_us, 0.0);  // the nominal of the start
  const engine::ShotRecord h = DriveShot(
      c, [](int n) { return n < 20 ? 400.0 : 880.0; }, 250.0);
  EXPECT_EQ(h.controller_used, engine::ControllerUsed::kModelBased) << h.controller_reason.data();
  EXPECT_DOUBLE_EQ(h.planned_dead_time_hi_us, 890.0);
}

TEST(DeadTimePolicyTest, TheDeadTimeTheBridgeReportsDecides) {
  sim::ShotSimulationOptions o;
  engine::EngineConfig c = ModelBased();
  plant::ThermalSiteParams site;
  site.tau_ms = 20.0;
  site.kappa_c_per_mw = 0.55;
  plant::OaProbeParams probe;
  probe.grueneisen = c.calibration.grueneisen;
  // The simulation's reports are exact; a bridge whose reports say 400 us more than the truth
  // stands in for a transport that slowed down (the plan with 400 + 10 us holds, under 850).
  o.reported_dead_time_error_us = 400.0;
  const sim::ShotSimulationResult ok = sim::SimulateShot(c, site, probe, Request(), o);
  EXPECT_EQ(ok.record.controller_used, engine::ControllerUsed::kModelBased);
  EXPECT_NEAR(ok.record.planned_dead_time_hi_us, 410.0, 1e-9);
  o.reported_dead_time_error_us = 900.0;  // above the bound from the start: the PID
  const sim::ShotSimulationResult high = sim::SimulateShot(c, site, probe, Request(), o);
  EXPECT_EQ(high.record.controller_used, engine::ControllerUsed::kPidDeadTime);
  EXPECT_EQ(high.record.fault, engine::Fault::kNone);
}

// The simulation's timing against a trajectory computed by hand: the site
// integrated exactly with each command applied at its step's instant plus
// the actuation delay, read at the probe's pulses, and the steps' times the
// arrivals of each millisecond's last sample.
TEST(SimulationTimingTest, TheDelayedCommandsAgainstAHandComputedTrajectory) {
  const engine::EngineConfig c = io::LoadEngineConfigFile(RETHERM_PAPER_PID_TOML);
  plant::ThermalSiteParams site;
  site.tau_ms = 15.0;
  site.kappa_c_per_mw = 0.6;
  plant::OaProbeParams probe;
  probe.grueneisen = c.calibration.grueneisen;
  sim::ShotSimulationOptions o;
  o.sample_latency_us = 60.0;
  o.actuation_delay_us = 290.0;
  const sim::ShotSimulationResult r = sim::SimulateShot(c, site, probe, Request(), o);
  ASSERT_TRUE(r.record.ended);
  ASSERT_EQ(r.record.fault, engine::Fault::kNone);
  // Step n (n = 1, 2, ...) runs when the last sample of millisecond n arrives,
  // n ms + 60 us; its command takes effect 290 us later.
  const double h_s = 1e-3 / 3.0, d_s = 350e-6;
  double x = 0.0;  // the rise
  auto advance = [&](double p_mw, double dt_s) {
    const double a = std::exp(-dt_s / (site.tau_ms * 1e-3));
    x = a * x + (1.0 - a) * site.kappa_c_per_mw * p_mw;
  };
  double t = 0.0, p = 0.0;
  std::size_t next = 0;  // the next command to take effect
  double worst = 0.0;
  for (std::size_t k = 0; k < r.power_mw.size(); ++k) {
    EXPECT_NEAR(r.step_ms[k] - r.step_ms[0], static_cast<double>(k), 1e-9) << "step " << k;
    if (k >= 3 && std::isfinite(r.dead_time_us[k])) {
      EXPECT_NEAR(r.dead_time_us[k], 350.0, 1e-3) << k;
    }
    // Integrate to the pulse of this step's last sample, (k + 1) ms, through the commands that took effect.
    const double pulse = (k + 1) * 3 * h_s;
    while (next < k && (next + 1) * 1e-3 + d_s <= pulse) {
      const double at = (next + 1) * 1e-3 + d_s;
      advance(p, at - t);
      t = at;
      p = r.power_mw[next];
      ++next;
    }
    advance(p, pulse - t);
    t = pulse;
    worst = std::max(worst, std::fabs(r.true_temperature_c[k] - (site.start_temperature_c + x)));
  }
  EXPECT_LT(worst, 1e-9);
  // The exact peak lies between the instants: when the last command that heated is replaced.
  double peak_at_instants = -1e9;
  for (double v : r.true_temperature_c) peak_at_instants = std::max(peak_at_instants, v);
  EXPECT_GE(r.true_peak_c, peak_at_instants);
}

TEST(SimulationTimingTest, LockStepIsUnchangedByTheTimingModel) {
  // The defaults are the design model's timing: every dead time 0 and every step on its sample.
  const engine::EngineConfig c = io::LoadEngineConfigFile(RETHERM_PAPER_PID_TOML);
  plant::ThermalSiteParams site;
  plant::OaProbeParams probe;
  probe.grueneisen = c.calibration.grueneisen;
  const sim::ShotSimulationResult r = sim::SimulateShot(c, site, probe, Request());
  for (std::size_t k = 0; k < r.dead_time_us.size(); ++k) {
    if (std::isfinite(r.dead_time_us[k])) {
      EXPECT_NEAR(r.dead_time_us[k], 0.0, 1e-6) << k;
    }
    EXPECT_NEAR(r.step_ms[k] - r.step_ms[0], static_cast<double>(k), 1e-9);
  }
  EXPECT_EQ(r.stalls, 0);
  EXPECT_EQ(r.lost_pulses, 0);
  double peak = -1e9;
  for (std::size_t k = 0; k < r.t_ms.size(); ++k) {
    if (r.t_ms[k] >= 0.0) peak = std::max(peak, r.true_temperature_c[k]);
  }
  EXPECT_NEAR(r.true_peak_c, peak, 1e-9);  // lock-step: the peak falls on an instant
}

TEST(SimulationTimingTest, HostStallsLostPulsesAndTheWatchdog) {
  const engine::EngineConfig c = io::LoadEngineConfigFile(RETHERM_PAPER_PID_TOML);
  plant::ThermalSiteParams site;
  plant::OaProbeParams probe;
  probe.grueneisen = c.calibration.grueneisen;
  sim::ShotSimulationOptions o;
  o.pulse_loss = 0.01;
  const sim::ShotSimulationResult lossy = sim::SimulateShot(c, site, probe, Request(), o);
  EXPECT_GT(lossy.lost_pulses, 0);
  EXPECT_EQ(lossy.record.fault, engine::Fault::kNone);  // one lost pulse in a millisecond is averaged over
  // An engine stall of 7 ms: the laser holds its command until its lease expires (or, with a bridge that
  // ignores the lease, its 5 ms watchdog), the step gap faults.
  sim::ShotSimulationOptions s;
  s.stall_rate_hz = 40.0;
  s.stall_min_ms = s.stall_max_ms = 7.0;
  s.stall_kind = sim::StallKind::kEngine;
  s.timing_seed = 3;
  const sim::ShotSimulationResult stalled = sim::SimulateShot(c, site, probe, Request(), s);
  ASSERT_GT(stalled.stalls, 0);
  EXPECT_EQ(stalled.record.fault, engine::Fault::kDeadline);
  EXPECT_GE(stalled.lease_expiries, 1);
  EXPECT_EQ(stalled.watchdog_trips, 0);
  s.ignore_lease = true;
  const sim::ShotSimulationResult held = sim::SimulateShot(c, site, probe, Request(), s);
  EXPECT_EQ(held.record.fault, engine::Fault::kDeadline);
  EXPECT_GE(held.watchdog_trips, 1);
  EXPECT_EQ(held.lease_expiries, 0);
  EXPECT_GT(held.true_peak_c, stalled.true_peak_c);  // heated through the stall for 5 ms, not the lease
  s.ignore_lease = false;
  // The probe's samples held up 3 ms: the engine's OA timeout.
  s.stall_kind = sim::StallKind::kSamples;
  s.stall_min_ms = s.stall_max_ms = 3.0;
  const sim::ShotSimulationResult silent = sim::SimulateShot(c, site, probe, Request(), s);
  EXPECT_EQ(silent.record.fault, engine::Fault::kOaTimeout);
}

}  // namespace
}  // namespace retherm
