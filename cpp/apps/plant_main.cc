// retherm-plant: one simulated irradiation site over LCM, standing in for
// the eye, the treatment laser (AOM and watchdog) and the OA probe.
//
// A receive thread takes AOM commands (stamped on arrival, aom_receiver.h)
// into a lock-free queue; the main thread fires the probe at 3 kHz on
// absolute deadlines, integrates the site exactly up to each pulse with the
// commands in between (plant_cycle.h), and publishes each OA sample. This
// file only wires them: options, set-up, run, report.

#include <CLI/CLI.hpp>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <lcm/lcm-cpp.hpp>
#include <limits>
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
#include "realtime.h"
#include "retherm/aom_command_t.hpp"
#include "retherm/interlock_t.hpp"
#include "retherm/laser_monitor_t.hpp"
#include "retherm/oa_sample_t.hpp"
#include "retherm/plant/probe_fault.h"
#include "retherm/plant/site_plant.h"
#include "retherm/plant_truth_t.hpp"

namespace retherm::apps {
namespace {

/// The simulated interlocks of the bridge (interlock_t): the key on (after
/// key_on_after_ms from the start), the E-stop released, the foot switch
/// pressed, published at rate_hz and at once on every change; for tests, a
/// change at a given time after the loop start (the first CONTROLLING
/// command), or silence (a bridge that stopped: the engine sees it stale).
struct SimulatedInterlockPlan {
  bool enabled = true;
  double rate_hz = 200.0;
  double key_on_after_ms = 0.0;
  bool foot_pressed = true;
  bool estop_pressed = false;
  double release_foot_at_ms = -1.0;  ///< -1: never
  double press_estop_at_ms = -1.0;
  double key_off_at_ms = -1.0;
  double silent_at_ms = -1.0;
};

struct PlantOptions {
  plant::ThermalSiteParams site;
  plant::LaserParams laser;
  plant::OaProbeParams probe;
  plant::SiteDeviation deviation;
  std::string url = kDefaultLcmUrl;
  double rate_hz = 3000.0;
  double run_s = 0.0;
  bool no_realtime = false;
  std::int64_t drop_every = 0;
  std::string inject = "none";
  plant::ProbeFaultPlan fault;
  ActuationDelay actuation;
  double probe_latency_us = 0.0;
  bool publish_truth = false;
  bool ignore_lease = false;
  SimulatedInterlockPlan interlock;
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
      {"--slow-mode-fraction", "deviation.slow_mode_fraction", &o->deviation.slow_mode_fraction,
       "a second, slow thermal mode carries this fraction of kappa (0: the paper's first-order site)"},
      {"--slow-mode-tau-factor", "deviation.slow_mode_tau_factor", &o->deviation.slow_mode_tau_factor,
       "the slow mode's time constant / tau"},
      {"--power-scale", "deviation.power_scale", &o->deviation.power_scale,
       "delivered / commanded power (an AOM curve off by this factor)"},
      {"--kappa-drift-rel", "deviation.kappa_drift_rel", &o->deviation.kappa_drift_rel,
       "kappa drifts linearly by this fraction over --drift-over-s from each shot's first heating command"},
      {"--drift-over-s", "deviation.drift_over_s", &o->deviation.drift_over_s, "see --kappa-drift-rel, s"},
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
                 std::string("inject a probe fault during the shot, for safety tests: ") + plant::ProbeFaultKindNames())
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

void AddInterlockOptions(CLI::App& app, PlantOptions* o) {
  SimulatedInterlockPlan& i = o->interlock;
  app.add_flag("!--no-interlock", i.enabled,
               "publish no interlock_t on RETHERM_INTERLOCK (a bridge without the hardware); by default the plant "
               "simulates it: key on, E-stop released, foot switch pressed");
  app.add_option("--interlock-hz", i.rate_hz, "interlock_t rate, Hz (and at once on every change)")
      ->check(FiniteRange(1.0, 3000.0))
      ->capture_default_str();
  app.add_option("--key-on-after-ms", i.key_on_after_ms, "the key switch turned on this long after the start, ms")
      ->check(FiniteRange(0.0, 1e7))
      ->capture_default_str();
  app.add_flag("!--foot-released", i.foot_pressed, "the foot switch not pressed (a shot request is then rejected)");
  app.add_flag("--estop-pressed", i.estop_pressed, "the emergency stop pressed from the start");
  const auto at = [&](const char* name, double* v, const char* what) {
    app.add_option(name, *v, std::string(what) + ", ms after the loop start (the first CONTROLLING command)")
        ->check(FiniteRange(0.0, 1e7));
  };
  at("--release-foot-at-ms", &i.release_foot_at_ms, "release the foot switch");
  at("--press-estop-at-ms", &i.press_estop_at_ms, "press the emergency stop");
  at("--key-off-at-ms", &i.key_off_at_ms, "turn the key switch off");
  at("--interlock-silent-at-ms", &i.silent_at_ms, "stop publishing interlock_t (the engine sees it go stale)");
}

void AddTimingOptions(CLI::App& app, PlantOptions* o) {
  app.add_option("--actuation-delay-us", o->actuation.delay_us,
                 "the laser bridge applies each AOM command this long after it arrives, us (a slower bridge)")
      ->check(FiniteRange(0.0, 100000.0))
      ->capture_default_str();
  app.add_option("--actuation-jitter-us", o->actuation.jitter_us,
                 "plus a delay uniform on [0, this] per command, us (seeded by --seed)")
      ->check(FiniteRange(0.0, 100000.0))
      ->capture_default_str();
  app.add_option("--probe-latency-us", o->probe_latency_us,
                 "publish each OA sample this long after its pulse fired (its stamp stays the pulse's), us")
      ->check(FiniteRange(0.0, 100000.0))
      ->capture_default_str();
  app.add_flag("--ignore-lease", o->ignore_lease,
               "hold each AOM command until the next one or the watchdog, ignoring its lease (valid_for_us), as a "
               "bridge without lease support: to measure what the lease is worth");
  app.add_flag("--publish-truth", o->publish_truth,
               "publish the site's true state on RETHERM_PLANT_TRUTH at 1 kHz (plant_truth_t: the true temperature "
               "and its exact peak), for tests and benchmarks that judge shots by what the tissue saw");
}

std::optional<int> ParseOptions(int argc, char** argv, PlantOptions* o) {
  CLI::App app{
      "retherm-plant: a simulated retinal site, treatment laser and OA probe. Integrates\n"
      "tau d(dT)/dt = -dT + kappa P exactly (or with the deviations below, as the simulation does),\n"
      "drives it with the AOM commands of RETHERM_AOM_COMMAND\n"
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
  AddTimingOptions(app, o);
  AddInterlockOptions(app, o);
  if (const std::optional<int> rc = ParseCommandLine(app, argc, argv)) return rc;
  o->actuation.seed = o->probe.seed ^ 0x5A5A5A5AULL;
  if (!plant::ParseProbeFaultKind(o->inject, &o->fault.kind)) {
    std::fprintf(stderr, "retherm-plant: --inject %s is not one of: none, %s\n", o->inject.c_str(),
                 plant::ProbeFaultKindNames());
    return 2;
  }
  return std::nullopt;
}

/// What the probe thread publishes besides the samples: the laser monitor's
/// report of each applied command, and the site's true state once per
/// millisecond (built once: no allocation per pulse).
class PlantPublisher {
 public:
  PlantPublisher(lcm::LCM* lcm, const PlantOptions& o)
      : lcm_(lcm),
        truth_every_(std::max<std::int64_t>(1, std::llround(o.rate_hz / 1000.0))),
        truth_(o.publish_truth),
        latency_ns_(std::llround(o.probe_latency_us * 1e3)) {}

  void Monitor(PlantCycle* cycle, const plant::SitePlant& plant, std::int64_t now_us) {
    const int n = cycle->TakeApplied(applied_.data());
    for (int i = 0; i < n; ++i) {
      const AppliedCommand& a = applied_[static_cast<std::size_t>(i)];
      monitor_.utime = now_us;
      monitor_.source_id = a.source_id;
      monitor_.command_seq = a.seq;
      monitor_.command_utime = a.utime;
      monitor_.applied_utime = a.applied_us;
      monitor_.power_mw = a.power_mw;
      monitor_.watchdog_trips = plant.watchdog_trips();
      Send(monitor_channel_, monitor_);
      if (a.utime > a.applied_us - 1000000 && a.utime < a.applied_us + 1000000) {
        applied_age_.Add((a.applied_us - a.utime) * 1000);
      }
    }
  }

  void Truth(plant::SitePlant* plant, const retherm::oa_sample_t& pulse, std::int64_t now_us) {
    if (!truth_ || pulse.seq % truth_every_ != truth_every_ - 1) return;
    truth_msg_.utime = now_us;
    truth_msg_.pulse_seq = pulse.seq;
    truth_msg_.temperature_c = plant->temperature_c();
    truth_msg_.max_temperature_c = plant->TakePeakC();
    truth_msg_.power_mw = plant->power_mw();
    Send(truth_channel_, truth_msg_);
  }

  /// A sample to send `sends` times: now, or after the probe latency.
  void Sample(const retherm::oa_sample_t& msg, int sends, std::int64_t now_ns) {
    if (sends <= 0) return;
    if (latency_ns_ <= 0) {
      for (int i = 0; i < sends; ++i) Send(oa_channel_, msg);
      return;
    }
    if (count_ == kLate) SendLate(std::numeric_limits<std::int64_t>::max(), 1);  // full: the oldest goes now
    late_[static_cast<std::size_t>((head_ + count_) % kLate)] = {now_ns + latency_ns_, sends, msg};
    ++count_;
  }

  /// Sends the delayed samples due by `now_ns` (at most `limit`).
  void SendLate(std::int64_t now_ns, int limit = kLate) {
    while (count_ > 0 && limit-- > 0 && late_[static_cast<std::size_t>(head_)].due_ns <= now_ns) {
      const Late& l = late_[static_cast<std::size_t>(head_)];
      for (int i = 0; i < l.sends; ++i) Send(oa_channel_, l.msg);
      head_ = (head_ + 1) % kLate;
      --count_;
    }
  }
  /// When the next delayed sample is due, ns (INT64_MAX: none).
  std::int64_t next_late_ns() const {
    return count_ > 0 ? late_[static_cast<std::size_t>(head_)].due_ns : std::numeric_limits<std::int64_t>::max();
  }
  const LatencyStats& applied_age() const { return applied_age_; }

  /// The simulated interlocks at `now_us`: published every period of
  /// --interlock-hz and at once on a change; each change of a test plan is
  /// reported on stdout with its instant. `loop_start_us`: the first
  /// CONTROLLING command's arrival (-1: none yet).
  void Interlock(const SimulatedInterlockPlan& p, std::int64_t start_us, std::int64_t loop_start_us,
                 std::int64_t now_us) {
    if (!p.enabled) return;
    const auto passed = [&](double at_ms) {
      return at_ms >= 0.0 && loop_start_us >= 0 && static_cast<double>(now_us - loop_start_us) >= at_ms * 1e3;
    };
    if (passed(p.silent_at_ms)) {
      if (!silent_) {
        silent_ = true;
        std::printf("retherm-plant: interlock: silent from %lld us\n", static_cast<long long>(now_us));
        std::fflush(stdout);
      }
      return;
    }
    const bool key = static_cast<double>(now_us - start_us) >= p.key_on_after_ms * 1e3 && !passed(p.key_off_at_ms);
    const bool estop_released = !p.estop_pressed && !passed(p.press_estop_at_ms);
    const bool foot = p.foot_pressed && !passed(p.release_foot_at_ms);
    const bool changed = interlock_.seq == 0 || key != interlock_.key_on ||
                         estop_released != interlock_.estop_released || foot != interlock_.foot_switch;
    const std::int64_t every_us = std::llround(1e6 / p.rate_hz);
    if (!changed && now_us - last_interlock_us_ < every_us) return;
    if (changed && interlock_.seq > 0) {
      std::printf("retherm-plant: interlock: key %s, E-stop %s, foot switch %s at %lld us\n", key ? "on" : "off",
                  estop_released ? "released" : "pressed", foot ? "pressed" : "released",
                  static_cast<long long>(now_us));
      std::fflush(stdout);
    }
    interlock_.utime = now_us;
    interlock_.key_on = key;
    interlock_.estop_released = estop_released;
    interlock_.foot_switch = foot;
    Send(interlock_channel_, interlock_);
    ++interlock_.seq;
    last_interlock_us_ = now_us;
  }

 private:
  static constexpr int kLate = 256;
  struct Late {
    std::int64_t due_ns;
    int sends;
    retherm::oa_sample_t msg;
  };
  template <typename Message>
  void Send(const std::string& channel, const Message& m) {
    const int n = m.encode(buf_.data(), 0, static_cast<int>(buf_.size()));
    if (n > 0) lcm_->publish(channel, buf_.data(), static_cast<unsigned int>(n));
  }

  lcm::LCM* lcm_;
  std::int64_t truth_every_;
  bool truth_;
  std::int64_t latency_ns_;
  std::array<uint8_t, 256> buf_{};
  std::array<AppliedCommand, PlantCycle::kApplied> applied_{};
  std::array<Late, kLate> late_{};
  int head_ = 0, count_ = 0;
  retherm::laser_monitor_t monitor_{};
  retherm::plant_truth_t truth_msg_{};
  retherm::interlock_t interlock_{};
  std::int64_t last_interlock_us_ = 0;
  bool silent_ = false;
  LatencyStats applied_age_;  // AOM command publication -> applied by the laser
  const std::string oa_channel_ = kOaSampleChannel;
  const std::string monitor_channel_ = kLaserMonitorChannel;
  const std::string truth_channel_ = kPlantTruthChannel;
  const std::string interlock_channel_ = kInterlockChannel;
};

/// Fires the probe every period on absolute deadlines until `g_stop` (or
/// --run-s, which sets it); returns the pulse latency (wake-up lateness).
/// Between pulses it wakes to publish samples delayed by --probe-latency-us.
std::unique_ptr<LatencyStats> RunProbe(const PlantOptions& o, AomQueue* queue, PlantCycle* cycle,
                                       plant::SitePlant* plant, PlantPublisher* out) {
  auto stats = std::make_unique<LatencyStats>();
  const std::int64_t period_ns = std::llround(1e9 / o.rate_hz);
  const std::int64_t start_ns = MonotonicNs();
  const std::int64_t stop_ns = o.run_s > 0 ? start_ns + static_cast<std::int64_t>(o.run_s * 1e9) : 0;
  std::int64_t next_ns = start_ns + period_ns;
  std::int64_t watchdog_reported = 0, leases_reported = 0;
  std::int64_t loop_start_us = -1;  // the first CONTROLLING command's arrival (the interlock plan's origin)
  retherm::oa_sample_t msg{};
  while (!g_stop.load()) {
    SleepUntilNs(std::min(next_ns, out->next_late_ns()));
    std::int64_t now_ns = MonotonicNs();
    out->SendLate(now_ns);
    if (now_ns < next_ns) continue;  // woke for a delayed sample only
    stats->Add(now_ns - next_ns);
    // Held by the host past whole periods: the probe's hardware kept firing on its own clock, so each pulse
    // the host missed is taken at its own instant (the site integrated to it under the command the laser then
    // had: the bridge was held too) with its own stamp and sequence number, and published now, late, as a
    // bridge publishes what it buffered. The commands that arrived meanwhile take effect after them.
    while (now_ns - next_ns >= period_ns) {
      const std::int64_t pulse_us = next_ns / 1000;
      const int sends = cycle->Fire(pulse_us, &msg);
      cycle->CountLatePulse();
      out->Monitor(cycle, *plant, pulse_us);
      out->Truth(plant, msg, pulse_us);
      out->Sample(msg, sends, now_ns);
      next_ns += period_ns;
    }
    const std::int64_t now_us = now_ns / 1000;
    AomEvent e;
    while (queue->Pop(&e)) {
      if (loop_start_us < 0 && e.state == retherm::aom_command_t::STATE_CONTROLLING) loop_start_us = e.t_us;
      if (cycle->Apply(e, now_us)) {
        std::printf("retherm-plant: AOM commands from two sources (%lld); laser held off while both are active\n",
                    static_cast<long long>(e.source_id));
        std::fflush(stdout);
      }
    }
    out->Interlock(o.interlock, start_ns / 1000, loop_start_us, now_us);
    const int sends = cycle->Fire(now_us, &msg);
    out->Monitor(cycle, *plant, now_us);  // before the sample: the engine knows the command took over
    out->Truth(plant, msg, now_us);
    out->Sample(msg, sends, now_ns);
    if (plant->lease_expiries() > leases_reported) {
      leases_reported = plant->lease_expiries();
      std::printf(
          "retherm-plant: lease: the command applied at %lld us expired without a successor, laser off at %lld us\n",
          static_cast<long long>(plant->last_expired_command_us()),
          static_cast<long long>(plant->last_lease_expiry_us()));
      std::fflush(stdout);
    }
    if (plant->watchdog_trips() > watchdog_reported) {
      watchdog_reported = plant->watchdog_trips();
      std::printf("retherm-plant: watchdog: no AOM command for %.3g ms, laser off at %lld us\n", o.laser.watchdog_ms,
                  static_cast<long long>(plant->last_watchdog_trip_us()));
      std::fflush(stdout);
    }
    next_ns += period_ns;
    if (stop_ns && now_ns >= stop_ns) g_stop.store(true);
  }
  return stats;
}

void Report(const PlantOptions& o, const PlantCycle& cycle, const plant::SitePlant& plant, const AomReceiver& rx,
            const LatencyStats& stats, const PlantPublisher& out) {
  const plant::ProbeFaultInjector& injector = cycle.injector();
  if (o.fault.kind != plant::ProbeFaultKind::kNone) {
    std::printf("retherm-plant: injected %s: armed at %lld us, first injected sample at %lld us, %d samples\n",
                o.inject.c_str(), static_cast<long long>(injector.armed_us()),
                static_cast<long long>(injector.first_injected_us()), injector.injected());
  }
  if (cycle.dropped_pulses() > 0) {
    std::printf("retherm-plant: %lld probe pulses not published (--drop-every %lld)\n",
                static_cast<long long>(cycle.dropped_pulses()), static_cast<long long>(o.drop_every));
  }
  if (cycle.late_pulses() > 0) {
    std::printf(
        "retherm-plant: %lld probe pulses fired while the host held the plant (each at its own instant,"
        " published late)\n",
        static_cast<long long>(cycle.late_pulses()));
  }
  if (rx.undecodable.load() > 0) {
    std::printf("retherm-plant: %lld messages on %s did not decode (dropped)\n",
                static_cast<long long>(rx.undecodable.load()), kAomCommandChannel);
  }
  std::printf(
      "retherm-plant: stopped after %lld OA pulses, %lld AOM commands, %lld watchdog trips, %lld lease expiries, "
      "%lld command-source conflicts; "
      "max temperature %.2f degC; pulse latency p50 %.0f us, p99 %.0f us; "
      "AOM command age on arrival (engine publication -> bridge) p50 %.0f us, p99 %.0f us, max %.0f us; "
      "when applied (engine publication -> laser) p50 %.0f us, p99 %.0f us, max %.0f us\n",
      static_cast<long long>(cycle.pulses()), static_cast<long long>(rx.received.load()),
      static_cast<long long>(plant.watchdog_trips()), static_cast<long long>(plant.lease_expiries()),
      static_cast<long long>(cycle.arbiter().conflicts()), cycle.max_temperature_c(), stats.QuantileUs(0.5),
      stats.QuantileUs(0.99), rx.transit.QuantileUs(0.5), rx.transit.QuantileUs(0.99), rx.transit.max_us(),
      out.applied_age().QuantileUs(0.5), out.applied_age().QuantileUs(0.99), out.applied_age().max_us());
  if (cycle.monitor_overflow() > 0) {
    std::printf("retherm-plant: %lld laser-monitor reports lost (more than %d commands between two pulses)\n",
                static_cast<long long>(cycle.monitor_overflow()), PlantCycle::kApplied);
  }
}

int Run(int argc, char** argv) {
  PlantOptions opt;
  if (const std::optional<int> rc = ParseOptions(argc, argv, &opt)) return *rc;
  std::unique_ptr<plant::SitePlant> plant_model;
  try {
    plant_model = std::make_unique<plant::SitePlant>(opt.site, opt.laser, opt.probe, opt.deviation);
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
      "watchdog %.3g ms, actuation delay %.0f us (+ up to %.0f), probe latency %.0f us; %s; LCM %s\n",
      opt.site.tau_ms, opt.site.kappa_c_per_mw, opt.site.start_temperature_c, opt.probe.noise_c, opt.rate_hz,
      opt.laser.watchdog_ms, opt.actuation.delay_us, opt.actuation.jitter_us, opt.probe_latency_us, rt.message.c_str(),
      opt.url.c_str());
  std::fflush(stdout);
  PlantCycle cycle(plant_model.get(), opt.fault, static_cast<std::int64_t>(opt.laser.watchdog_ms * 1e3), opt.drop_every,
                   opt.actuation);
  cycle.ignore_lease = opt.ignore_lease;
  auto publisher = std::make_unique<PlantPublisher>(lcm.get(), opt);
  const std::unique_ptr<LatencyStats> stats = RunProbe(opt, queue.get(), &cycle, plant_model.get(), publisher.get());
  receive.join();
  Report(opt, cycle, *plant_model, rx, *stats, *publisher);
  return 0;
}

}  // namespace
}  // namespace retherm::apps

int main(int argc, char** argv) { return retherm::apps::GuardedMain("retherm-plant", retherm::apps::Run, argc, argv); }
