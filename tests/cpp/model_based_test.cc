// Tests of the model-based controller (cpp/include/retherm/control/model_based.h)
// alone and inside the engine: estimation on noise-free data, the power
// limit, the fallback to the PID on an out-of-band site and on a lying probe,
// the bumpless PID preset, and its [model_based] config section.

#include "retherm/control/model_based.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "retherm/control/pid.h"
#include "retherm/engine/engine.h"
#include "retherm/engine/engine_config.h"
#include "retherm/io/config_toml.h"
#include "retherm/sim/shot_simulation.h"

namespace retherm::control {
namespace {

using ::testing::HasSubstr;

// The exact 1 kHz model the engine sees: 3 samples per period, command held.
struct Site {
  double tau_ms, kappa;
  double x = 0.0;
  double Period(double u_mw, double noise_c, std::mt19937_64* rng) {
    std::normal_distribution<double> n(0.0, 1.0);
    double sum = 0.0;
    const double a = std::exp(-1.0 / (3.0 * tau_ms));
    for (int m = 0; m < 3; ++m) {
      x = a * x + (1.0 - a) * kappa * u_mw;
      sum += x + (noise_c > 0.0 ? noise_c * n(*rng) : 0.0);
    }
    return sum / 3.0;
  }
};

// Runs `steps` closed-loop steps; returns the highest command.
double RunShot(ModelBasedController* c, Site* site, double rise_c, int steps, double noise_c, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  c->Begin(rise_c);
  double y = 0.0, u_max = 0.0;
  for (int k = 0; k < steps; ++k) {
    const ModelBasedOutput o = c->Step(y);
    u_max = std::max(u_max, o.u_mw);
    y = site->Period(o.u_mw, noise_c, &rng);
  }
  return u_max;
}

TEST(ModelBased, EstimationConvergesOnNoiseFreeDataToTheTrueSite) {
  ModelBasedConfig cfg;
  ModelBasedController c(cfg);
  for (const auto& [tau, kappa] : {std::pair{22.0, 0.837}, {9.0, 0.45}, {70.0, 1.6}}) {
    Site site{tau, kappa};
    RunShot(&c, &site, 20.0, 150, 0.0, 1);
    ASSERT_EQ(c.verdict(), ModelBasedVerdict::kExplained);
    int best = 0;
    for (int i = 1; i < c.candidates(); ++i) {
      if (c.candidate_cost(i) < c.candidate_cost(best)) best = i;
    }
    // The best tau of the log grid is a neighbour of the truth (grid ratio ~4 %),
    // and its least-squares kappa within 2 %; the hold is offset-free.
    const double ratio =
        std::pow(cfg.tau_max_ms * (1 + cfg.margin_rel) * (1 + cfg.margin_rel) / cfg.tau_min_ms, 1.0 / (cfg.n_tau - 1));
    EXPECT_LT(std::fabs(std::log(c.candidate_tau_ms(best) / tau)), 2.0 * std::log(ratio)) << tau;
    EXPECT_NEAR(c.candidate_kappa_c_per_mw(best), kappa, 0.02 * kappa) << tau;
    EXPECT_NEAR(c.last().kappa_c_per_mw, kappa, 0.05 * kappa) << tau;
    EXPECT_NEAR(site.x, 20.0, 0.05) << tau;
  }
}

TEST(ModelBased, NeverCommandsOutsideZeroToTheLimit) {
  ModelBasedConfig cfg;
  cfg.power_max_mw = 80.0;
  ModelBasedController c(cfg);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> tau(5.0, 100.0), kappa(0.2, 2.5), rise(5.0, 35.0);
  for (int shot = 0; shot < 40; ++shot) {
    Site site{tau(rng), kappa(rng)};
    const double u_max = RunShot(&c, &site, rise(rng), 120, 1.0, shot + 1);
    EXPECT_LE(u_max, 80.0);
  }
  // Measurements that make no sense: still within [0, limit], and 0 once given up.
  c.Begin(10.0);
  std::uniform_real_distribution<double> junk(-1e3, 1e3);
  for (int k = 0; k < 200; ++k) {
    const ModelBasedOutput o = c.Step(junk(rng));
    EXPECT_GE(o.u_mw, 0.0);
    EXPECT_LE(o.u_mw, 80.0);
    if (!o.explained) {
      EXPECT_EQ(o.u_mw, 0.0);
    }
  }
  EXPECT_NE(c.verdict(), ModelBasedVerdict::kExplained);
  c.Begin(10.0);
  const ModelBasedOutput o = c.Step(std::nan(""));
  EXPECT_FALSE(o.explained);
  EXPECT_EQ(o.u_mw, 0.0);
  EXPECT_EQ(c.verdict(), ModelBasedVerdict::kNonFinite);
}

engine::EngineConfig ModelBasedEngine() {
  engine::EngineConfig c = engine::EngineConfig::Paper();
  c.controller_type = engine::ControllerType::kModelBased;
  c.Validate();
  return c;
}

sim::ShotSimulationResult Shoot(const engine::EngineConfig& cfg, double tau, double kappa, double aim, double noise,
                                std::uint64_t seed, const sim::ShotSimulationOptions& opt = {}) {
  plant::ThermalSiteParams site;
  site.tau_ms = tau;
  site.kappa_c_per_mw = kappa;
  plant::OaProbeParams probe;
  probe.grueneisen = cfg.calibration.grueneisen;
  probe.noise_c = noise;
  probe.seed = seed;
  engine::ShotRequest req;
  req.aim_c = aim;
  req.duration_ms = 200.0;
  return sim::SimulateShot(cfg, site, probe, req, opt);
}

TEST(ModelBased, RunsInBandSitesWithoutFallbackOrFaultAndWithinTheLimit) {
  const engine::EngineConfig cfg = ModelBasedEngine();
  sim::ShotSimulationOptions opt;
  opt.calibration_noise_free = true;
  int seed = 1;
  for (const auto& [tau, kappa] :
       {std::pair{7.27, 0.33}, {7.27, 0.686}, {22.0, 0.837}, {77.65, 1.506}, {77.65, 1.86}, {40.0, 1.05}}) {
    for (double aim : {30.0, 50.0}) {
      const sim::ShotSimulationResult r = Shoot(cfg, tau, kappa, aim, 0.5, seed++, opt);
      EXPECT_EQ(r.record.fault, engine::Fault::kNone);
      EXPECT_EQ(r.record.controller_used, engine::ControllerUsed::kModelBased) << r.record.controller_reason.data();
      EXPECT_TRUE(std::isnan(r.record.fallback_ms));
      for (double p : r.power_mw) EXPECT_LE(p, cfg.limits.power_max_mw);
      const double peak = *std::max_element(r.true_temperature_c.begin(), r.true_temperature_c.end());
      EXPECT_LT(peak - aim, 0.05 * (aim - 20.0) + 0.5) << tau << " " << kappa << " " << aim;
    }
  }
}

TEST(ModelBased, FallsBackToThePidOnASiteOutsideTheBand) {
  const engine::EngineConfig cfg = ModelBasedEngine();
  // At tau 22 ms the band's kappa is 0.74 +- 0.2, widened by 15 %: at most 1.08.
  const sim::ShotSimulationResult r = Shoot(cfg, 22.0, 2.0, 40.0, 0.5, 3);
  EXPECT_EQ(r.record.controller_used, engine::ControllerUsed::kModelBasedThenPid);
  EXPECT_THAT(std::string(r.record.controller_reason.data()), HasSubstr("no_candidate"));
  EXPECT_GT(r.record.fallback_ms, 0.0);
  EXPECT_LT(r.record.fallback_ms, 10.0);
  EXPECT_EQ(r.record.fault, engine::Fault::kNone);
  for (double p : r.power_mw) EXPECT_LE(p, cfg.limits.power_max_mw);
}

TEST(ModelBased, FallsBackToThePidOnALyingProbe) {
  const engine::EngineConfig cfg = ModelBasedEngine();
  sim::ShotSimulationOptions opt;
  opt.probe_gain = 0.4;  // the probe reports 40 % of the true rise: slower than any site of the band
  const sim::ShotSimulationResult r = Shoot(cfg, 22.0, 0.837, 40.0, 0.5, 4, opt);
  EXPECT_EQ(r.record.controller_used, engine::ControllerUsed::kModelBasedThenPid);
  EXPECT_THAT(std::string(r.record.controller_reason.data()), HasSubstr("fallback to the PID"));
  EXPECT_GT(r.record.fallback_ms, 0.0);
}

TEST(ModelBased, RejectsInvalidParametersNamingTheField) {
  ModelBasedConfig c;
  c.noise_c = 0.0;
  EXPECT_THAT([&] { c.Validate(); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("model_based.noise_c = 0 is invalid")));
  c = ModelBasedConfig{};
  c.noise_max_c = 0.1;
  EXPECT_THAT([&] { c.Validate(); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("model_based.noise_max_c = 0.1")));
  c = ModelBasedConfig{};
  c.intercept_c_per_mw = 5.0;  // the band leaves [kappa_min, kappa_max]
  EXPECT_THROW(c.Validate(), std::invalid_argument);
}

TEST(Pid, PresetMakesTheNextStepReturnTheGivenCommand) {
  for (IntegratorForm f :
       {IntegratorForm::kTrapezoidal, IntegratorForm::kForwardEuler, IntegratorForm::kBackwardEuler}) {
    PidConfig pc;
    pc.kp_mw_per_c = 2.0673;
    pc.ti_s = 0.0055;
    pc.td_s = -0.0005;
    pc.integrator = f;
    Pid pid(pc);
    (void)pid.Step(3.0);
    pid.Preset(42.5, 1.25);
    EXPECT_NEAR(pid.Step(1.25).u_mw, 42.5, 1e-12);
  }
}

TEST(ModelBasedConfigToml, ParsesRoundTripsAndChecks) {
  engine::EngineConfig c = ModelBasedEngine();
  c.model_based.n_tau = 48;
  c.model_based.noise_c = 0.4;
  c.Validate();
  const std::string text = io::ToToml(c);
  EXPECT_THAT(text, HasSubstr("type = \"model_based\""));
  const engine::EngineConfig back = io::ParseEngineConfig(text, "mb.toml");
  EXPECT_EQ(back.controller_type, engine::ControllerType::kModelBased);
  EXPECT_EQ(back.model_based.n_tau, 48);
  EXPECT_EQ(back.model_based.noise_c, 0.4);
  EXPECT_THAT(io::Describe(back), HasSubstr("model_based"));

  std::string bad = text;
  bad.replace(bad.find("noise_c = 0.4"), 13, "noise_c = -1.0");
  EXPECT_THAT([&] { (void)io::ParseEngineConfig(bad, "mb.toml"); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("model_based.noise_c = -1 is invalid")));
  std::string missing = text;
  missing.erase(missing.find("[model_based]"));
  EXPECT_THAT([&] { (void)io::ParseEngineConfig(missing, "mb.toml"); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("missing section [model_based]")));
  std::string pid_with_mb = text;
  pid_with_mb.replace(pid_with_mb.find("\"model_based\""), 13, "\"pid\"");
  EXPECT_THAT([&] { (void)io::ParseEngineConfig(pid_with_mb, "mb.toml"); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("[model_based] is given")));
}

}  // namespace
}  // namespace retherm::control
