// Tests of the 1 kHz engine (cpp/include/retherm/engine/engine.h) in simulated
// time: its state machine, the power limits in every state, each latched
// fault, shot requests, and the paper's three simulated cases (through
// retherm::sim::SimulateShot).

#include "retherm/engine/engine.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "retherm/engine/engine_config.h"
#include "retherm/engine/shot.h"
#include "retherm/plant/oa_probe.h"
#include "retherm/plant/thermal_site.h"
#include "retherm/sim/shot_simulation.h"

namespace retherm::engine {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

plant::ThermalSiteParams Site(double tau_ms, double kappa, double start_c = 20.0) {
  plant::ThermalSiteParams p;
  p.tau_ms = tau_ms;
  p.kappa_c_per_mw = kappa;
  p.start_temperature_c = start_c;
  return p;
}

ShotRequest Request(double aim_c, double duration_ms, std::int64_t id = 1) {
  ShotRequest r;
  r.shot_id = id;
  r.aim_c = aim_c;
  r.duration_ms = duration_ms;
  return r;
}

// A hand-made plant loop with the timing of the paper's model: per 1 ms
// period the site is integrated exactly over three thirds with the held
// command, each third ends with an OA pulse (amplitude 1000 Gamma(T) E,
// E = 1 uJ) received at once, and the engine steps at the end of the period.
class Bench {
 public:
  // Called for every pulse with its index since the bench started; returns
  // whether the pulse is delivered, and may alter the sample.
  using Hook = std::function<bool(std::int64_t pulse, oa::OaSample* sample)>;

  Bench(const EngineConfig& config, const plant::ThermalSiteParams& site)
      : engine(config), site_(site), model_(config.calibration.grueneisen) {}

  bool Start(const ShotRequest& r) { return engine.StartShot(r, now_us_); }

  // One period of `period_us` with `pulses` evenly spaced OA pulses.
  StepOutput Period(std::int64_t period_us = 1000, int pulses = 3) {
    for (int m = 1; m <= pulses; ++m) {
      site_.Advance(power_mw_, period_us * 1e-6 / pulses);
      oa::OaSample s;
      s.seq = pulse_;
      s.pulse_energy_uj = 1.0;
      s.amplitude = 1000.0 * model_.Gamma(site_.temperature_c());
      s.receipt_us = now_us_ + m * period_us / pulses;
      const bool deliver = !hook || hook(pulse_, &s);
      if (deliver) engine.PushOaSample(s);
      ++pulse_;
    }
    now_us_ += period_us;
    const StepOutput out = engine.Step(now_us_);
    power_mw_ = out.power_mw;
    max_power_mw = std::max(max_power_mw, out.power_mw);
    min_power_mw = std::min(min_power_mw, out.power_mw);
    max_true_c = std::max(max_true_c, site_.temperature_c());
    return out;
  }

  // Periods until the shot ends (or `limit` periods); returns the last output.
  StepOutput RunToEnd(int limit = 5000) {
    StepOutput out;
    for (int i = 0; i < limit; ++i) {
      out = Period();
      if (out.shot_ended) break;
    }
    return out;
  }

  double true_temperature_c() const { return site_.temperature_c(); }
  std::int64_t now_us() const { return now_us_; }

  Engine engine;
  Hook hook;
  double max_power_mw = 0.0;
  double min_power_mw = 0.0;
  double max_true_c = -1e9;

 private:
  plant::ThermalSite site_;
  oa::GrueneisenModel model_;
  double power_mw_ = 0.0;
  std::int64_t now_us_ = 0;
  std::int64_t pulse_ = 0;
};

// Keeps stepping a latched engine (with OA arriving) and checks it stays put.
void ExpectLatched(Bench* b, Fault fault) {
  for (int i = 0; i < 20; ++i) {
    const StepOutput out = b->Period();
    ASSERT_EQ(out.state, EngineState::kFault);
    ASSERT_EQ(out.power_mw, 0.0);
    ASSERT_EQ(out.drive_level, 0.0);
    ASSERT_FALSE(out.shot_ended);
  }
  EXPECT_EQ(b->engine.state(), EngineState::kFault);
  EXPECT_EQ(b->engine.fault(), fault);
  EXPECT_EQ(b->engine.record().fault, fault);
  EXPECT_TRUE(b->engine.record().ended);
  // A new shot is refused until Reset().
  EXPECT_FALSE(b->Start(Request(30.0, 20.0, 99)));
  EXPECT_EQ(b->engine.state(), EngineState::kFault);
}

// ---------------------------------------------------------------------------
// States

TEST(EngineTest, IdleBeforeAnyShot) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  EXPECT_EQ(b.engine.state(), EngineState::kIdle);
  EXPECT_EQ(b.engine.fault(), Fault::kNone);
  EXPECT_STREQ(b.engine.fault_reason(), "");
  for (int i = 0; i < 5; ++i) {
    const StepOutput out = b.Period();
    EXPECT_EQ(out.state, EngineState::kIdle);
    EXPECT_EQ(out.power_mw, 0.0);
    EXPECT_TRUE(std::isnan(out.temperature_c));
    EXPECT_FALSE(out.shot_ended);
  }
}

TEST(EngineTest, IdleCalibratingControllingDone) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  (void)b.Period();  // idle
  ASSERT_TRUE(b.Start(Request(30.0, 50.0)));
  EXPECT_EQ(b.engine.state(), EngineState::kCalibrating);

  // 9 calibration samples at 3 per period: periods 1 and 2 calibrate with the
  // laser exactly off; in period 3 the 9th sample completes the calibration
  // and the loop starts in that same step (k = 0).
  for (int i = 0; i < 2; ++i) {
    const StepOutput out = b.Period();
    EXPECT_EQ(out.state, EngineState::kCalibrating);
    EXPECT_EQ(out.power_mw, 0.0);
    EXPECT_EQ(out.drive_level, 0.0);
    EXPECT_EQ(out.samples, 3);
    EXPECT_TRUE(std::isnan(out.temperature_c));
    EXPECT_FALSE(out.shot_ended);
  }
  StepOutput out = b.Period();
  EXPECT_EQ(out.state, EngineState::kControlling);
  EXPECT_NEAR(out.temperature_c, 20.0, 1e-9);  // measured at the start temperature
  EXPECT_NEAR(out.reference_c, 20.0, 1e-12);   // W_R has one sample of delay
  EXPECT_NEAR(b.engine.record().calibration_scale, 1000.0, 1e-9);
  EXPECT_NEAR(b.engine.record().calibration_spread, 0.0, 1e-6);

  // 50 controlled steps (k = 0 .. 49), then DONE with the laser off.
  int controlled = 1;
  for (;;) {
    out = b.Period();
    if (out.state != EngineState::kControlling) break;
    ++controlled;
    EXPECT_GE(out.power_mw, 0.0);
    EXPECT_LE(out.power_mw, 120.0);
    EXPECT_NEAR(out.drive_level, b.engine.config().aom.DriveLevel(out.power_mw), 1e-15);
    EXPECT_FALSE(out.shot_ended);
  }
  EXPECT_EQ(controlled, 50);
  EXPECT_EQ(out.state, EngineState::kDone);
  EXPECT_TRUE(out.shot_ended);
  EXPECT_EQ(out.power_mw, 0.0);
  EXPECT_EQ(b.engine.state(), EngineState::kDone);
  EXPECT_EQ(b.engine.fault(), Fault::kNone);

  const ShotRecord& rec = b.engine.record();
  EXPECT_TRUE(rec.ended);
  EXPECT_EQ(rec.fault, Fault::kNone);
  EXPECT_EQ(rec.metrics.samples, 50);
  EXPECT_FALSE(rec.trace_truncated);
  ASSERT_EQ(rec.trace.size(), 53u);  // 2 calibrating + 50 controlled + the DONE step
  EXPECT_EQ(rec.trace[0].state, EngineState::kCalibrating);
  EXPECT_EQ(rec.trace[1].state, EngineState::kCalibrating);
  EXPECT_EQ(rec.trace[0].power_mw, 0.0f);
  EXPECT_EQ(rec.trace[1].power_mw, 0.0f);
  EXPECT_EQ(rec.trace[2].state, EngineState::kControlling);
  EXPECT_EQ(rec.trace[52].state, EngineState::kDone);
  EXPECT_FLOAT_EQ(rec.trace[0].t_ms, -2.0f);
  EXPECT_FLOAT_EQ(rec.trace[2].t_ms, 0.0f);
  EXPECT_FLOAT_EQ(rec.trace[51].t_ms, 49.0f);
  // Energy: sum of the 50 commands times 1 ms.
  double energy = 0.0;
  for (size_t i = 2; i < 52; ++i) energy += rec.trace[i].power_mw * 1e-3;
  EXPECT_NEAR(rec.metrics.energy_mj, energy, 1e-4);

  // DONE stays DONE, laser off.
  for (int i = 0; i < 5; ++i) {
    out = b.Period();
    EXPECT_EQ(out.state, EngineState::kDone);
    EXPECT_EQ(out.power_mw, 0.0);
    EXPECT_FALSE(out.shot_ended);
  }
}

TEST(EngineTest, TraceTimeOfTheFinalPointIsRelativeToLoopStart) {
  // t_ms is "ms from loop start" for every row. The DONE row is at k = 50,
  // i.e. 50 ms after loop start, and the rows are 1 ms apart.
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  ASSERT_TRUE(b.Start(Request(30.0, 50.0)));
  (void)b.RunToEnd();
  const std::vector<TracePoint>& trace = b.engine.record().trace;
  ASSERT_EQ(trace.size(), 53u);
  for (size_t i = 0; i < trace.size(); ++i) {
    EXPECT_FLOAT_EQ(trace[i].t_ms, static_cast<float>(static_cast<int>(i) - 2)) << "row " << i;
  }
}

TEST(EngineTest, TraceTimeOfTheFaultRowIsRelativeToLoopStart) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  b.hook = [](std::int64_t pulse, oa::OaSample* s) {
    if (pulse == 20) s->amplitude = kNaN;  // period 7, k = 4
    return true;
  };
  ASSERT_TRUE(b.Start(Request(30.0, 50.0)));
  const StepOutput out = b.RunToEnd();
  ASSERT_EQ(out.state, EngineState::kFault);
  const std::vector<TracePoint>& trace = b.engine.record().trace;
  ASSERT_EQ(trace.size(), 7u);
  EXPECT_EQ(trace.back().state, EngineState::kFault);
  for (size_t i = 0; i < trace.size(); ++i) {
    EXPECT_FLOAT_EQ(trace[i].t_ms, static_cast<float>(static_cast<int>(i) - 2)) << "row " << i;
  }
}

TEST(EngineTest, NewShotFromDone) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  ASSERT_TRUE(b.Start(Request(30.0, 10.0, 1)));
  ASSERT_EQ(b.RunToEnd().state, EngineState::kDone);
  for (int i = 0; i < 50; ++i) (void)b.Period();  // let the site cool
  ASSERT_TRUE(b.Start(Request(35.0, 20.0, 2)));
  EXPECT_EQ(b.engine.state(), EngineState::kCalibrating);
  EXPECT_FALSE(b.engine.record().ended);
  EXPECT_EQ(b.engine.record().request.shot_id, 2);
  const StepOutput out = b.RunToEnd();
  EXPECT_EQ(out.state, EngineState::kDone);
  EXPECT_EQ(b.engine.record().metrics.samples, 20);
}

// ---------------------------------------------------------------------------
// Power limits

void ExpectPowerWithinLimits(const EngineConfig& config, const plant::ThermalSiteParams& site, double aim_c,
                             double duration_ms, bool expect_saturation) {
  sim::ShotSimulationOptions opt;
  opt.idle_ms_before = 5.0;
  opt.extra_ms_after = 10.0;
  plant::OaProbeParams probe;
  const sim::ShotSimulationResult res = sim::SimulateShot(config, site, probe, Request(aim_c, duration_ms), opt);
  ASSERT_FALSE(res.power_mw.empty());
  double max_p = 0.0;
  for (size_t i = 0; i < res.power_mw.size(); ++i) {
    const double p = res.power_mw[i];
    ASSERT_GE(p, 0.0) << "step " << i;
    ASSERT_LE(p, config.limits.power_max_mw) << "step " << i;
    if (res.state[i] != static_cast<int>(EngineState::kControlling)) {
      ASSERT_EQ(p, 0.0) << "step " << i << " in state " << res.state[i];
    }
    max_p = std::max(max_p, p);
  }
  for (const TracePoint& t : res.record.trace) {
    ASSERT_GE(t.power_mw, 0.0f);
    ASSERT_LE(t.power_mw, static_cast<float>(config.limits.power_max_mw));
  }
  EXPECT_EQ(res.record.fault, Fault::kNone);
  if (expect_saturation) {
    EXPECT_EQ(max_p, config.limits.power_max_mw);
  }
}

TEST(EngineTest, PowerWithinLimitsForThePaperCase) {
  ExpectPowerWithinLimits(EngineConfig::Paper(), Site(22.0, 0.837), 30.0, 100.0, false);
}

TEST(EngineTest, PowerWithinLimitsForAHotAimOnAWeakSite) {
  // tau 7.27 ms, kappa 0.33: 120 mW give at most 39.6 degC of rise, the aim
  // 65 degC is never reached and the command saturates.
  ExpectPowerWithinLimits(EngineConfig::Paper(), Site(7.27, 0.33), 65.0, 200.0, true);
}

TEST(EngineTest, PowerWithinLimitsForAStrongSite) {
  ExpectPowerWithinLimits(EngineConfig::Paper(), Site(77.65, 1.86), 50.0, 300.0, false);
}

TEST(EngineTest, PowerWithinALowerConfiguredLimit) {
  EngineConfig c = EngineConfig::Paper();
  c.limits.power_max_mw = 40.0;
  c.Validate();
  ExpectPowerWithinLimits(c, Site(20.0, 0.553), 60.0, 100.0, true);
}

TEST(EngineTest, PowerWithinLimitsWithANoisyProbe) {
  const EngineConfig c = EngineConfig::Paper();
  plant::OaProbeParams probe;
  probe.noise_c = 2.0;
  probe.energy_jitter_rel = 0.02;
  probe.seed = 11;
  const sim::ShotSimulationResult res = sim::SimulateShot(c, Site(15.0, 0.416), probe, Request(50.0, 200.0));
  EXPECT_EQ(res.record.fault, Fault::kNone);
  for (double p : res.power_mw) {
    ASSERT_GE(p, 0.0);
    ASSERT_LE(p, 120.0);
  }
}

// ---------------------------------------------------------------------------
// Faults

TEST(EngineTest, OaStoppedIsATimeoutAfterTwoMilliseconds) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  bool stopped = true;
  b.hook = [&stopped](std::int64_t pulse, oa::OaSample*) { return !(stopped && pulse >= 30); };
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  // Pulses 0..29 arrive in periods 1..10; the last at 10.000 ms.
  for (int n = 1; n <= 10; ++n) ASSERT_NE(b.Period().state, EngineState::kFault) << n;
  StepOutput out = b.Period();  // 11 ms: 1 ms without a sample, held value
  EXPECT_EQ(out.state, EngineState::kControlling);
  EXPECT_EQ(out.samples, 0);
  EXPECT_TRUE(std::isfinite(out.temperature_c));
  out = b.Period();  // 12 ms: exactly 2 ms, still allowed
  EXPECT_EQ(out.state, EngineState::kControlling);
  out = b.Period();  // 13 ms: 3 ms > 2 ms
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_TRUE(out.shot_ended);
  EXPECT_EQ(out.power_mw, 0.0);
  EXPECT_EQ(b.engine.fault(), Fault::kOaTimeout);
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr("no OA sample for 3.000 ms"));
  stopped = false;  // OA comes back: the fault stays latched
  ExpectLatched(&b, Fault::kOaTimeout);
}

TEST(EngineTest, OaNeverArrivingDuringCalibrationIsATimeout) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  b.hook = [](std::int64_t, oa::OaSample*) { return false; };
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  EXPECT_EQ(b.Period().state, EngineState::kCalibrating);
  EXPECT_EQ(b.Period().state, EngineState::kCalibrating);
  const StepOutput out = b.Period();
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_TRUE(out.shot_ended);
  EXPECT_EQ(b.engine.fault(), Fault::kOaTimeout);
  EXPECT_EQ(b.engine.record().metrics.samples, 0);
  b.hook = nullptr;
  ExpectLatched(&b, Fault::kOaTimeout);
}

TEST(EngineTest, NaNAmplitudeWhileControllingIsNonFinite) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  b.hook = [](std::int64_t pulse, oa::OaSample* s) {
    if (pulse == 20) s->amplitude = kNaN;  // in period 7
    return true;
  };
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  for (int n = 1; n <= 6; ++n) ASSERT_NE(b.Period().state, EngineState::kFault) << n;
  const StepOutput out = b.Period();
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_EQ(out.power_mw, 0.0);
  EXPECT_TRUE(out.shot_ended);
  EXPECT_EQ(b.engine.fault(), Fault::kNonFinite);
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr("non-finite"));
  // The metrics cover the 4 controlled steps before the fault and the
  // faulting step's measurement (the mean of its two valid samples).
  EXPECT_EQ(b.engine.record().metrics.samples, 5);
  ExpectLatched(&b, Fault::kNonFinite);
}

TEST(EngineTest, NaNAmplitudeWhileCalibratingIsNonFinite) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  b.hook = [](std::int64_t pulse, oa::OaSample* s) {
    if (pulse == 4) s->amplitude = kNaN;  // in period 2
    return true;
  };
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  EXPECT_EQ(b.Period().state, EngineState::kCalibrating);
  const StepOutput out = b.Period();
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_TRUE(out.shot_ended);
  EXPECT_EQ(b.engine.fault(), Fault::kNonFinite);
  ExpectLatched(&b, Fault::kNonFinite);
}

TEST(EngineTest, ZeroPulseEnergyIsNonFinite) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  b.hook = [](std::int64_t pulse, oa::OaSample* s) {
    if (pulse == 40) s->pulse_energy_uj = 0.0;
    return true;
  };
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  const StepOutput out = b.RunToEnd();
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_EQ(b.engine.fault(), Fault::kNonFinite);
}

TEST(EngineTest, InvalidSampleInTheStepThatCompletesCalibration) {
  // The 9th sample completes the calibration; the 10th (same step, when the
  // steps are 4 samples apart) is invalid.
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  b.hook = [](std::int64_t pulse, oa::OaSample* s) {
    if (pulse == 9) s->amplitude = kNaN;
    return true;
  };
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  EXPECT_EQ(b.Period(1000, 5).state, EngineState::kCalibrating);  // samples 0..4
  const StepOutput out = b.Period(1000, 5);                       // samples 5..9
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_EQ(out.power_mw, 0.0);
  EXPECT_EQ(b.engine.fault(), Fault::kNonFinite);
}

TEST(EngineTest, OverheatingSiteIsOverTemperature) {
  EngineConfig c = EngineConfig::Paper();
  c.limits.temperature_max_c = 55.0;
  c.Validate();
  // The band's worst site for overshoot (tau 77.6 ms, kappa 1.51 degC/mW):
  // aiming at 50 degC the paper's PID overshoots by about 11 degC, past 55.
  Bench b(c, Site(77.6, 1.51));
  ASSERT_TRUE(b.Start(Request(50.0, 300.0)));
  const StepOutput out = b.RunToEnd();
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_EQ(out.power_mw, 0.0);
  EXPECT_TRUE(out.shot_ended);
  EXPECT_EQ(b.engine.fault(), Fault::kOverTemperature);
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr("above the hard limit 55.00 degC"));
  EXPECT_GT(b.engine.record().metrics.peak_temperature_c, 50.0);
  EXPECT_LE(b.max_power_mw, 120.0);
  ExpectLatched(&b, Fault::kOverTemperature);
}

TEST(EngineTest, OverTemperatureInTheLastPlannedStepIsAFault) {
  EngineConfig c = EngineConfig::Paper();
  c.limits.temperature_max_c = 55.0;
  c.Validate();
  // The control step k at which the measured temperature first exceeds 55 degC.
  int k_fault = 0;
  {
    Bench b(c, Site(77.6, 1.51));
    ASSERT_TRUE(b.Start(Request(50.0, 300.0)));
    (void)b.RunToEnd();
    ASSERT_EQ(b.engine.fault(), Fault::kOverTemperature);
    k_fault = b.engine.record().metrics.samples;
    ASSERT_GT(k_fault, 1);
  }
  // The same shot planned to end at exactly that step: the samples of that
  // step are the same (deterministic), 55 degC is exceeded, and the shot must
  // not end as a successful DONE.
  Bench b(c, Site(77.6, 1.51));
  ASSERT_TRUE(b.Start(Request(50.0, k_fault)));
  const StepOutput out = b.RunToEnd();
  EXPECT_EQ(out.power_mw, 0.0);
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_EQ(b.engine.record().fault, Fault::kOverTemperature);
}

TEST(EngineTest, StepsTooFarApartAreADeadlineFault) {
  EngineConfig c = EngineConfig::Paper();
  c.limits.command_lease_max_ms = 10.0;  // the step-gap limit alone (the lease's own fault: below)
  Bench b(c, Site(22.0, 0.837));
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  for (int n = 1; n <= 10; ++n) ASSERT_NE(b.Period().state, EngineState::kFault) << n;
  // A 5 ms period (exactly the limit) is allowed...
  EXPECT_EQ(b.Period(5000, 15).state, EngineState::kControlling);
  // ... a 6 ms one is not, although OA keeps arriving at 3 kHz.
  const StepOutput out = b.Period(6000, 18);
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_EQ(out.power_mw, 0.0);
  EXPECT_EQ(b.engine.fault(), Fault::kDeadline);
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr("6.000 ms apart"));
  ExpectLatched(&b, Fault::kDeadline);
}

TEST(EngineTest, EachCommandIsLeasedFromPhysicsAndAStepAfterTheLeaseIsADeadlineFault) {
  const EngineConfig c = EngineConfig::Paper();
  Bench b(c, Site(22.0, 0.837));
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  const double max_us = c.limits.command_lease_max_ms * 1e3;
  // Every command's lease lies between the floor, a period + 0.5 ms + the dead time (none measured here:
  // + 0.5 ms), and the maximum.
  StepOutput out;
  for (int n = 0; n < 10; ++n) {
    out = b.Period();
    EXPECT_GE(out.valid_for_us, 2000.0) << n;
    EXPECT_LE(out.valid_for_us, max_us) << n;
  }
  ASSERT_EQ(out.state, EngineState::kControlling);
  ASSERT_GT(out.power_mw, 0.0);
  // The formula: 20 degC below the limit (aim 30 + margin 5 = 35 < 70) at no measured slope, 10 mW more than
  // the last two: (35 - 15) / (1 + 0.1 * 10) ms - 0.5 ms = 9.5 ms, capped at the maximum; at a slope of
  // 4 degC/ms: 20 / 6 - 0.5 = 2.83 ms; a command of no power: the maximum.
  EXPECT_DOUBLE_EQ(b.engine.CommandLeaseUs(50.0, 15.0, 0.0, 10.0), max_us);
  EXPECT_NEAR(b.engine.CommandLeaseUs(50.0, 15.0, 4.0, 10.0), (20.0 / 6.0 - 0.5) * 1e3, 1e-9);
  EXPECT_DOUBLE_EQ(b.engine.CommandLeaseUs(0.0, 15.0, 0.0, 0.0), max_us);
  // Past the limit: the floor, never less.
  EXPECT_DOUBLE_EQ(b.engine.CommandLeaseUs(50.0, 40.0, 0.0, 0.0), 2000.0);
  // A step exactly at the last command's lease is in time; the next one, half a ms after its command's
  // lease (still below the 5 ms step-gap limit), found the laser switched off by the bridge: a fault, laser
  // off, latched.
  const auto lease_us = static_cast<std::int64_t>(std::floor(out.valid_for_us));
  ASSERT_LE(lease_us, 4000);
  out = b.Period(lease_us, 3 * static_cast<int>(lease_us / 1000));
  ASSERT_EQ(out.state, EngineState::kControlling);
  const double lease_ms = out.valid_for_us * 1e-3;
  out = b.Period(std::llround(out.valid_for_us) + 500, 3 * static_cast<int>(std::ceil(lease_ms + 0.5)));
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_EQ(out.power_mw, 0.0);
  EXPECT_EQ(b.engine.fault(), Fault::kDeadline);
  char want[96];
  std::snprintf(want, sizeof want, "the last command's lease of %.3f ms expired", lease_ms);
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr(want));
  ExpectLatched(&b, Fault::kDeadline);
}

TEST(EngineTest, ScatteredCalibrationSamplesAreACalibrationFault) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  b.hook = [](std::int64_t pulse, oa::OaSample* s) {
    if (pulse < 9 && pulse % 2 == 0) s->amplitude *= 1.6;
    return true;
  };
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  EXPECT_EQ(b.Period().state, EngineState::kCalibrating);
  EXPECT_EQ(b.Period().state, EngineState::kCalibrating);
  const StepOutput out = b.Period();
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_TRUE(out.shot_ended);
  EXPECT_EQ(out.power_mw, 0.0);
  EXPECT_EQ(b.engine.fault(), Fault::kCalibration);
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr("too scattered"));
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr("limit 0.200"));
  EXPECT_EQ(b.engine.record().metrics.samples, 0);
  // The trace: two calibrating rows and the fault row, which is time 0
  // (the loop never started).
  const std::vector<TracePoint>& trace = b.engine.record().trace;
  ASSERT_EQ(trace.size(), 3u);
  EXPECT_FLOAT_EQ(trace[0].t_ms, -2.0f);
  EXPECT_FLOAT_EQ(trace[1].t_ms, -1.0f);
  EXPECT_FLOAT_EQ(trace[2].t_ms, 0.0f);
  EXPECT_EQ(trace[2].state, EngineState::kFault);
  ExpectLatched(&b, Fault::kCalibration);
}

TEST(EngineTest, AbortWhileControlling) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  for (int n = 1; n <= 10; ++n) (void)b.Period();
  ASSERT_EQ(b.engine.state(), EngineState::kControlling);
  b.engine.Abort();
  EXPECT_EQ(b.engine.state(), EngineState::kFault);
  EXPECT_EQ(b.engine.fault(), Fault::kAborted);
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr("aborted"));
  EXPECT_TRUE(b.engine.record().ended);
  EXPECT_EQ(b.engine.record().metrics.samples, 8);
  // The next step reports the end of the shot (once), laser off.
  const StepOutput out = b.Period();
  EXPECT_EQ(out.state, EngineState::kFault);
  EXPECT_TRUE(out.shot_ended);
  EXPECT_EQ(out.power_mw, 0.0);
  ExpectLatched(&b, Fault::kAborted);
}

TEST(EngineTest, AbortWhileCalibrating) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  (void)b.Period();
  b.engine.Abort();
  EXPECT_EQ(b.engine.fault(), Fault::kAborted);
  EXPECT_EQ(b.engine.record().metrics.samples, 0);
  EXPECT_TRUE(b.Period().shot_ended);
  ExpectLatched(&b, Fault::kAborted);
}

TEST(EngineTest, AbortWhenIdleOrDoneDoesNothing) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  b.engine.Abort();
  EXPECT_EQ(b.engine.state(), EngineState::kIdle);
  ASSERT_TRUE(b.Start(Request(30.0, 5.0)));
  ASSERT_EQ(b.RunToEnd().state, EngineState::kDone);
  b.engine.Abort();
  EXPECT_EQ(b.engine.state(), EngineState::kDone);
  EXPECT_EQ(b.engine.fault(), Fault::kNone);
}

// ---------------------------------------------------------------------------
// Requests, Reset

TEST(EngineTest, StartShotRefusedWhileActive) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  ASSERT_TRUE(b.Start(Request(30.0, 100.0, 1)));
  EXPECT_FALSE(b.Start(Request(35.0, 100.0, 2)));  // calibrating
  EXPECT_EQ(b.engine.state(), EngineState::kCalibrating);
  for (int n = 1; n <= 5; ++n) (void)b.Period();
  ASSERT_EQ(b.engine.state(), EngineState::kControlling);
  EXPECT_FALSE(b.Start(Request(35.0, 100.0, 3)));  // controlling
  EXPECT_EQ(b.engine.state(), EngineState::kControlling);
  EXPECT_EQ(b.engine.record().request.shot_id, 1);
  EXPECT_EQ(b.engine.record().request.aim_c, 30.0);
}

TEST(EngineTest, StartShotRefusesInvalidRequests) {
  Engine e(EngineConfig::Paper());
  ShotRequest r = Request(30.0, 100.0);
  r.shot_id = 0;
  EXPECT_FALSE(e.StartShot(r, 0));
  r = Request(kNaN, 100.0);
  EXPECT_FALSE(e.StartShot(r, 0));
  r = Request(20.0, 100.0);  // not above the start temperature
  EXPECT_FALSE(e.StartShot(r, 0));
  r = Request(70.0, 100.0);  // not below temperature_max_c
  EXPECT_FALSE(e.StartShot(r, 0));
  r = Request(30.0, 0.5);  // shorter than one sample
  EXPECT_FALSE(e.StartShot(r, 0));
  r = Request(30.0, kNaN);
  EXPECT_FALSE(e.StartShot(r, 0));
  r = Request(30.0, 1500.0);  // above irradiation_max_ms
  EXPECT_FALSE(e.StartShot(r, 0));
  r = Request(30.0, 100.0);
  r.max_irradiation_ms = 50.0;  // duration above the shot's cap
  EXPECT_FALSE(e.StartShot(r, 0));
  r.max_irradiation_ms = 2000.0;  // cap above the config's limit
  EXPECT_FALSE(e.StartShot(r, 0));
  EXPECT_EQ(e.state(), EngineState::kIdle);
  EXPECT_TRUE(e.StartShot(Request(30.0, 100.0), 0));
}

TEST(EngineTest, ResolvedRequestDefaults) {
  Engine e(EngineConfig::Paper());
  ShotRequest r = Request(30.0, 100.0);
  r.start_temperature_c = kNaN;
  ASSERT_TRUE(e.StartShot(r, 0));
  EXPECT_EQ(e.record().request.start_temperature_c, 20.0);
  EXPECT_EQ(e.record().request.max_irradiation_ms, 1000.0);
}

TEST(EngineTest, ResetRefusedWhileActiveAndClearsFault) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  EXPECT_TRUE(b.engine.Reset());  // idle: fine
  ASSERT_TRUE(b.Start(Request(30.0, 100.0)));
  EXPECT_FALSE(b.engine.Reset());  // calibrating
  EXPECT_EQ(b.engine.state(), EngineState::kCalibrating);
  for (int n = 1; n <= 5; ++n) (void)b.Period();
  EXPECT_FALSE(b.engine.Reset());  // controlling
  EXPECT_EQ(b.engine.state(), EngineState::kControlling);
  b.engine.Abort();
  ASSERT_EQ(b.engine.state(), EngineState::kFault);
  EXPECT_TRUE(b.engine.Reset());
  EXPECT_EQ(b.engine.state(), EngineState::kIdle);
  EXPECT_EQ(b.engine.fault(), Fault::kNone);
  EXPECT_STREQ(b.engine.fault_reason(), "");
  EXPECT_EQ(b.engine.record().fault, Fault::kAborted);  // the record keeps it
  // And a shot runs normally afterwards.
  for (int i = 0; i < 50; ++i) (void)b.Period();
  ASSERT_TRUE(b.Start(Request(30.0, 20.0, 2)));
  EXPECT_EQ(b.RunToEnd().state, EngineState::kDone);
  EXPECT_EQ(b.engine.record().fault, Fault::kNone);
  // From DONE, Reset goes to IDLE.
  EXPECT_TRUE(b.engine.Reset());
  EXPECT_EQ(b.engine.state(), EngineState::kIdle);
}

TEST(EngineTest, SamplesFromBeforeTheRequestAreNotUsed) {
  Engine e(EngineConfig::Paper());
  oa::OaSample bad;  // would spoil the calibration
  bad.amplitude = 5000.0;
  bad.pulse_energy_uj = 1.0;
  bad.receipt_us = 100;
  e.PushOaSample(bad);
  ASSERT_TRUE(e.StartShot(Request(30.0, 10.0), 200));
  const oa::GrueneisenModel g;
  for (int n = 1; n <= 3; ++n) {
    for (int m = 1; m <= 3; ++m) {
      oa::OaSample s;
      s.seq = 3 * n + m;
      s.amplitude = 1000.0 * g.Gamma(20.0);
      s.pulse_energy_uj = 1.0;
      s.receipt_us = 200 + (n - 1) * 1000 + m * 333;
      e.PushOaSample(s);
    }
    (void)e.Step(200 + n * 1000);
  }
  EXPECT_EQ(e.state(), EngineState::kControlling);
  EXPECT_NEAR(e.record().calibration_scale, 1000.0, 1e-9);
}

TEST(EngineTest, LostPulseDoesNotFault) {
  const EngineConfig c = EngineConfig::Paper();
  plant::OaProbeParams probe;
  for (std::int64_t drop : {4, 20, 61}) {  // while calibrating, early and later in the loop
    sim::ShotSimulationOptions opt;
    opt.drop_pulse = drop;
    const sim::ShotSimulationResult res = sim::SimulateShot(c, Site(22.0, 0.837), probe, Request(30.0, 60.0), opt);
    EXPECT_EQ(res.record.fault, Fault::kNone) << "drop " << drop;
    EXPECT_TRUE(res.record.ended);
    EXPECT_EQ(res.state.back(), static_cast<int>(EngineState::kDone));
    EXPECT_EQ(res.record.metrics.samples, 60);
  }
}

TEST(EngineTest, LostPulseCountsAsLost) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  b.hook = [](std::int64_t pulse, oa::OaSample*) { return pulse != 20 && pulse != 21; };
  ASSERT_TRUE(b.Start(Request(30.0, 20.0)));
  EXPECT_EQ(b.RunToEnd().state, EngineState::kDone);
  EXPECT_EQ(b.engine.oa_samples_lost(), 2);
  EXPECT_EQ(b.engine.oa_samples_dropped(), 0);
}

TEST(EngineTest, DurationNotAMultipleOfTheSamplePeriod) {
  // A valid request: 10.5 ms of treatment with a cap of 10.5 ms. The engine
  // must not irradiate longer than the cap, and the shot should end DONE.
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  ShotRequest r = Request(30.0, 10.5);
  r.max_irradiation_ms = 10.5;
  ASSERT_THAT(ValidateShotRequest(r, b.engine.config()), IsEmpty());
  ASSERT_TRUE(b.Start(r));
  const StepOutput out = b.RunToEnd();
  EXPECT_EQ(out.state, EngineState::kDone) << b.engine.fault_reason();
  EXPECT_EQ(b.engine.record().fault, Fault::kNone);
  EXPECT_LE(b.engine.record().metrics.samples * 1.0, 10.5);
}

TEST(EngineTest, ConstructorValidatesTheConfig) {
  EngineConfig c = EngineConfig::Paper();
  c.pid.kp_mw_per_c = -1.0;
  try {
    Engine e(c);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(e.what(), HasSubstr("pid.kp_mw_per_c"));
  }
  c = EngineConfig::Paper();
  c.prefilter.den = {1.0, -2.1, 1.1};
  EXPECT_THROW(Engine{c}, std::invalid_argument);
}

// ---------------------------------------------------------------------------
// ValidateShotRequest

TEST(ValidateShotRequestTest, Messages) {
  const EngineConfig c = EngineConfig::Paper();
  EXPECT_THAT(ValidateShotRequest(Request(30.0, 100.0), c), IsEmpty());

  ShotRequest r = Request(75.0, 100.0);  // above temperature_max_c = 70
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.aim_c = 75"));
  r = Request(20.0, 100.0);
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.aim_c"));
  r = Request(30.0, 1200.0);  // above irradiation_max_ms = 1000 (the default cap)
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.duration_ms = 1200"));
  r = Request(30.0, 100.0);
  r.max_irradiation_ms = 50.0;
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.duration_ms = 100"));
  r.max_irradiation_ms = 5000.0;
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.max_irradiation_ms"));
  r = Request(30.0, 0.5);
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.duration_ms"));
  r = Request(30.0, 100.0, 0);
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.shot_id = 0"));
  r = Request(30.0, 100.0, -3);
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.shot_id"));
  r = Request(30.0, 100.0);
  r.start_temperature_c = 50.0;
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.start_temperature_c"));
  r = Request(kNaN, 100.0);
  EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.aim_c"));
}

TEST(ValidateShotRequestTest, ResolveDefaults) {
  const EngineConfig c = EngineConfig::Paper();
  ShotRequest r = Request(30.0, 100.0);
  ShotRequest d = ResolveShotRequest(r, c);
  EXPECT_EQ(d.max_irradiation_ms, 1000.0);
  EXPECT_EQ(d.start_temperature_c, 20.0);
  r.max_irradiation_ms = 150.0;
  r.start_temperature_c = 25.0;
  d = ResolveShotRequest(r, c);
  EXPECT_EQ(d.max_irradiation_ms, 150.0);
  EXPECT_EQ(d.start_temperature_c, 25.0);
}

// ---------------------------------------------------------------------------
// The paper's three simulated cases

struct PaperCase {
  double tau_ms, kappa, aim_c, rise_ms, overshoot_pct;
};

// The true site temperature's rise time (linear interpolation between the
// 1 kHz samples, t from result.t_ms) and overshoot in absolute degC.
void TrueMetrics(const sim::ShotSimulationResult& res, double aim_c, double* rise_ms, double* overshoot_pct) {
  *rise_ms = kNaN;
  double max_c = -1e9;
  for (size_t i = 0; i < res.true_temperature_c.size(); ++i) {
    if (res.t_ms[i] < 0.0) continue;  // before loop start
    const double t = res.true_temperature_c[i];
    if (std::isnan(*rise_ms) && t >= aim_c && i > 0) {
      const double t_prev = res.true_temperature_c[i - 1];
      const double frac = (aim_c - t_prev) / (t - t_prev);
      *rise_ms = res.t_ms[i - 1] + frac * (res.t_ms[i] - res.t_ms[i - 1]);
    }
    max_c = std::max(max_c, t);
  }
  *overshoot_pct = (max_c - aim_c) / aim_c * 100.0;
}

TEST(EnginePaperTest, ThreeSimulatedCases) {
  const EngineConfig c = EngineConfig::Paper();
  const PaperCase cases[] = {
      {22.0, 0.837, 30.0, 27.8, 4.9},
      {20.0, 0.553, 40.0, 31.4, 7.6},
      {15.0, 0.416, 50.0, 34.1, 6.0},
  };
  for (const PaperCase& pc : cases) {
    SCOPED_TRACE("tau " + std::to_string(pc.tau_ms) + " ms, kappa " + std::to_string(pc.kappa));
    const sim::ShotSimulationResult res =
        sim::SimulateShot(c, Site(pc.tau_ms, pc.kappa), plant::OaProbeParams{}, Request(pc.aim_c, 200.0));
    ASSERT_EQ(res.record.fault, Fault::kNone);
    ASSERT_EQ(res.t_ms.size(), res.true_temperature_c.size());
    // Loop start is t = 0 at the third step (9 calibration samples).
    EXPECT_DOUBLE_EQ(res.t_ms[2], 0.0);
    EXPECT_EQ(res.state[1], static_cast<int>(EngineState::kCalibrating));
    EXPECT_EQ(res.state[2], static_cast<int>(EngineState::kControlling));
    double rise = 0.0, m = 0.0;
    TrueMetrics(res, pc.aim_c, &rise, &m);
    EXPECT_NEAR(rise, pc.rise_ms, 0.15);
    EXPECT_NEAR(m, pc.overshoot_pct, 0.1);
    // The engine's own (measured) metrics exist and are close to the truth.
    EXPECT_TRUE(std::isfinite(res.record.metrics.t_rise_ms));
    EXPECT_NEAR(res.record.metrics.t_ratio_pct, 100.4, 0.5);
    EXPECT_LE(res.record.metrics.peak_power_mw, 120.0);
  }
}

TEST(EnginePaperTest, SimulateShotIsDeterministic) {
  const EngineConfig c = EngineConfig::Paper();
  plant::OaProbeParams probe;
  probe.noise_c = 0.5;
  probe.seed = 5;
  const sim::ShotSimulationResult a = sim::SimulateShot(c, Site(20.0, 0.553), probe, Request(40.0, 80.0));
  const sim::ShotSimulationResult b = sim::SimulateShot(c, Site(20.0, 0.553), probe, Request(40.0, 80.0));
  EXPECT_EQ(a.power_mw, b.power_mw);
  EXPECT_EQ(a.measured_temperature_c.size(), b.measured_temperature_c.size());
  EXPECT_EQ(a.true_temperature_c, b.true_temperature_c);
}

}  // namespace
}  // namespace retherm::engine

// ---------------------------------------------------------------------------
// Samples a probe should not send: duplicates, impossible values, silence
// between steps.

namespace retherm::engine {
namespace {

StepOutput RunShot(Bench* b, double aim_c = 40.0, double duration_ms = 100.0, std::vector<double>* power = nullptr) {
  EXPECT_TRUE(b->Start(Request(aim_c, duration_ms)));
  StepOutput out;
  for (int i = 0; i < 5000; ++i) {
    out = b->Period();
    if (power) power->push_back(out.power_mw);
    if (out.shot_ended) break;
  }
  return out;
}

TEST(EngineSafetyTest, ADuplicatedSampleIsDroppedAndCounted) {
  Bench b(EngineConfig::Paper(), Site(20.0, 0.553));
  b.hook = [&b](std::int64_t pulse, oa::OaSample* s) {
    if (pulse == 60) b.engine.PushOaSample(*s);  // the same pulse twice
    return true;
  };
  const StepOutput out = RunShot(&b);
  EXPECT_EQ(out.state, EngineState::kDone);
  EXPECT_EQ(b.engine.oa_duplicates(), 1);
  EXPECT_EQ(b.engine.oa_samples_lost(), 0);
}

TEST(EngineSafetyTest, ASequenceNumberGoingBackIsStillAFault) {
  Bench b(EngineConfig::Paper(), Site(20.0, 0.553));
  b.hook = [](std::int64_t pulse, oa::OaSample* s) {
    if (pulse == 60) s->seq = 50;
    return true;
  };
  RunShot(&b);
  EXPECT_EQ(b.engine.fault(), Fault::kOaSequence);
}

TEST(EngineSafetyTest, ANegativeAmplitudeIsAnInvalidSample) {
  Bench b(EngineConfig::Paper(), Site(20.0, 0.553));
  b.hook = [](std::int64_t pulse, oa::OaSample* s) {
    if (pulse == 60) s->amplitude = -s->amplitude;
    return true;
  };
  RunShot(&b);
  EXPECT_EQ(b.engine.fault(), Fault::kNonFinite);
}

TEST(EngineSafetyTest, OneImpossibleSampleIsRejectedAndDoesNotSteerTheLaser) {
  std::vector<double> clean, hit;
  Bench a(EngineConfig::Paper(), Site(20.0, 0.553));
  RunShot(&a, 40.0, 100.0, &clean);
  for (double amplitude_factor : {0.0, 1.6}) {  // reads ~-0.8 degC; reads tens of degC hotter
    hit.clear();
    Bench b(EngineConfig::Paper(), Site(20.0, 0.553));
    b.hook = [amplitude_factor](std::int64_t pulse, oa::OaSample* s) {
      if (pulse == 130) s->amplitude *= amplitude_factor;  // ~40 ms into the loop, near the aim
      return true;
    };
    const StepOutput out = RunShot(&b, 40.0, 100.0, &hit);
    EXPECT_EQ(out.state, EngineState::kDone) << amplitude_factor;
    EXPECT_EQ(b.engine.oa_samples_rejected(), 1) << amplitude_factor;
    ASSERT_EQ(hit.size(), clean.size());
    double worst = 0.0;
    for (size_t i = 0; i < hit.size(); ++i) worst = std::max(worst, std::fabs(hit[i] - clean[i]));
    // The step ran on the other two samples: the command barely moved (it
    // rose by 17 mW on the impossible sample before the check existed).
    EXPECT_LT(worst, 1.0) << amplitude_factor;
  }
}

TEST(EngineSafetyTest, ThreeImpossibleSamplesWithin10MsAreAFault) {
  Bench b(EngineConfig::Paper(), Site(20.0, 0.553));
  b.hook = [](std::int64_t pulse, oa::OaSample* s) {
    if (pulse == 130 || pulse == 140 || pulse == 158) s->amplitude = 0.0;  // 28 pulses: 9.3 ms
    return true;
  };
  RunShot(&b);
  EXPECT_EQ(b.engine.fault(), Fault::kImplausibleSample);
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr("impossible for tissue"));
  EXPECT_EQ(b.engine.oa_samples_rejected(), 3);
}

TEST(EngineSafetyTest, ThreeImpossibleSamplesFurtherApartAreRejectedOnly) {
  Bench b(EngineConfig::Paper(), Site(20.0, 0.553));
  b.hook = [](std::int64_t pulse, oa::OaSample* s) {
    if (pulse == 130 || pulse == 150 || pulse == 170) s->amplitude = 0.0;  // 40 pulses: 13.3 ms
    return true;
  };
  const StepOutput out = RunShot(&b);
  EXPECT_EQ(out.state, EngineState::kDone);
  EXPECT_EQ(b.engine.oa_samples_rejected(), 3);
}

TEST(EngineSafetyTest, ANoisyProbeOnTheFastestSiteIsNotRejected) {
  const EngineConfig c = EngineConfig::Paper();
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 1.0);  // twice the paper's probe noise, degC
  Bench b(c, Site(7.27, 0.33));                      // the fastest heating of the band
  b.hook = [&](std::int64_t, oa::OaSample* s) {
    const double t = c.calibration.grueneisen.TemperatureC(s->amplitude / 1000.0);
    s->amplitude = 1000.0 * c.calibration.grueneisen.Gamma(t + noise(rng));
    return true;
  };
  const StepOutput out = RunShot(&b, 50.0, 200.0);
  EXPECT_EQ(out.state, EngineState::kDone) << b.engine.fault_reason();
  EXPECT_EQ(b.engine.oa_samples_rejected(), 0);
}

TEST(EngineSafetyTest, TheOaTimeoutLatchesBetweenStepsTheMomentItPasses) {
  Bench b(EngineConfig::Paper(), Site(20.0, 0.553));
  ASSERT_TRUE(b.Start(Request(40.0, 100.0)));
  for (int i = 0; i < 10; ++i)
    ASSERT_EQ(b.Period().state, i < 2 ? EngineState::kCalibrating : EngineState::kControlling) << i;
  const std::int64_t last = b.now_us();                      // the last pulse of the last period arrived now
  EXPECT_FALSE(b.engine.CheckOaTimeout(last + 2000, last));  // exactly the limit: not yet
  EXPECT_EQ(b.engine.state(), EngineState::kControlling);
  // A sample received but not yet pushed to the engine counts too.
  EXPECT_FALSE(b.engine.CheckOaTimeout(last + 2500, last + 1000));
  EXPECT_TRUE(b.engine.CheckOaTimeout(last + 2001, last));
  EXPECT_EQ(b.engine.state(), EngineState::kFault);
  EXPECT_EQ(b.engine.fault(), Fault::kOaTimeout);
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr("no OA sample for 2.001 ms"));
  EXPECT_FALSE(b.engine.CheckOaTimeout(last + 3000, last));  // latched once
  const StepOutput out = b.Period();                         // the next step reports the end, laser off
  EXPECT_TRUE(out.shot_ended);
  EXPECT_EQ(out.power_mw, 0.0);
  ExpectLatched(&b, Fault::kOaTimeout);
}

TEST(EngineSafetyTest, TheOaTimeoutIsNotCheckedWhenNoShotIsActive) {
  Bench b(EngineConfig::Paper(), Site(20.0, 0.553));
  EXPECT_FALSE(b.engine.CheckOaTimeout(1000000, 0));
  EXPECT_EQ(b.engine.state(), EngineState::kIdle);
}

}  // namespace
}  // namespace retherm::engine

namespace retherm::engine {
namespace {

TEST(EngineSafetyTest, AnInvalidSampleLatchesAtOnceBetweenSteps) {
  Bench b(EngineConfig::Paper(), Site(20.0, 0.553));
  ASSERT_TRUE(b.Start(Request(40.0, 100.0)));
  for (int i = 0; i < 10; ++i) (void)b.Period();
  oa::OaSample good;
  good.seq = 1000;
  good.amplitude = 0.2;
  good.pulse_energy_uj = 1.0;
  EXPECT_FALSE(b.engine.CheckSampleNow(good));
  EXPECT_EQ(b.engine.state(), EngineState::kControlling);
  for (auto bad : {std::pair{kNaN, 1.0}, std::pair{-0.2, 1.0}, std::pair{0.2, 0.0}, std::pair{0.2, kNaN}}) {
    Bench c(EngineConfig::Paper(), Site(20.0, 0.553));
    ASSERT_TRUE(c.Start(Request(40.0, 100.0)));
    for (int i = 0; i < 10; ++i) (void)c.Period();
    oa::OaSample s = good;
    s.amplitude = bad.first;
    s.pulse_energy_uj = bad.second;
    EXPECT_TRUE(c.engine.CheckSampleNow(s));
    EXPECT_EQ(c.engine.fault(), Fault::kNonFinite);
    EXPECT_THAT(c.engine.fault_reason(), HasSubstr("seq 1000"));
    EXPECT_TRUE(c.Period().shot_ended);
    ExpectLatched(&c, Fault::kNonFinite);
  }
  Bench idle(EngineConfig::Paper(), Site(20.0, 0.553));
  oa::OaSample s = good;
  s.amplitude = kNaN;
  EXPECT_FALSE(idle.engine.CheckSampleNow(s));  // nothing to stop when no shot runs
}

TEST(EngineSafetyTest, APulseCounterGoingBackLatchesAtOnceBetweenSteps) {
  Bench b(EngineConfig::Paper(), Site(20.0, 0.553));
  ASSERT_TRUE(b.Start(Request(40.0, 100.0)));
  for (int i = 0; i < 10; ++i) (void)b.Period();
  oa::OaSample s;
  s.seq = 1000;
  s.amplitude = 0.2;
  s.pulse_energy_uj = 1.0;
  EXPECT_FALSE(b.engine.CheckSampleNow(s));
  EXPECT_FALSE(b.engine.CheckSampleNow(s));  // the same pulse again: a duplicate, the step drops it
  s.seq = 1001;
  EXPECT_FALSE(b.engine.CheckSampleNow(s));
  EXPECT_EQ(b.engine.state(), EngineState::kControlling);
  s.seq = 993;
  EXPECT_TRUE(b.engine.CheckSampleNow(s));
  EXPECT_EQ(b.engine.fault(), Fault::kOaSequence);
  EXPECT_THAT(b.engine.fault_reason(), HasSubstr("OA sequence number went from 1001 to 993"));
  EXPECT_TRUE(b.Period().shot_ended);
  ExpectLatched(&b, Fault::kOaSequence);

  // Below a counter the steps already took, too; a new shot counts from anew.
  Bench c(EngineConfig::Paper(), Site(20.0, 0.553));
  ASSERT_TRUE(c.Start(Request(40.0, 100.0)));
  for (int i = 0; i < 10; ++i) (void)c.Period();
  s.seq = 0;
  EXPECT_TRUE(c.engine.CheckSampleNow(s));
  EXPECT_EQ(c.engine.fault(), Fault::kOaSequence);
}

// ---------------------------------------------------------------------------
// Interlocks ([interlock], interlock_t)

namespace interlock {

EngineConfig Required(double arming_ms = 100.0) {
  EngineConfig c = EngineConfig::Paper();
  c.interlock.required = true;
  c.interlock.timeout_ms = 20.0;
  c.interlock.arming_delay_ms = arming_ms;
  return c;
}

InterlockReading Reading(std::int64_t seq, bool key = true, bool estop_released = true, bool foot = true) {
  InterlockReading r;
  r.seq = seq;
  r.key_on = key;
  r.estop_released = estop_released;
  r.foot_switch = foot;
  return r;
}

// Readings every 5 ms from t = 0 up to `until_us` (the engine's receipt clock), all "fire".
std::int64_t Feed(Engine* e, std::int64_t from_us, std::int64_t until_us, std::int64_t seq = 0) {
  for (std::int64_t t = from_us; t <= until_us; t += 5000) (void)e->PushInterlock(Reading(seq++), t);
  return seq;
}

// Armed, a shot started and 30 periods into it with readings every 5 ms; `*seq` the next reading's.
void IntoTheShot(Bench* b, std::int64_t* seq) {
  *seq = Feed(&b->engine, -500000, 0);
  ASSERT_TRUE(b->Start(Request(45.0, 100.0)));
  for (int i = 0; i < 30; ++i) {
    if (i % 5 == 0) (void)b->engine.PushInterlock(Reading((*seq)++), b->now_us());
    ASSERT_FALSE(b->Period().shot_ended);
  }
}

}  // namespace interlock

TEST(InterlockTest, NotRequiredChangesNothing) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  EXPECT_FALSE(b.engine.interlock(0).required);
  ASSERT_TRUE(b.Start(Request(40.0, 30.0)));
  // A pressed E-stop on a bench that does not require the interlocks is shown, not acted on.
  EXPECT_FALSE(b.engine.PushInterlock(interlock::Reading(0, true, false, false), b.now_us()));
  EXPECT_FALSE(b.engine.CheckInterlockTimeout(b.now_us() + 1000000));
  const StepOutput out = b.RunToEnd();
  EXPECT_EQ(b.engine.state(), EngineState::kDone);
  EXPECT_FALSE(b.engine.record().stopped);
  EXPECT_EQ(out.power_mw, 0.0);
}

TEST(InterlockTest, ShotRejectedNamingTheInterlock) {
  struct Case {
    const char* name;
    std::function<void(Engine*)> feed;
    const char* why;
  };
  const std::vector<Case> cases = {
      {"none received", [](Engine*) {}, "no interlock message received"},
      {"stale", [](Engine* e) { interlock::Feed(e, -500000, -30000); }, "ms old"},
      {"e-stop", [](Engine* e) { (void)e->PushInterlock(interlock::Reading(0, true, false, true), 0); },
       "emergency stop is pressed"},
      {"key off", [](Engine* e) { (void)e->PushInterlock(interlock::Reading(0, false, true, true), 0); },
       "key switch is off"},
      {"not armed", [](Engine* e) { interlock::Feed(e, -50000, 0); }, "not armed yet"},
      {"foot released",
       [](Engine* e) {
         const std::int64_t seq = interlock::Feed(e, -500000, -5000);
         (void)e->PushInterlock(interlock::Reading(seq, true, true, false), 0);
       },
       "foot switch is not pressed"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    Engine e(interlock::Required());
    c.feed(&e);
    EXPECT_FALSE(e.StartShot(Request(40.0, 30.0), 0));
    EXPECT_THAT(e.start_refusal(), HasSubstr(c.why));
    EXPECT_THAT(e.start_refusal(), HasSubstr("interlock"));
    EXPECT_EQ(e.state(), EngineState::kIdle);
    EXPECT_EQ(e.Step(1000).power_mw, 0.0);
  }
  Engine ok(interlock::Required());
  interlock::Feed(&ok, -500000, 0);
  EXPECT_EQ(ok.interlock(0).readiness, Readiness::kReady);
  EXPECT_TRUE(ok.StartShot(Request(40.0, 30.0), 0)) << ok.start_refusal();
}

TEST(InterlockTest, ArmingDelayCountsFromTheKeyAndRestartsAfterAGap) {
  Engine e(interlock::Required(200.0));
  std::int64_t seq = interlock::Feed(&e, 0, 195000);
  EXPECT_EQ(e.interlock(195000).readiness, Readiness::kStandby);
  seq = interlock::Feed(&e, 200000, 200000, seq);
  EXPECT_EQ(e.interlock(200000).readiness, Readiness::kReady);
  // The key off, then on: the delay counts again.
  (void)e.PushInterlock(interlock::Reading(seq++, false), 205000);
  EXPECT_FALSE(e.interlock(205000).armed);
  seq = interlock::Feed(&e, 210000, 400000, seq);
  EXPECT_FALSE(e.interlock(400000).armed);
  seq = interlock::Feed(&e, 410000, 410000, seq);
  EXPECT_TRUE(e.interlock(410000).armed);
  // A gap longer than the timeout: the engine did not know meanwhile; armed again only after the delay.
  seq = interlock::Feed(&e, 440000, 440000, seq);
  EXPECT_FALSE(e.interlock(440000).armed);
  // A reading that does not go up (another bridge, a duplicate) is ignored.
  (void)e.PushInterlock(interlock::Reading(0, false), 441000);
  EXPECT_TRUE(e.interlock(441000).key_on);
  EXPECT_EQ(e.interlock(441000).ignored, 1);
}

TEST(InterlockTest, ReleasedFootOrKeyEndsTheShotAtOnceWithoutALatch) {
  for (const bool foot : {true, false}) {
    SCOPED_TRACE(foot ? "foot switch" : "key");
    Bench b(interlock::Required(), Site(22.0, 0.837));
    std::int64_t seq = 0;
    ASSERT_NO_FATAL_FAILURE(interlock::IntoTheShot(&b, &seq));
    ASSERT_GT(b.max_power_mw, 0.0);
    EXPECT_TRUE(b.engine.PushInterlock(interlock::Reading(seq++, foot, true, !foot), b.now_us()));
    EXPECT_EQ(b.engine.state(), EngineState::kDone);  // at once, between steps
    const StepOutput out = b.Period();
    EXPECT_TRUE(out.shot_ended);
    EXPECT_EQ(out.power_mw, 0.0);
    EXPECT_TRUE(b.engine.record().stopped);
    EXPECT_EQ(b.engine.record().fault, Fault::kNone);
    EXPECT_THAT(b.engine.record().reason.data(), HasSubstr(foot ? "foot switch released" : "key switch turned off"));
    for (int i = 0; i < 5; ++i) EXPECT_EQ(b.Period().power_mw, 0.0);
  }
}

TEST(InterlockTest, EstopAndStaleMessagesLatchTheInterlockFault) {
  for (const bool estop : {true, false}) {
    SCOPED_TRACE(estop ? "E-stop" : "stale");
    Bench b(interlock::Required(), Site(22.0, 0.837));
    std::int64_t seq = 0;
    ASSERT_NO_FATAL_FAILURE(interlock::IntoTheShot(&b, &seq));
    if (estop) {
      EXPECT_TRUE(b.engine.PushInterlock(interlock::Reading(seq++, true, false, true), b.now_us()));
      EXPECT_THAT(b.engine.fault_reason(), HasSubstr("emergency stop pressed"));
    } else {
      const std::int64_t stale_at = b.engine.interlock_stale_at_us();
      EXPECT_EQ(stale_at, b.now_us() - 5000 + 20000);  // the last reading 5 ms ago, + timeout_ms
      EXPECT_FALSE(b.engine.CheckInterlockTimeout(stale_at));
      EXPECT_TRUE(b.engine.CheckInterlockTimeout(stale_at + 1));
      EXPECT_THAT(b.engine.fault_reason(), HasSubstr("no interlock message for"));
    }
    EXPECT_EQ(b.engine.fault(), Fault::kInterlock);
    EXPECT_TRUE(b.Period().shot_ended);
    ExpectLatched(&b, Fault::kInterlock);
    // Fresh and armed again: still latched until RESET.
    interlock::Feed(&b.engine, b.now_us(), b.now_us() + 200000, 1000);
    EXPECT_FALSE(b.engine.StartShot(Request(40.0, 30.0, 5), b.now_us() + 200000));
    EXPECT_TRUE(b.engine.Reset());
  }
}

TEST(InterlockTest, TheStepChecksTheInterlockToo) {
  // Without a caller checking between steps (the simulation), the step itself ends the shot.
  Bench b(interlock::Required(), Site(22.0, 0.837));
  interlock::Feed(&b.engine, -500000, 0);
  ASSERT_TRUE(b.Start(Request(45.0, 100.0)));
  StepOutput out;
  int steps = 0;
  while (!(out = b.Period()).shot_ended && steps < 100) ++steps;
  EXPECT_EQ(steps, 20);  // stale 20 ms after the last reading (t = 0): the step at 21 ms ends it
  EXPECT_EQ(b.engine.fault(), Fault::kInterlock);
  EXPECT_EQ(out.power_mw, 0.0);
}

TEST(InterlockTest, ConfigRangesAreChecked) {
  EngineConfig c = EngineConfig::Paper();
  c.interlock.timeout_ms = 0.0;
  EXPECT_THROW(c.Validate(), std::invalid_argument);
  c.interlock.timeout_ms = 20.0;
  c.interlock.arming_delay_ms = -1.0;
  EXPECT_THROW(c.Validate(), std::invalid_argument);
}

// ---------------------------------------------------------------------------
// The thermal dose (thermal_dose.h, ShotRequest::dose_target)

TEST(DoseTest, EveryShotRecordsItsDoseFromTheMeasuredTemperature) {
  Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
  ASSERT_TRUE(b.Start(Request(50.0, 100.0)));
  b.RunToEnd();
  const ShotRecord& r = b.engine.record();
  ASSERT_EQ(r.fault, Fault::kNone);
  // The integral of the trace's measured temperatures in CONTROLLING (the trapezoid rule).
  double omega = 0.0, last = -1.0;
  for (const TracePoint& p : r.trace) {
    if (!(p.t_ms >= 0.0f && std::isfinite(p.temperature_c))) continue;  // the loop's steps, the last included
    const double rate = ArrheniusRatePerS(DoseConfig{}, p.temperature_c);
    omega += (last < 0.0 ? rate : 0.5 * (rate + last)) * 1e-3;
    last = rate;
  }
  EXPECT_GT(r.dose, 0.0);
  EXPECT_NEAR(r.dose / omega, 1.0, 1e-3);
  EXPECT_FALSE(r.dose_reached);
  EXPECT_TRUE(std::isnan(r.t_dose_ms));
}

TEST(DoseTest, ADoseTargetEndsTheIrradiationInTheStepThatReachesIt) {
  for (const double target : {0.05, 0.3, 1.0}) {
    SCOPED_TRACE(target);
    Bench b(EngineConfig::Paper(), Site(22.0, 0.837));
    ShotRequest r = Request(55.0, 20.0);  // duration not used with a target
    r.dose_target = target;
    r.max_irradiation_ms = 1000.0;
    ASSERT_EQ(ValidateShotRequest(r, b.engine.config()), "");
    ASSERT_TRUE(b.Start(r));
    double before = 0.0;
    StepOutput out;
    for (int i = 0; i < 2000; ++i) {
      before = b.engine.record().dose;
      out = b.Period();
      if (out.shot_ended) break;
      ASSERT_LT(b.engine.record().dose, target);  // below it, the laser stays under control
    }
    // Ended in the step nearest to the dose the laser will have given when it goes off: the measured dose
    // plus the lead's (half the 3-sample window, 1/3 ms: no dead time is reported on this bench), within
    // half the last step's increment of the target.
    const double last = b.engine.record().dose - before;
    ASSERT_TRUE(out.shot_ended);
    const ShotRecord& rec = b.engine.record();
    EXPECT_EQ(rec.fault, Fault::kNone);
    EXPECT_TRUE(rec.dose_reached);
    EXPECT_NEAR(rec.dose_lead_us, 1e3 / 3.0, 1e-9);
    const double lead_steps = rec.dose_lead_us * 1e-3;
    EXPECT_LE(rec.dose, target + 0.5 * last + 1e-12) << rec.dose;
    EXPECT_GE(rec.dose, target - (0.5 + lead_steps) * last * 1.2) << rec.dose;  // (the rate rises a little)
    EXPECT_LT(before + (0.5 + lead_steps) * last * 0.8, target);                // the step before did not reach it
    EXPECT_EQ(out.power_mw, 0.0);                                               // off in that step
    EXPECT_GT(rec.t_dose_ms, 20.0);                                             // past the duration: the dose decides
    for (int i = 0; i < 5; ++i) EXPECT_EQ(b.Period().power_mw, 0.0);
  }
}

TEST(DoseTest, ADoseGuidedShotCalibratesOnTheDosesOwnSamplesAndItsUncertaintyFollows) {
  EngineConfig c = EngineConfig::Paper();  // 9 samples for every shot
  c.dose.calibration_samples = 90;         // 30 ms for a dose-guided one
  auto calibration_rows = [](const ShotRecord& r) {
    return std::count_if(r.trace.begin(), r.trace.end(), [](const TracePoint& p) { return p.t_ms < 0.0f; });
  };
  Bench fixed(c, Site(22.0, 0.837));
  ASSERT_TRUE(fixed.Start(Request(55.0, 60.0)));
  fixed.RunToEnd();
  Bench guided(c, Site(22.0, 0.837));
  guided.hook = [](std::int64_t pulse, oa::OaSample* s) {  // +-1 % on the calibration's samples: a spread of 1 %
    if (pulse < 90) s->amplitude *= pulse % 2 != 0 ? 1.01 : 0.99;
    return true;
  };
  ShotRequest r = Request(55.0, 60.0);
  r.dose_target = 0.3;
  r.max_irradiation_ms = 1000.0;
  ASSERT_TRUE(guided.Start(r));
  guided.RunToEnd();
  ASSERT_EQ(fixed.engine.record().fault, Fault::kNone);
  ASSERT_EQ(guided.engine.record().fault, Fault::kNone);
  EXPECT_TRUE(guided.engine.record().dose_reached);
  // 3 samples a period, the loop starting in the step that completes the calibration: 2 rows before it for 9
  // samples, 29 for 90
  EXPECT_EQ(calibration_rows(fixed.engine.record()), 2);
  EXPECT_EQ(calibration_rows(guided.engine.record()), 29);
  // the standard error over 90 samples, not 9: the dose's sd is its spread / sqrt(90) times the sensitivity
  const ShotRecord& g = guided.engine.record();
  EXPECT_NEAR(g.calibration_spread, 0.01, 1e-4);
  DoseAccumulator acc;
  acc.Begin(c.dose, 20.0, c.ts_s, c.calibration.grueneisen.offset / c.calibration.grueneisen.slope_per_c);
  for (const TracePoint& p : g.trace) {
    if (p.t_ms >= 0.0f && std::isfinite(p.temperature_c)) acc.Add(p.temperature_c);
  }
  EXPECT_NEAR(g.dose_rel_sd, g.calibration_spread / std::sqrt(90.0) * acc.CalibrationSensitivity(),
              1e-3 * g.dose_rel_sd);
  // the trace's dose column is the dose so far: 0 while calibrating, the record's at the end
  EXPECT_EQ(g.trace.front().dose, 0.0f);
  EXPECT_FLOAT_EQ(g.trace.back().dose, static_cast<float>(g.dose));
  for (std::size_t i = 1; i < g.trace.size(); ++i) EXPECT_GE(g.trace[i].dose, g.trace[i - 1].dose) << i;
}

TEST(DoseTest, AnUnreachableDoseTargetIsRejectedWithWhatTheAimGives) {
  const EngineConfig c = EngineConfig::Paper();
  ShotRequest r = Request(45.0, 100.0);
  r.max_irradiation_ms = 200.0;
  r.dose_target = 5.0;  // 45 degC gives ~1e-3 per second
  const std::string why = ValidateShotRequest(r, c);
  EXPECT_THAT(why, HasSubstr("shot.dose_target = 5 cannot be reached at shot.aim_c = 45"));
  EXPECT_THAT(why, HasSubstr("at most Omega ="));
  for (const double bad : {-1.0, kNaN, 2e6}) {
    r.dose_target = bad;
    EXPECT_THAT(ValidateShotRequest(r, c), HasSubstr("shot.dose_target")) << bad;
  }
}

}  // namespace
}  // namespace retherm::engine
