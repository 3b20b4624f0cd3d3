// retherm-plant: one simulated irradiation site over LCM, standing in for
// the eye, the treatment laser (AOM and watchdog) and the OA probe.
//
// A receive thread takes AOM commands (stamped on arrival, aom_receiver.h)
// into a lock-free queue; the main thread fires the probe at 3 kHz on
// absolute deadlines, integrates the site exactly up to each pulse with the
// commands in between (plant_cycle.h), and publishes each OA sample. This
// file only wires them: options, set-up, run, report.

#include <CLI/CLI.hpp>
#include <array>
#include <cstdio>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "aom_receiver.h"
#include "app_main.h"
#include "channels.h"
#include "lcm_decode.h"
#include "lcm_session.h"
#include "option_checks.h"
#include "plant_cycle.h"
#include "plant_queues.h"
#include "probe_fault.h"
#include "realtime.h"
#include "retherm/oa_sample_t.hpp"
#include "retherm/plant/site_plant.h"

namespace retherm::apps {
namespace {

struct PlantOptions {
  plant::ThermalSiteParams site;
  plant::LaserParams laser;
  plant::OaProbeParams probe;
  std::string url = kDefaultLcmUrl;
  double rate_hz = 3000.0;
  double run_s = 0.0;
  bool no_realtime = false;
  std::int64_t drop_every = 0;
  std::string inject = "none";
  ProbeFaultPlan fault;
};

/// A model option: a field of the core's parameters, which validates it and
/// gives its range (its message names `field`: "site.tau_ms = 0 is invalid:
/// must be in [0.1, 10000]").
struct ModelOption {
  const char* name;
  const char* field;
  double* value;
  const char* help;
};

std::vector<ModelOption> ModelOptions(PlantOptions* o) {
  return {
      {"--tau-ms", "site.tau_ms", &o->site.tau_ms, "thermal time constant, ms"},
      {"--kappa", "site.kappa_c_per_mw", &o->site.kappa_c_per_mw, "static gain, degC per mW"},
      {"--room-c", "site.start_temperature_c", &o->site.start_temperature_c, "start (room) temperature, degC"},
      {"--noise-c", "probe.noise_c", &o->probe.noise_c, "OA measurement noise, degC equivalent (std)"},
      {"--energy-jitter", "probe.energy_jitter_rel", &o->probe.energy_jitter_rel,
       "relative std of the probe pulse energy"},
      {"--pulse-energy-uj", "probe.pulse_energy_uj", &o->probe.pulse_energy_uj, "nominal probe pulse energy, uJ"},
      {"--site-scale", "probe.site_scale", &o->probe.site_scale, "OA amplitude per uJ per unit Grueneisen coefficient"},
      {"--aom-full-mw", "aom.power_full_drive_mw", &o->laser.aom.power_full_drive_mw,
       "laser power at full AOM drive, mW"},
      {"--watchdog-ms", "laser.watchdog_ms", &o->laser.watchdog_ms,
       "laser off after this long without an AOM command, ms"},
  };
}

void AddPlantModelOptions(CLI::App& app, PlantOptions* o) {
  for (const ModelOption& m : ModelOptions(o)) {
    app.add_option(m.name, *m.value, m.help)->check(Finite())->capture_default_str();
  }
  app.add_option("--seed", o->probe.seed, "noise seed")->check(UnsignedInteger())->capture_default_str();
  app.add_option("--rate-hz", o->rate_hz, "OA probe pulse rate, Hz")
      ->check(FiniteRange(100.0, 20000.0))
      ->capture_default_str();
}

/// The core's refusal of a model parameter, with the option that set it
/// ("--tau-ms: site.tau_ms = 0 is invalid: ...").
std::string ModelError(PlantOptions* o, const std::string& what) {
  for (const ModelOption& m : ModelOptions(o)) {
    if (what.rfind(std::string(m.field) + " ", 0) == 0) return std::string(m.name) + ": " + what;
  }
  return what;
}

void AddTestOptions(CLI::App& app, PlantOptions* o) {
  app.add_option("--drop-every", o->drop_every,
                 "fire but do not publish every N-th probe pulse (the last of each N), to test lost samples; 0: none")
      ->check(CLI::Range(static_cast<std::int64_t>(0), static_cast<std::int64_t>(1) << 40));
  app.add_option("--inject", o->inject,
                 std::string("inject a probe fault during the shot, for safety tests: ") + ProbeFaultKindNames())
      ->capture_default_str();
  app.add_option("--inject-at-ms", o->fault.at_ms, "when, after the loop start (first CONTROLLING command), ms")
      ->check(FiniteRange(0.0, 1e6))
      ->capture_default_str();
  app.add_option("--inject-count", o->fault.count, "samples affected (not for silence)")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  app.add_option("--inject-resume-ms", o->fault.resume_ms, "silence: the probe comes back after this long (0: never)")
      ->check(FiniteRange(0.0, 1e6));
}

std::optional<int> ParseOptions(int argc, char** argv, PlantOptions* o) {
  CLI::App app{
      "retherm-plant: a simulated retinal site, treatment laser and OA probe. Integrates\n"
      "tau d(dT)/dt = -dT + kappa P exactly, drives it with the AOM commands of RETHERM_AOM_COMMAND\n"
      "(laser off after --watchdog-ms without one) and publishes OA samples on RETHERM_OA_SAMPLE.\n"
      "Exit status: 0 after Ctrl-C/SIGTERM or --run-s, 1 on a runtime error, 2 on bad usage."};
  AddPlantModelOptions(app, o);
  app.add_option("--lcm-url", o->url, "LCM URL (udpm on 239.255.x.y with ttl=0 only)")
      ->check(AllowedLcmUrl())
      ->capture_default_str();
  app.add_option("--run-s", o->run_s, "stop by itself after this many seconds (0: run until signalled)")
      ->check(FiniteRange(0.0, 1e7));
  app.add_flag("--no-realtime", o->no_realtime, "do not ask for SCHED_FIFO");
  AddTestOptions(app, o);
  if (const std::optional<int> rc = ParseCommandLine(app, argc, argv)) return rc;
  if (!ParseProbeFaultKind(o->inject, &o->fault.kind)) {
    std::fprintf(stderr, "retherm-plant: --inject %s is not one of: none, %s\n", o->inject.c_str(),
                 ProbeFaultKindNames());
    return 2;
  }
  return std::nullopt;
}

/// Fires the probe every period on absolute deadlines until `g_stop` (or
/// --run-s, which sets it); returns the pulse latency (wake-up lateness).
std::unique_ptr<LatencyStats> RunProbe(const PlantOptions& o, AomQueue* queue, PlantCycle* cycle,
                                       const plant::SitePlant& plant, lcm::LCM* lcm) {
  auto stats = std::make_unique<LatencyStats>();
  const std::int64_t period_ns = std::llround(1e9 / o.rate_hz);
  const std::int64_t start_ns = MonotonicNs();
  const std::int64_t stop_ns = o.run_s > 0 ? start_ns + static_cast<std::int64_t>(o.run_s * 1e9) : 0;
  std::int64_t next_ns = start_ns + period_ns;
  std::int64_t watchdog_reported = 0;
  std::array<uint8_t, 128> buf{};
  retherm::oa_sample_t msg{};
  const std::string oa_channel = kOaSampleChannel;  // built once: no allocation per pulse
  while (!g_stop.load()) {
    SleepUntilNs(next_ns);
    const std::int64_t now_ns = MonotonicNs();
    stats->Add(now_ns - next_ns);
    if (now_ns - next_ns > period_ns) next_ns += (now_ns - next_ns) / period_ns * period_ns;
    const std::int64_t now_us = now_ns / 1000;
    AomEvent e;
    while (queue->Pop(&e)) {
      if (cycle->Apply(e, now_us)) {
        std::printf("retherm-plant: AOM commands from two sources (%lld); laser held off while both are active\n",
                    static_cast<long long>(e.source_id));
        std::fflush(stdout);
      }
    }
    const int sends = cycle->Fire(now_us, &msg);
    const int n = msg.encode(buf.data(), 0, static_cast<int>(buf.size()));
    for (int i = 0; n > 0 && i < sends; ++i) lcm->publish(oa_channel, buf.data(), static_cast<unsigned int>(n));
    if (plant.watchdog_trips() > watchdog_reported) {
      watchdog_reported = plant.watchdog_trips();
      std::printf("retherm-plant: watchdog: no AOM command for %.3g ms, laser off at %lld us\n", o.laser.watchdog_ms,
                  static_cast<long long>(plant.last_watchdog_trip_us()));
      std::fflush(stdout);
    }
    next_ns += period_ns;
    if (stop_ns && now_ns >= stop_ns) g_stop.store(true);
  }
  return stats;
}

void Report(const PlantOptions& o, const PlantCycle& cycle, const plant::SitePlant& plant, const AomReceiver& rx,
            const LatencyStats& stats) {
  const ProbeFaultInjector& injector = cycle.injector();
  if (o.fault.kind != ProbeFaultKind::kNone) {
    std::printf("retherm-plant: injected %s: armed at %lld us, first injected sample at %lld us, %d samples\n",
                o.inject.c_str(), static_cast<long long>(injector.armed_us()),
                static_cast<long long>(injector.first_injected_us()), injector.injected());
  }
  if (cycle.dropped_pulses() > 0) {
    std::printf("retherm-plant: %lld probe pulses not published (--drop-every %lld)\n",
                static_cast<long long>(cycle.dropped_pulses()), static_cast<long long>(o.drop_every));
  }
  if (rx.undecodable.load() > 0) {
    std::printf("retherm-plant: %lld messages on %s did not decode (dropped)\n",
                static_cast<long long>(rx.undecodable.load()), kAomCommandChannel);
  }
  std::printf(
      "retherm-plant: stopped after %lld OA pulses, %lld AOM commands, %lld watchdog trips, "
      "%lld command-source conflicts; "
      "max temperature %.2f degC; pulse latency p50 %.0f us, p99 %.0f us; "
      "AOM command age when applied (engine publication -> laser) p50 %.0f us, p99 %.0f us, max %.0f us\n",
      static_cast<long long>(cycle.pulses()), static_cast<long long>(rx.received.load()),
      static_cast<long long>(plant.watchdog_trips()), static_cast<long long>(cycle.arbiter().conflicts()),
      cycle.max_temperature_c(), stats.QuantileUs(0.5), stats.QuantileUs(0.99), rx.transit.QuantileUs(0.5),
      rx.transit.QuantileUs(0.99), rx.transit.max_us());
}

int Run(int argc, char** argv) {
  PlantOptions opt;
  if (const std::optional<int> rc = ParseOptions(argc, argv, &opt)) return *rc;
  std::unique_ptr<plant::SitePlant> plant_model;
  try {
    plant_model = std::make_unique<plant::SitePlant>(opt.site, opt.laser, opt.probe);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "retherm-plant: %s\n", ModelError(&opt, e.what()).c_str());
    return 2;
  }
  int exit_code = 0;
  const std::unique_ptr<lcm::LCM> lcm = OpenLcm(opt.url, "retherm-plant", &exit_code);
  if (!lcm) return exit_code;
  InstallStopSignals();

  auto queue = std::make_unique<AomQueue>();
  AomReceiver rx(queue.get());
  // The AOM command path is real-time too: LCM's udpm reader thread, started
  // at the first subscribe, and the receive thread inherit this priority.
  if (!opt.no_realtime) (void)MakeRealtime(69, false);
  SubscribeRaw<AomReceiver, &AomReceiver::OnAom>(*lcm, kAomCommandChannel, &rx);
  std::thread receive([&] { HandleUntilStopped(*lcm, g_stop, &rx.undecodable); });

  const RealtimeStatus rt =
      opt.no_realtime ? RealtimeStatus{false, false, "NOT real-time: --no-realtime given"} : MakeRealtime(70, false);
  std::printf(
      "retherm-plant: site tau %.3g ms, kappa %.3g degC/mW, room %.3g degC, noise %.3g degC, %.0f Hz probe, "
      "watchdog %.3g ms; %s; LCM %s\n",
      opt.site.tau_ms, opt.site.kappa_c_per_mw, opt.site.start_temperature_c, opt.probe.noise_c, opt.rate_hz,
      opt.laser.watchdog_ms, rt.message.c_str(), opt.url.c_str());
  std::fflush(stdout);
  PlantCycle cycle(plant_model.get(), opt.fault, static_cast<std::int64_t>(opt.laser.watchdog_ms * 1e3),
                   opt.drop_every);
  const std::unique_ptr<LatencyStats> stats = RunProbe(opt, queue.get(), &cycle, *plant_model, lcm.get());
  receive.join();
  Report(opt, cycle, *plant_model, rx, *stats);
  return 0;
}

}  // namespace
}  // namespace retherm::apps

int main(int argc, char** argv) { return retherm::apps::GuardedMain("retherm-plant", retherm::apps::Run, argc, argv); }
