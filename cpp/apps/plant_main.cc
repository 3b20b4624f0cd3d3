// retherm-plant: one simulated irradiation site over LCM, standing in for
// the eye, the treatment laser (AOM and watchdog) and the OA probe.
//
// A receive thread takes AOM commands (stamped on arrival) into a lock-free
// queue; the main thread fires the probe at 3 kHz on absolute deadlines,
// integrates the site exactly up to each pulse with the commands in between,
// and publishes each OA sample.

#include <csignal>
#include <cstdio>
#include <thread>

#include <CLI/CLI.hpp>
#include <lcm/lcm-cpp.hpp>

#include "app_main.h"
#include "channels.h"
#include "lcm_decode.h"
#include "lcm_session.h"
#include "probe_fault.h"
#include "realtime.h"
#include "retherm/aom_command_t.hpp"
#include "retherm/oa_sample_t.hpp"
#include "retherm/plant/site_plant.h"
#include "spsc_queue.h"

namespace retherm::apps {
namespace {

struct AomEvent {
  std::int64_t t_us = 0;
  double drive_level = 0.0;
  std::int64_t source_id = 0;
  std::int8_t state = 0;  // the engine's state (aom_command_t STATE_*)
};

/// Like a laser bridge that serves one engine: it follows one command source
/// at a time. While commands of a second source arrive within the watchdog
/// time of the first's, the laser is held off (both are "active"); a source
/// may take over once the other has been silent for the watchdog time.
class SourceArbiter {
 public:
  explicit SourceArbiter(std::int64_t watchdog_us) : watchdog_us_(watchdog_us) {}

  /// Whether a command of `source_id` at `t_us` may drive the laser.
  bool Accept(std::int64_t source_id, std::int64_t t_us) {
    if (owner_ == 0 || t_us - owner_last_us_ > watchdog_us_) {  // free, or its owner went silent
      if (owner_ != source_id && other_ == source_id) other_ = 0;
      owner_ = source_id;
    }
    if (source_id == owner_) {
      owner_last_us_ = t_us;
    } else {
      if (other_ != source_id) ++conflicts;
      other_ = source_id;
      other_last_us_ = t_us;
    }
    return other_ == 0 || t_us - other_last_us_ > watchdog_us_;
  }

  std::int64_t conflicts = 0;

 private:
  std::int64_t watchdog_us_;
  std::int64_t owner_ = 0, owner_last_us_ = 0;
  std::int64_t other_ = 0, other_last_us_ = 0;
};

class CommandReceiver {
 public:
  explicit CommandReceiver(SpscQueue<AomEvent, 1024>* q) : q_(q) {}
  /// Decodes without trusting the sender (lcm_decode.h): a message that
  /// does not decode is counted and dropped.
  void OnAom(const lcm::ReceiveBuffer* rbuf) {
    retherm::aom_command_t decoded{};
    if (!Decode(rbuf, &decoded)) {
      ++undecodable;
      return;
    }
    const retherm::aom_command_t* msg = &decoded;
    AomEvent e{MonotonicUs(), msg->drive_level, msg->source_id, msg->state};
    // Same host, same CLOCK_MONOTONIC; a stamp further than 1 s off is not comparable (and cannot overflow).
    if (msg->utime > e.t_us - 1000000 && msg->utime < e.t_us + 1000000) transit.Add((e.t_us - msg->utime) * 1000);
    if (!q_->Push(e)) ++overflow;
    ++received;
  }
  std::atomic<std::int64_t> received{0}, overflow{0}, undecodable{0};
  // Age of each AOM command when the laser applies it (at its receipt: the
  // site is integrated exactly from that instant): engine publication to
  // receipt on the same CLOCK_MONOTONIC. Read after the receive thread ends.
  LatencyStats transit;

 private:
  SpscQueue<AomEvent, 1024>* q_;
};

int Run(int argc, char** argv) {
  CLI::App app{
      "retherm-plant: a simulated retinal site, treatment laser and OA probe. Integrates\n"
      "tau d(dT)/dt = -dT + kappa P exactly, drives it with the AOM commands of RETHERM_AOM_COMMAND\n"
      "(laser off after --watchdog-ms without one) and publishes OA samples on RETHERM_OA_SAMPLE.\n"
      "Exit status: 0 after Ctrl-C/SIGTERM or --run-s, 1 on a runtime error, 2 on bad usage."};
  plant::ThermalSiteParams site;
  plant::LaserParams laser;
  plant::OaProbeParams probe;
  std::string url = kDefaultLcmUrl;
  double rate_hz = 3000.0, run_s = 0.0;
  bool no_realtime = false;
  std::uint64_t seed = 1;
  app.add_option("--tau-ms", site.tau_ms, "thermal time constant, ms")->capture_default_str();
  app.add_option("--kappa", site.kappa_c_per_mw, "static gain, degC per mW")->capture_default_str();
  app.add_option("--room-c", site.start_temperature_c, "start (room) temperature, degC")->capture_default_str();
  app.add_option("--noise-c", probe.noise_c, "OA measurement noise, degC equivalent (std)")->capture_default_str();
  app.add_option("--energy-jitter", probe.energy_jitter_rel, "relative std of the probe pulse energy")
      ->capture_default_str();
  app.add_option("--pulse-energy-uj", probe.pulse_energy_uj, "nominal probe pulse energy, uJ")->capture_default_str();
  app.add_option("--site-scale", probe.site_scale, "OA amplitude per uJ per unit Grueneisen coefficient")
      ->capture_default_str();
  app.add_option("--seed", seed, "noise seed")->capture_default_str();
  app.add_option("--aom-full-mw", laser.aom.power_full_drive_mw, "laser power at full AOM drive, mW")
      ->capture_default_str();
  app.add_option("--watchdog-ms", laser.watchdog_ms, "laser off after this long without an AOM command, ms")
      ->capture_default_str();
  app.add_option("--rate-hz", rate_hz, "OA probe pulse rate, Hz")->check(CLI::Range(100.0, 20000.0))->capture_default_str();
  app.add_option("--lcm-url", url, "LCM URL (udpm on 239.255.x.y with ttl=0 only)")->capture_default_str();
  app.add_option("--run-s", run_s, "stop by itself after this many seconds (0: run until signalled)")
      ->check(CLI::Range(0.0, 1e7));
  app.add_flag("--no-realtime", no_realtime, "do not ask for SCHED_FIFO");
  std::int64_t drop_every = 0;
  app.add_option("--drop-every", drop_every,
                 "fire but do not publish every N-th probe pulse (the last of each N), to test lost samples; 0: none")
      ->check(CLI::Range(static_cast<std::int64_t>(0), static_cast<std::int64_t>(1) << 40));
  std::string inject = "none";
  ProbeFaultPlan fault;
  app.add_option("--inject", inject,
                 std::string("inject a probe fault during the shot, for safety tests: ") + ProbeFaultKindNames())
      ->capture_default_str();
  app.add_option("--inject-at-ms", fault.at_ms, "when, after the loop start (first CONTROLLING command), ms")
      ->check(CLI::Range(0.0, 1e6))
      ->capture_default_str();
  app.add_option("--inject-count", fault.count, "samples affected (not for silence)")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  app.add_option("--inject-resume-ms", fault.resume_ms, "silence: the probe comes back after this long (0: never)")
      ->check(CLI::Range(0.0, 1e6));
  if (const std::optional<int> rc = ParseCommandLine(app, argc, argv)) return *rc;
  if (!ParseProbeFaultKind(inject, &fault.kind)) {
    std::fprintf(stderr, "retherm-plant: --inject %s is not one of: none, %s\n", inject.c_str(),
                 ProbeFaultKindNames());
    return 2;
  }
  ProbeFaultInjector injector(fault);
  probe.seed = seed;
  std::unique_ptr<plant::SitePlant> plant_model;
  try {
    plant_model = std::make_unique<plant::SitePlant>(site, laser, probe);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "retherm-plant: %s\n", e.what());
    return 2;
  }
  int exit_code = 0;
  const std::unique_ptr<lcm::LCM> lcm_owner = OpenLcm(url, "retherm-plant", &exit_code);
  if (!lcm_owner) return exit_code;
  lcm::LCM& lcm = *lcm_owner;
  InstallStopSignals();

  auto queue = std::make_unique<SpscQueue<AomEvent, 1024>>();
  CommandReceiver rx(queue.get());
  // The AOM command path is real-time too: LCM's udpm reader thread, started
  // at the first subscribe, and the receive thread inherit this priority.
  if (!no_realtime) (void)MakeRealtime(69, false);
  SubscribeRaw<CommandReceiver, &CommandReceiver::OnAom>(lcm, kAomCommandChannel, &rx);
  std::thread receive([&] {
    while (!g_stop.load()) {
      int rc = -1;
      try {  // nothing a sender can do may end the laser bridge
        rc = lcm.handleTimeout(50);
      } catch (...) {
        ++rx.undecodable;
      }
      if (rc < 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });

  const RealtimeStatus rt = no_realtime ? RealtimeStatus{false, false, "NOT real-time: --no-realtime given"}
                                        : MakeRealtime(70, false);
  std::printf("retherm-plant: site tau %.3g ms, kappa %.3g degC/mW, room %.3g degC, noise %.3g degC, %.0f Hz probe, "
              "watchdog %.3g ms; %s; LCM %s\n",
              site.tau_ms, site.kappa_c_per_mw, site.start_temperature_c, probe.noise_c, rate_hz, laser.watchdog_ms,
              rt.message.c_str(), url.c_str());
  std::fflush(stdout);

  const std::int64_t period_ns = std::llround(1e9 / rate_hz);
  const std::int64_t start_ns = MonotonicNs();
  const std::int64_t stop_ns = run_s > 0 ? start_ns + static_cast<std::int64_t>(run_s * 1e9) : 0;
  std::int64_t next_ns = start_ns + period_ns;
  std::int64_t seq = 0, watchdog_reported = 0;
  double max_temperature_c = site.start_temperature_c;
  std::array<uint8_t, 128> buf{};
  retherm::oa_sample_t msg{};
  const std::string oa_channel = kOaSampleChannel;  // built once: no allocation per pulse
  LatencyStats stats;
  SourceArbiter arbiter(static_cast<std::int64_t>(laser.watchdog_ms * 1e3));
  std::int64_t dropped_pulses = 0;
  while (!g_stop.load()) {
    SleepUntilNs(next_ns);
    const std::int64_t now_ns = MonotonicNs();
    stats.Add(now_ns - next_ns);
    if (now_ns - next_ns > period_ns) next_ns += (now_ns - next_ns) / period_ns * period_ns;
    const std::int64_t now_us = now_ns / 1000;
    AomEvent e;
    while (queue->Pop(&e)) {
      const std::int64_t conflicts_before = arbiter.conflicts;
      const bool ok = arbiter.Accept(e.source_id, e.t_us);
      plant_model->Command(ok ? e.drive_level : 0.0, std::min(e.t_us, now_us));
      injector.OnCommand(e.state, e.t_us);
      if (arbiter.conflicts != conflicts_before) {
        std::printf("retherm-plant: AOM commands from two sources (%lld); laser held off while both are active\n",
                    static_cast<long long>(e.source_id));
        std::fflush(stdout);
      }
    }
    // The pulse fires now (its stamp is also its publication time).
    const plant::OaReading r = plant_model->Pulse(now_us);
    max_temperature_c = std::max(max_temperature_c, plant_model->temperature_c());
    msg.utime = now_us;
    msg.seq = seq++;
    msg.amplitude = r.amplitude;
    msg.pulse_energy_uj = r.pulse_energy_uj;
    const bool dropped = drop_every > 0 && msg.seq % drop_every == drop_every - 1;
    const ProbeFaultAction act = injector.Apply(now_us, &msg);
    const int n = msg.encode(buf.data(), 0, static_cast<int>(buf.size()));
    if (n > 0 && !dropped && act.send) lcm.publish(oa_channel, buf.data(), static_cast<unsigned int>(n));
    if (n > 0 && !dropped && act.send_twice) lcm.publish(oa_channel, buf.data(), static_cast<unsigned int>(n));
    dropped_pulses += dropped ? 1 : 0;
    if (plant_model->watchdog_trips() > watchdog_reported) {
      watchdog_reported = plant_model->watchdog_trips();
      std::printf("retherm-plant: watchdog: no AOM command for %.3g ms, laser off at %lld us\n", laser.watchdog_ms,
                  static_cast<long long>(plant_model->last_watchdog_trip_us()));
      std::fflush(stdout);
    }
    next_ns += period_ns;
    if (stop_ns && now_ns >= stop_ns) g_stop.store(true);
  }
  receive.join();
  if (fault.kind != ProbeFaultKind::kNone) {
    std::printf("retherm-plant: injected %s: armed at %lld us, first injected sample at %lld us, %d samples\n",
                inject.c_str(), static_cast<long long>(injector.armed_us()),
                static_cast<long long>(injector.first_injected_us()), injector.injected());
  }
  if (dropped_pulses > 0) {
    std::printf("retherm-plant: %lld probe pulses not published (--drop-every %lld)\n",
                static_cast<long long>(dropped_pulses), static_cast<long long>(drop_every));
  }
  if (rx.undecodable.load() > 0) {
    std::printf("retherm-plant: %lld messages on %s did not decode (dropped)\n",
                static_cast<long long>(rx.undecodable.load()), kAomCommandChannel);
  }
  std::printf("retherm-plant: stopped after %lld OA pulses, %lld AOM commands, %lld watchdog trips, "
              "%lld command-source conflicts; "
              "max temperature %.2f degC; pulse latency p50 %.0f us, p99 %.0f us; "
              "AOM command age when applied (engine publication -> laser) p50 %.0f us, p99 %.0f us, max %.0f us\n",
              static_cast<long long>(seq), static_cast<long long>(rx.received.load()),
              static_cast<long long>(plant_model->watchdog_trips()), static_cast<long long>(arbiter.conflicts),
              max_temperature_c, stats.QuantileUs(0.5),
              stats.QuantileUs(0.99), rx.transit.QuantileUs(0.5), rx.transit.QuantileUs(0.99), rx.transit.max_us());
  return 0;
}

}  // namespace
}  // namespace retherm::apps

int main(int argc, char** argv) {
  return retherm::apps::GuardedMain("retherm-plant", retherm::apps::Run, argc, argv);
}
