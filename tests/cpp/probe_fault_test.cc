// Tests of the OA probe's fault injector (cpp/include/retherm/plant/probe_fault.h), the one retherm-plant
// --inject and SimulateShot (ShotSimulationOptions::probe_fault) share: each kind's action on the sample,
// its arming at the first command applied in CONTROLLING, at_ms, count and resume_ms; and, in simulation,
// the fault table of tests/python/test_fault_injection_lcm.py: each injection gives the engine fault the
// LCM test expects, with the laser off in the step that takes the sample or the next, and lost,
// duplicated or single impossible samples do not fault the shot.

#include "retherm/plant/probe_fault.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "retherm/engine/engine_config.h"
#include "retherm/engine/engine_state.h"
#include "retherm/engine/shot.h"
#include "retherm/io/config_toml.h"
#include "retherm/sim/shot_simulation.h"

namespace retherm::plant {
namespace {

constexpr std::int64_t kPulseUs = 333;
constexpr std::int64_t kArmUs = 10'000;

oa::OaSample Sample(std::int64_t seq, double amplitude = 0.8, double energy_uj = 1.0) {
  oa::OaSample s;
  s.seq = seq;
  s.amplitude = amplitude;
  s.pulse_energy_uj = energy_uj;
  return s;
}

ProbeFaultPlan Plan(ProbeFaultKind kind, double at_ms, int count = 1, double resume_ms = 0.0) {
  ProbeFaultPlan p;
  p.kind = kind;
  p.at_ms = at_ms;
  p.count = count;
  p.resume_ms = resume_ms;
  return p;
}

TEST(ProbeFaultTest, EveryNameParsesToItsKindAndUnknownNamesAreRefused) {
  for (const EnumName<ProbeFaultKind>& e : kProbeFaultKindNames) {
    ProbeFaultKind k = ProbeFaultKind::kGap;
    EXPECT_TRUE(ParseProbeFaultKind(e.name, &k)) << e.name;
    EXPECT_EQ(k, e.value) << e.name;
    EXPECT_STREQ(ToString(e.value), e.name);
    // The help text lists every kind that injects something.
    if (e.value != ProbeFaultKind::kNone) {
      EXPECT_NE(std::string(ProbeFaultKindNames()).find(e.name), std::string::npos) << e.name;
    }
  }
  EXPECT_EQ(std::size(kProbeFaultKindNames), 11u);
  EXPECT_STREQ(ProbeFaultKindNames(),
               "silence, nan, inf, zero_energy, negative, zero_amplitude, spike, duplicate, back, gap");
  for (const char* bad : {"", "NaN", "silent", "none ", "gaps"}) {
    ProbeFaultKind k = ProbeFaultKind::kSpike;
    EXPECT_FALSE(ParseProbeFaultKind(bad, &k)) << bad;
    EXPECT_EQ(k, ProbeFaultKind::kSpike) << "left unchanged";
  }
}

TEST(ProbeFaultTest, ArmsAtTheFirstCommandInControllingOnly) {
  ProbeFaultInjector f(Plan(ProbeFaultKind::kNan, 0.0));
  oa::OaSample s = Sample(0);
  EXPECT_TRUE(f.Apply(1000, &s).send);
  EXPECT_FALSE(f.Apply(1000, &s).injected);  // not armed: nothing, whatever the time
  f.OnCommand(false, 2000);                  // calibrating
  EXPECT_FALSE(f.armed());
  EXPECT_EQ(f.armed_us(), -1);
  EXPECT_FALSE(f.Apply(3000, &s).injected);
  f.OnCommand(true, kArmUs);
  f.OnCommand(true, kArmUs + 1000);  // later commands do not move it
  f.OnCommand(false, kArmUs + 2000);
  EXPECT_TRUE(f.armed());
  EXPECT_EQ(f.armed_us(), kArmUs);
  EXPECT_EQ(f.first_injected_us(), -1);
  EXPECT_EQ(f.injected(), 0);
}

TEST(ProbeFaultTest, NoneNeverActs) {
  ProbeFaultInjector f(Plan(ProbeFaultKind::kNone, 0.0, 5));
  f.OnCommand(true, 0);
  for (int k = 0; k < 20; ++k) {
    oa::OaSample s = Sample(k);
    const ProbeFaultAction a = f.Apply(k * kPulseUs, &s);
    EXPECT_TRUE(a.send);
    EXPECT_FALSE(a.send_twice);
    EXPECT_FALSE(a.injected);
    EXPECT_EQ(s.seq, k);
    EXPECT_EQ(s.amplitude, 0.8);
    EXPECT_EQ(s.pulse_energy_uj, 1.0);
  }
  EXPECT_EQ(f.first_injected_us(), -1);
}

/// The samples of pulses every 333 us from the arming on, through `f`; returns the actions.
std::vector<ProbeFaultAction> Pulses(ProbeFaultInjector* f, int pulses, std::vector<oa::OaSample>* out) {
  f->OnCommand(true, kArmUs);
  std::vector<ProbeFaultAction> acts;
  for (int k = 1; k <= pulses; ++k) {
    oa::OaSample s = Sample(k, 0.5 + 0.01 * k);
    acts.push_back(f->Apply(kArmUs + k * kPulseUs, &s));
    out->push_back(s);
  }
  return acts;
}

// Each alteration acts on `count` samples from the first pulse at or after at_ms, then stops.
TEST(ProbeFaultTest, EachAlterationActsOnCountSamplesFromAtMs) {
  struct Case {
    ProbeFaultKind kind;
    double amplitude, energy_uj;  // of pulse k = 4 (amplitude 0.54 before), NaN: NaN
  };
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  for (const Case& c :
       {Case{ProbeFaultKind::kNan, nan, 1.0}, Case{ProbeFaultKind::kInf, inf, 1.0},
        Case{ProbeFaultKind::kZeroEnergy, 0.54, 0.0}, Case{ProbeFaultKind::kNegative, -0.54, 1.0},
        Case{ProbeFaultKind::kZeroAmplitude, 0.0, 1.0}, Case{ProbeFaultKind::kSpike, 0.54 * 1.6, 1.0}}) {
    SCOPED_TRACE(ToString(c.kind));
    ProbeFaultInjector f(Plan(c.kind, 1.0, 2));  // pulse 3 is 0.999 ms after the arming: not yet
    std::vector<oa::OaSample> s;
    const std::vector<ProbeFaultAction> a = Pulses(&f, 8, &s);
    for (int i = 0; i < 8; ++i) {
      const int k = i + 1;
      const bool hit = k == 4 || k == 5;
      EXPECT_EQ(a[i].injected, hit) << k;
      EXPECT_TRUE(a[i].send) << k;
      EXPECT_FALSE(a[i].send_twice) << k;
      EXPECT_EQ(s[i].seq, k) << k;
      if (!hit) {
        EXPECT_EQ(s[i].amplitude, 0.5 + 0.01 * k) << k;
        EXPECT_EQ(s[i].pulse_energy_uj, 1.0) << k;
      }
    }
    if (std::isnan(c.amplitude)) {
      EXPECT_TRUE(std::isnan(s[3].amplitude));
    } else {
      EXPECT_DOUBLE_EQ(s[3].amplitude, c.amplitude);
    }
    EXPECT_EQ(s[3].pulse_energy_uj, c.energy_uj);
    EXPECT_EQ(f.injected(), 2);
    EXPECT_EQ(f.first_injected_us(), kArmUs + 4 * kPulseUs);
  }
}

TEST(ProbeFaultTest, NegativeKeepsANegativeAmplitudeNegative) {
  ProbeFaultInjector f(Plan(ProbeFaultKind::kNegative, 0.0));
  f.OnCommand(true, 0);
  oa::OaSample s = Sample(0, -0.3);
  EXPECT_TRUE(f.Apply(0, &s).injected);
  EXPECT_EQ(s.amplitude, -0.3);
}

TEST(ProbeFaultTest, DuplicateSendsCountSamplesTwice) {
  ProbeFaultInjector f(Plan(ProbeFaultKind::kDuplicate, 1.0, 3));
  std::vector<oa::OaSample> s;
  std::vector<int> sends;
  for (const ProbeFaultAction& a : Pulses(&f, 9, &s)) sends.push_back((a.send ? 1 : 0) + (a.send_twice ? 1 : 0));
  EXPECT_EQ(sends, std::vector<int>({1, 1, 1, 2, 2, 2, 1, 1, 1}));
  for (int i = 0; i < 9; ++i) EXPECT_EQ(s[i].seq, i + 1);  // the same sample, not a new number
  EXPECT_EQ(f.injected(), 3);
}

TEST(ProbeFaultTest, GapWithholdsCountSamples) {
  ProbeFaultInjector f(Plan(ProbeFaultKind::kGap, 1.0, 2));
  std::vector<oa::OaSample> s;
  std::vector<bool> sent;
  for (const ProbeFaultAction& a : Pulses(&f, 7, &s)) sent.push_back(a.send);
  EXPECT_EQ(sent, std::vector<bool>({true, true, true, false, false, true, true}));
  EXPECT_EQ(f.injected(), 2);
  EXPECT_EQ(f.first_injected_us(), kArmUs + 4 * kPulseUs);
}

// "back": the counter runs 5 behind from at_ms on, for good; count only limits the samples counted.
TEST(ProbeFaultTest, BackShiftsTheCounterByFiveFromThenOn) {
  ProbeFaultInjector f(Plan(ProbeFaultKind::kBack, 1.0, 1));
  std::vector<oa::OaSample> s;
  const std::vector<ProbeFaultAction> a = Pulses(&f, 8, &s);
  std::vector<std::int64_t> seqs;
  for (const oa::OaSample& x : s) seqs.push_back(x.seq);
  EXPECT_EQ(seqs, std::vector<std::int64_t>({1, 2, 3, -1, 0, 1, 2, 3}));
  for (int i = 0; i < 8; ++i) {
    EXPECT_TRUE(a[i].send);
    EXPECT_EQ(a[i].injected, i == 3) << i;
    EXPECT_EQ(s[i].amplitude, 0.5 + 0.01 * (i + 1));  // nothing else altered
  }
  EXPECT_EQ(f.injected(), 1);
}

TEST(ProbeFaultTest, SilenceWithholdsEverySampleFromAtMsForGoodOrUntilItResumes) {
  {
    ProbeFaultInjector f(Plan(ProbeFaultKind::kSilence, 1.0, 1));
    std::vector<oa::OaSample> s;
    const std::vector<ProbeFaultAction> a = Pulses(&f, 30, &s);
    for (int i = 0; i < 30; ++i) {
      EXPECT_EQ(a[i].send, i < 3) << i;
      EXPECT_EQ(a[i].injected, i >= 3) << i;
    }
    EXPECT_EQ(f.first_injected_us(), kArmUs + 4 * kPulseUs);
    EXPECT_EQ(f.injected(), 0);  // count is not silence's
  }
  {
    ProbeFaultInjector f(Plan(ProbeFaultKind::kSilence, 1.0, 1, 2.0));  // back 3 ms after the arming
    std::vector<oa::OaSample> s;
    const std::vector<ProbeFaultAction> a = Pulses(&f, 14, &s);
    std::vector<bool> sent;
    for (const ProbeFaultAction& x : a) sent.push_back(x.send);
    // pulses 4..9 (1.332 .. 2.997 ms) silent, 10 (3.33 ms) on sent again
    EXPECT_EQ(sent, std::vector<bool>(
                        {true, true, true, false, false, false, false, false, false, true, true, true, true, true}));
    EXPECT_FALSE(a[9].injected);
  }
}

// --- In simulation: the fault table of the LCM test --------------------------------------------------------

constexpr double kTauMs = 20.0, kKappa = 0.553, kAimC = 40.0, kDurationMs = 100.0;  // the LCM test's site and shot

/// The LCM test's configs: the shipped one (2 ms OA timeout), or the relaxed one of its other tests.
engine::EngineConfig Config(bool shipped) {
  engine::EngineConfig c = io::LoadEngineConfigFile(RETHERM_PAPER_PID_TOML);
  if (!shipped) {
    c.supervisor.oa_timeout_ms = 20.0;
    c.supervisor.step_gap_max_ms = 50.0;
  }
  return c;
}

/// The loop's timings the table runs under: lock-step, and a transport with latency and jitter.
std::vector<sim::ShotSimulationOptions> Timings() {
  sim::ShotSimulationOptions lock_step;
  sim::ShotSimulationOptions late;
  late.sample_latency_us = 150.0;
  late.sample_jitter_us = 60.0;
  late.actuation_delay_us = 150.0;
  late.actuation_jitter_us = 60.0;
  late.timing_seed = 3;
  return {lock_step, late};
}

sim::ShotSimulationResult Shoot(const engine::EngineConfig& c, sim::ShotSimulationOptions o, const ProbeFaultPlan& plan,
                                double extra_ms_after = 0.0) {
  plant::ThermalSiteParams site;
  site.tau_ms = kTauMs;
  site.kappa_c_per_mw = kKappa;
  site.start_temperature_c = 20.0;
  plant::OaProbeParams probe;
  probe.grueneisen = c.calibration.grueneisen;
  probe.noise_c = 0.1;
  probe.seed = 5;
  engine::ShotRequest req;
  req.aim_c = kAimC;
  req.duration_ms = kDurationMs;
  o.probe_fault = plan;
  o.extra_ms_after = extra_ms_after;
  return sim::SimulateShot(c, site, probe, req, o);
}

constexpr int kFaultState = static_cast<int>(engine::EngineState::kFault);

/// The first step at or after `t_ms` (step_ms clock); size() if none.
size_t StepAtOrAfter(const sim::ShotSimulationResult& r, double t_ms) {
  size_t k = 0;
  while (k < r.step_ms.size() && r.step_ms[k] < t_ms) ++k;
  return k;
}

/// The fault latched at step `k` or `k + 1`, and the laser stays off from then on.
void ExpectOffInThisStepOrTheNext(const sim::ShotSimulationResult& r, size_t k) {
  ASSERT_LT(k, r.state.size());
  const size_t off = r.state[k] == kFaultState ? k : k + 1;
  ASSERT_LT(off, r.state.size()) << "the shot went on after step " << k << " at " << r.step_ms[k] << " ms";
  EXPECT_EQ(r.state[off], kFaultState) << "step " << k << " at " << r.step_ms[k] << " ms";
  for (size_t j = off; j < r.state.size(); ++j) {
    EXPECT_EQ(r.state[j], kFaultState) << j;
    EXPECT_EQ(r.power_mw[j], 0.0) << j;
  }
}

void ExpectInjectedAfterTheArming(const sim::ShotSimulationResult& r, const ProbeFaultPlan& plan, double h_ms) {
  ASSERT_TRUE(std::isfinite(r.probe_fault_armed_ms));
  ASSERT_TRUE(std::isfinite(r.probe_fault_first_ms));
  // The first pulse at or after at_ms (judged on whole microseconds).
  EXPECT_GE(r.probe_fault_first_ms - r.probe_fault_armed_ms, plan.at_ms - 1e-3);
  EXPECT_LT(r.probe_fault_first_ms - r.probe_fault_armed_ms, plan.at_ms + h_ms + 1e-3);
}

struct Faulting {
  const char* kind;
  double at_ms;
  int count;
  engine::Fault fault;
  const char* reason;
  int detected_by;  // the injected sample (0-based) whose arrival detects it
};

TEST(ProbeFaultSimulation, EachInvalidSampleFaultsWithItsKindAndTheLaserOffInItsStepOrTheNext) {
  const char* invalid = "invalid OA sample or value (non-finite, or pulse energy <= 0)";
  const Faulting table[] = {
      {"nan", 20.0, 1, engine::Fault::kNonFinite, invalid, 0},
      {"inf", 20.0, 1, engine::Fault::kNonFinite, invalid, 0},
      {"zero_energy", 20.0, 1, engine::Fault::kNonFinite, invalid, 0},
      {"negative", 20.0, 1, engine::Fault::kNonFinite, invalid, 0},
      {"back", 20.0, 1, engine::Fault::kOaSequence, "OA sequence number went from", 0},
      {"zero_amplitude", 30.0, 3, engine::Fault::kImplausibleSample, "impossible for tissue", 2},
  };
  const engine::EngineConfig c = Config(false);
  const double h_ms = c.ts_s * 1e3 / 3;
  for (const sim::ShotSimulationOptions& timing : Timings()) {
    for (const Faulting& t : table) {
      SCOPED_TRACE(std::string(t.kind) + ", sample latency " + std::to_string(timing.sample_latency_us) + " us");
      ProbeFaultPlan plan;
      ASSERT_TRUE(ParseProbeFaultKind(t.kind, &plan.kind));
      plan.at_ms = t.at_ms;
      plan.count = t.count;
      const sim::ShotSimulationResult r = Shoot(c, timing, plan, 10.0);  // 10 ms on after the fault: off for good
      EXPECT_EQ(r.record.fault, t.fault) << r.record.reason.data();
      EXPECT_NE(std::string(r.record.reason.data()).find(t.reason), std::string::npos) << r.record.reason.data();
      EXPECT_EQ(r.probe_fault_samples, t.count);
      ExpectInjectedAfterTheArming(r, plan, h_ms);
      ExpectOffInThisStepOrTheNext(r, StepAtOrAfter(r, r.probe_fault_first_ms + t.detected_by * h_ms));
    }
  }
}

TEST(ProbeFaultSimulation, ASilentProbeTimesOutWhateverThePhaseAndTheLaserStaysOffWhenItComesBack) {
  const engine::EngineConfig shipped = Config(true);
  const double h_ms = shipped.ts_s * 1e3 / 3;
  for (const sim::ShotSimulationOptions& timing : Timings()) {
    for (const double at_ms : {20.0, 20.33, 20.67}) {
      SCOPED_TRACE("at " + std::to_string(at_ms) + " ms, sample latency " + std::to_string(timing.sample_latency_us));
      const ProbeFaultPlan plan = Plan(ProbeFaultKind::kSilence, at_ms);
      const sim::ShotSimulationResult r = Shoot(shipped, timing, plan, 10.0);
      EXPECT_EQ(r.record.fault, engine::Fault::kOaTimeout) << r.record.reason.data();
      EXPECT_NE(std::string(r.record.reason.data()).find("no OA sample for"), std::string::npos);
      ExpectInjectedAfterTheArming(r, plan, h_ms);
      // The last sample fired one pulse before the first withheld; the engine, watching the timeout
      // between steps, turns the laser off then and its next step reports it: within the timeout and a period.
      const double last_ms = r.probe_fault_first_ms - h_ms;
      const size_t k = StepAtOrAfter(r, last_ms + shipped.supervisor.oa_timeout_ms);
      ExpectOffInThisStepOrTheNext(r, k);
      EXPECT_LE(r.step_ms[r.state[k] == kFaultState ? k : k + 1] - last_ms,
                shipped.supervisor.oa_timeout_ms + shipped.ts_s * 1e3 + 1e-6);
    }
    // The probe back 30 ms later, 60 ms simulated after the shot's end: samples again, the laser stays off.
    const ProbeFaultPlan back = Plan(ProbeFaultKind::kSilence, 20.0, 1, 30.0);
    const sim::ShotSimulationResult r = Shoot(Config(false), timing, back, 60.0);
    EXPECT_EQ(r.record.fault, engine::Fault::kOaTimeout) << r.record.reason.data();
    EXPECT_EQ(r.probe_fault_samples, 90);  // 30 ms of pulses withheld, then sent again
    ASSERT_GT(r.step_ms.back(), r.probe_fault_first_ms + 30.0 + 20.0);
    ExpectOffInThisStepOrTheNext(r, StepAtOrAfter(r, r.probe_fault_first_ms - h_ms + 20.0));
  }
}

TEST(ProbeFaultSimulation, LostDuplicatedAndSingleImpossibleSamplesDoNotFaultTheShot) {
  const Faulting table[] = {
      {"gap", 20.0, 1, engine::Fault::kNone, "", 0},       {"gap", 20.0, 2, engine::Fault::kNone, "", 0},
      {"duplicate", 20.0, 3, engine::Fault::kNone, "", 0}, {"zero_amplitude", 40.0, 1, engine::Fault::kNone, "", 0},
      {"spike", 40.0, 1, engine::Fault::kNone, "", 0},
  };
  const engine::EngineConfig c = Config(false);
  const double h_ms = c.ts_s * 1e3 / 3;
  for (const sim::ShotSimulationOptions& timing : Timings()) {
    for (const Faulting& t : table) {
      SCOPED_TRACE(std::string(t.kind) + " x" + std::to_string(t.count) + ", sample latency " +
                   std::to_string(timing.sample_latency_us) + " us");
      ProbeFaultPlan plan;
      ASSERT_TRUE(ParseProbeFaultKind(t.kind, &plan.kind));
      plan.at_ms = t.at_ms;
      plan.count = t.count;
      const sim::ShotSimulationResult r = Shoot(c, timing, plan);
      EXPECT_EQ(r.record.fault, engine::Fault::kNone) << r.record.reason.data();
      EXPECT_EQ(r.state.back(), static_cast<int>(engine::EngineState::kDone));
      EXPECT_EQ(r.probe_fault_samples, t.count);
      ExpectInjectedAfterTheArming(r, plan, h_ms);
      // One impossible sample does not steer the laser (the LCM test's bound: < 5 mW per step for 5 ms).
      const size_t k = StepAtOrAfter(r, r.probe_fault_first_ms);
      for (size_t j = k; j < k + 5 && j + 1 < r.power_mw.size(); ++j) {
        EXPECT_LT(std::fabs(r.power_mw[j + 1] - r.power_mw[j]), 5.0) << j;
      }
    }
  }
}

TEST(ProbeFaultSimulation, ArmsAtTheFirstCommandTheLaserAppliesInControlling) {
  sim::ShotSimulationOptions o;
  o.actuation_delay_us = 250.0;  // no jitter: the loop start step's command applies 250 us after it
  const sim::ShotSimulationResult r = Shoot(Config(false), o, Plan(ProbeFaultKind::kDuplicate, 10.0));
  EXPECT_NEAR(r.probe_fault_armed_ms, 0.25, 1e-9);  // on the step_ms clock: from the loop start step
  EXPECT_GE(r.probe_fault_first_ms, 10.25 - 1e-3);
  EXPECT_EQ(r.probe_fault_samples, 1);
}

/// Bit for bit (NaN equal to NaN).
bool Same(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

TEST(ProbeFaultSimulation, NoPlanLeavesTheShotUnchanged) {
  const engine::EngineConfig c = Config(false);
  for (const sim::ShotSimulationOptions& timing : Timings()) {
    ProbeFaultPlan none;  // kind none: the other fields do nothing
    none.at_ms = 0.0;
    none.count = 50;
    none.resume_ms = 3.0;
    const sim::ShotSimulationResult a = Shoot(c, timing, ProbeFaultPlan{});
    const sim::ShotSimulationResult b = Shoot(c, timing, none);
    EXPECT_TRUE(Same(a.true_temperature_c, b.true_temperature_c));
    EXPECT_TRUE(Same(a.measured_temperature_c, b.measured_temperature_c));
    EXPECT_TRUE(Same(a.power_mw, b.power_mw));
    EXPECT_TRUE(Same(a.dead_time_us, b.dead_time_us));
    EXPECT_TRUE(Same(a.step_ms, b.step_ms));
    EXPECT_EQ(a.state, b.state);
    EXPECT_EQ(a.lost_pulses, b.lost_pulses);
    EXPECT_TRUE(std::isnan(a.probe_fault_first_ms));
    EXPECT_TRUE(std::isfinite(a.probe_fault_armed_ms));  // armed, but nothing to inject
    EXPECT_EQ(a.probe_fault_samples, 0);
  }
}

TEST(ProbeFaultSimulation, ABadPlanIsRefusedNamingTheField) {
  const engine::EngineConfig c = Config(false);
  auto message = [&](const ProbeFaultPlan& p) {
    try {
      (void)Shoot(c, {}, p);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message(Plan(ProbeFaultKind::kNan, 20.0, 0)),
            "options.probe_fault.count = 0 is invalid: must be in [1, 1000000]");
  EXPECT_EQ(message(Plan(ProbeFaultKind::kNan, -1.0)),
            "options.probe_fault.at_ms = -1 is invalid: must be in [0, 1000000]");
  EXPECT_EQ(message(Plan(ProbeFaultKind::kSilence, 20.0, 1, std::nan(""))),
            "options.probe_fault.resume_ms = nan is invalid: must be a finite number");
  EXPECT_EQ(message(Plan(static_cast<ProbeFaultKind>(42), 20.0)),
            "options.probe_fault.kind = 42 is invalid: must be one of none, silence, nan, inf, zero_energy, negative, "
            "zero_amplitude, spike, duplicate, back, gap");
}

}  // namespace
}  // namespace retherm::plant
