// retherm-engine: the 1 kHz closed-loop engine over LCM.
//
// Threads: a receive thread (LCM handle loop: OA samples, shot requests,
// operator commands; engine_receiver.h) hands data to the control thread
// through lock-free SPSC queues and rings a futex doorbell when a sample
// completes a group of the probe's pulses; the control thread (SCHED_FIFO,
// memory locked where allowed; engine_loop.h) sleeps until then or until a
// 1 ms backstop deadline phase-locked to the probe (probe_lock.h), runs the
// core Engine and publishes the AOM command; a publisher thread
// (engine_publisher.h) sends results, status and the running shot's
// telemetry (telemetry.h), so that encoding them never delays a control
// period. This file only wires them: options, set-up, run,
// report.

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <lcm/lcm-cpp.hpp>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <thread>

#include "app_main.h"
#include "doorbell.h"
#include "engine_loop.h"
#include "engine_publisher.h"
#include "engine_queues.h"
#include "engine_receiver.h"
#include "lcm_session.h"
#include "option_checks.h"
#include "protocol_checks.h"
#include "realtime.h"
#include "retherm/engine/engine.h"
#include "retherm/io/config_toml.h"
#include "telemetry.h"

namespace retherm::apps {
namespace {

struct EngineOptions {
  std::string config_path;
  std::string url = kDefaultLcmUrl;
  bool check = false;
  bool no_realtime = false;
  int priority = 80;
  double status_hz = 10.0;
  double telemetry_hz = 50.0;
  double run_s = 0.0;
  std::string tick = "probe";
  double slack_us = 400.0;  // beyond the next group's first pulse (333 us): that one reports a lost last pulse
};

std::optional<int> ParseOptions(int argc, char** argv, EngineOptions* o) {
  CLI::App app{
      "retherm-engine: the 1 kHz temperature-control engine. Loads a controller config, then treats the shots\n"
      "requested on RETHERM_SHOT_REQUEST: calibrates the OA probe with the laser off, closes the loop on the\n"
      "averaged OA temperature and publishes the AOM command every millisecond on RETHERM_AOM_COMMAND.\n"
      "Exit status: 0 after Ctrl-C/SIGTERM (or a valid --check), 1 on a runtime error, 2 on a bad config or usage."};
  app.add_option("--config", o->config_path, "controller config (TOML), e.g. config/paper_pid.toml")->required();
  app.add_option("--lcm-url", o->url, "LCM URL (udpm on 239.255.x.y with ttl=0 only)")
      ->check(AllowedLcmUrl())
      ->capture_default_str();
  app.add_flag("--check", o->check,
               "validate the command line and the config, print the config with units, and exit (0 valid, 2 invalid)");
  app.add_option("--priority", o->priority, "SCHED_FIFO priority of the control thread")
      ->check(CLI::Range(1, 99))
      ->capture_default_str();
  app.add_flag("--no-realtime", o->no_realtime, "do not ask for SCHED_FIFO or locked memory");
  app.add_option("--status-hz", o->status_hz, "engine status rate, Hz")
      ->check(FiniteRange(0.1, 100.0))
      ->capture_default_str();
  app.add_option("--telemetry-hz", o->telemetry_hz,
                 "rate of the running shot's trace batches on RETHERM_ENGINE_TELEMETRY, Hz")
      ->check(FiniteRange(1.0, 1000.0))
      ->capture_default_str();
  app.add_option("--run-s", o->run_s, "stop by itself after this many seconds (0: run until signalled)")
      ->check(FiniteRange(0.0, 1e7));
  app.add_option("--tick", o->tick,
                 "what runs a control step: 'probe' (the last OA pulse of each millisecond, a 1 ms clock as "
                 "backstop) or 'clock' (a free-running 1 ms clock, for comparison)")
      ->check(CLI::IsMember({"probe", "clock"}))
      ->capture_default_str();
  app.add_option("--lock-slack-us", o->slack_us,
                 "backstop: a step runs on what arrived this long after the expected arrival of the "
                 "millisecond's last OA pulse, us")
      ->check(FiniteRange(20.0, 900.0))
      ->capture_default_str();
  return ParseCommandLine(app, argc, argv);
}

/// Who we are on the transport: a random odd id in every command and status.
std::int64_t RandomSourceId() {
  std::random_device entropy;
  return static_cast<std::int64_t>(((static_cast<std::uint64_t>(entropy()) << 32) | entropy()) >> 1) | 1;
}

/// Refuse to run beside another engine on the same transport: two engines
/// commanding one laser is a hazard no single engine can see in its own state.
bool AnotherEngineRuns(const EngineReceiver& rx, const std::string& url) {
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  if (rx.foreign_commands.load() == 0 && rx.foreign_status.load() == 0) return false;
  std::fprintf(stderr, "retherm-engine: another engine (source id %lld) is running on %s; not starting\n",
               static_cast<long long>(rx.foreign_source.load()), url.c_str());
  return true;
}

RealtimeStatus ControlThreadRealtime(const EngineOptions& o) {
  RealtimeStatus rt;
  if (o.no_realtime) {
    rt.message = "NOT real-time: --no-realtime given";
  } else {
    rt = MakeRealtime(o.priority, true);
  }
  std::printf("retherm-engine: control thread %s\n", rt.message.c_str());
  std::printf("retherm-engine: control step %s\n",
              o.tick == "probe" ? "on the last OA pulse of each millisecond (1 ms backstop clock)"
                                : "on a free-running 1 ms clock (--tick clock)");
  std::fflush(stdout);
  return rt;
}

/// Loads the config; an exit code when the program stops here (2 for an
/// invalid config, 0 after --check printed a valid one).
std::optional<int> LoadConfig(const EngineOptions& opt, engine::EngineConfig* config) {
  try {
    *config = io::LoadEngineConfigFile(opt.config_path);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "retherm-engine: invalid config: %s\n", e.what());
    return 2;
  }
  if (!opt.check) return std::nullopt;
  std::cout << io::Describe(*config) << "config OK\n";
  return 0;
}

/// Opens LCM, starts the receive and publisher threads, runs the control
/// loop on this thread until a signal or --run-s, and reports.
int Serve(const EngineOptions& opt, const engine::EngineConfig& config) {
  int exit_code = 0;
  // The control thread sends its AOM commands through an LCM instance of its
  // own: LCM serialises sends on one instance with a plain mutex, which the
  // time-shared publisher thread could otherwise hold while preempted.
  const std::unique_ptr<lcm::LCM> lcm = OpenLcm(opt.url, "retherm-engine", &exit_code);
  if (!lcm) return exit_code;
  const std::unique_ptr<lcm::LCM> tx = OpenLcm(opt.url, "retherm-engine", &exit_code);
  if (!tx) return exit_code;
  InstallStopSignals();

  engine::Engine eng(config);
  auto oa_queue = std::make_unique<OaQueue>();
  auto commands = std::make_unique<CommandQueue>();
  auto outbox = std::make_unique<Outbox>();
  auto telemetry_queue = std::make_unique<TelemetryQueue>();
  TelemetryTap tap(telemetry_queue.get());
  const std::size_t trace_capacity = eng.record().trace.capacity();
  outbox->InitSlots([&](Outgoing& o) { o.record.trace.reserve(trace_capacity); });
  Doorbell bell;
  auto monitor = std::make_unique<MonitorQueue>();
  EngineReceiver rx(lcm.get(), &eng.config(), oa_queue.get(), &bell, commands.get());
  rx.source_id = RandomSourceId();
  rx.monitor = monitor.get();
  auto interlocks = std::make_unique<InterlockQueue>();
  rx.interlocks = interlocks.get();
  // The receive path is real-time just below the control thread: a starved
  // receiver looks like a silent probe (OA timeout) on a loaded machine. LCM's
  // udpm transport starts its own socket-reading thread at the first
  // subscribe, inheriting the policy of the thread that subscribes, so this
  // thread takes the receive priority first; the receive thread started below
  // inherits it too.
  if (!opt.no_realtime) (void)MakeRealtime(opt.priority > 1 ? opt.priority - 1 : 1, false);
  rx.SubscribeAll(*lcm);
  std::printf("retherm-engine: %s, Kp %.4g mW/degC, Ti %.4g ms, Td %.4g ms, P_max %.4g mW, LCM %s\n",
              config.source.c_str(), config.pid.kp_mw_per_c, config.pid.ti_s * 1e3, config.pid.td_s * 1e3,
              config.limits.power_max_mw, opt.url.c_str());
  std::fflush(stdout);
  std::thread receive([&] { HandleUntilStopped(*lcm, g_stop, &rx.undecodable); });
  if (AnotherEngineRuns(rx, opt.url)) {
    g_stop.store(true);
    receive.join();
    return 1;
  }
  std::atomic<bool> publisher_stop{false};
  TelemetrySource telemetry;
  telemetry.tap = &tap;
  telemetry.period_ns = std::llround(1e9 / opt.telemetry_hz);
  telemetry.source_id = rx.source_id;
  std::thread publisher([&] { RunPublisher(outbox.get(), lcm.get(), &publisher_stop, telemetry); });

  const RealtimeStatus rt = ControlThreadRealtime(opt);  // the control thread is this one
  ControlLoopOptions lo;
  lo.start_ns = MonotonicNs();
  lo.stop_ns = opt.run_s > 0 ? lo.start_ns + static_cast<std::int64_t>(opt.run_s * 1e9) : 0;
  lo.slack_ns = std::llround(opt.slack_us * 1e3);
  lo.follow_probe = opt.tick == "probe";
  lo.status_hz = opt.status_hz;
  lo.source_id = rx.source_id;
  lo.realtime = rt.fifo;
  auto loop =
      std::make_unique<ControlLoop>(&eng, &rx, oa_queue.get(), commands.get(), outbox.get(), &bell, tx.get(), lo, &tap);
  loop->set_monitor_queue(monitor.get());
  loop->set_interlock_queue(interlocks.get());
  loop->Run(&g_stop);
  loop->Finish();
  publisher_stop.store(true);
  receive.join();
  publisher.join();
  loop->Report(opt.tick.c_str());
  return 0;
}

int Run(int argc, char** argv) {
  EngineOptions opt;
  if (const std::optional<int> rc = ParseOptions(argc, argv, &opt)) return *rc;
  engine::EngineConfig config;
  if (const std::optional<int> rc = LoadConfig(opt, &config)) return *rc;
  return Serve(opt, config);
}

}  // namespace
}  // namespace retherm::apps

int main(int argc, char** argv) { return retherm::apps::GuardedMain("retherm-engine", retherm::apps::Run, argc, argv); }
