// retherm-engine: the 1 kHz closed-loop engine over LCM.
//
// Threads: a receive thread (LCM handle loop: OA samples, shot requests,
// operator commands) hands data to the control thread through lock-free
// SPSC queues; the control thread runs the core Engine on absolute 1 ms
// deadlines (SCHED_FIFO, memory locked where allowed) and publishes the AOM
// command; a publisher thread sends results and status, so that encoding
// them never delays a control period.

#include <csignal>
#include <random>
#include <cstdio>
#include <iostream>
#include <thread>

#include <CLI/CLI.hpp>
#include <lcm/lcm-cpp.hpp>

#include "app_main.h"
#include "channels.h"
#include "lcm_session.h"
#include "realtime.h"
#include "retherm/aom_command_t.hpp"
#include "retherm/engine/engine.h"
#include "retherm/engine_command_t.hpp"
#include "retherm/engine_status_t.hpp"
#include "retherm/io/config_toml.h"
#include "retherm/oa_sample_t.hpp"
#include "retherm/shot_request_t.hpp"
#include "retherm/shot_result_t.hpp"
#include "spsc_queue.h"

namespace retherm::apps {
namespace {

struct Command {
  enum Kind : int { kShot, kAbort, kReset } kind = kShot;
  engine::ShotRequest request;
};

struct StatusSnapshot {
  std::int64_t utime = 0;
  engine::EngineState state = engine::EngineState::kIdle;
  std::int64_t shot_id = 0;
  engine::Fault fault = engine::Fault::kNone;
  char fault_reason[256] = {0};
  std::int64_t cycles = 0;
  double p50_us = 0, p99_us = 0, max_us = 0;
  std::int64_t overruns = 0;
  std::int64_t oa_samples = 0, oa_lost = 0;
  std::int64_t foreign_commands = 0;
  std::int64_t source_id = 0;
  bool realtime = false;
};

/// Control thread -> publisher thread: preallocated slots, SPSC.
struct Outgoing {
  enum Kind : int { kStatus, kResult, kRejected } kind = kStatus;
  engine::ShotRecord record;
  std::int64_t shot_id = 0;
  double aim_c = 0.0;
  char reason[256] = {0};
  std::int64_t utime = 0;
  StatusSnapshot status;
};

class Outbox {
 public:
  static constexpr std::size_t kSlots = 8;
  explicit Outbox(std::size_t trace_capacity) {
    for (auto& s : slots_) s.record.trace.reserve(trace_capacity);
  }
  Outgoing* BeginPush() noexcept {
    const std::size_t h = head_.load(std::memory_order_relaxed);
    if (h - tail_.load(std::memory_order_acquire) == kSlots) return nullptr;
    return &slots_[h % kSlots];
  }
  void CommitPush() noexcept { head_.fetch_add(1, std::memory_order_release); }
  /// Free slots (as seen by the producer).
  std::size_t Free() const noexcept {
    return kSlots - (head_.load(std::memory_order_relaxed) - tail_.load(std::memory_order_acquire));
  }
  Outgoing* Front() noexcept {
    const std::size_t t = tail_.load(std::memory_order_relaxed);
    if (t == head_.load(std::memory_order_acquire)) return nullptr;
    return &slots_[t % kSlots];
  }
  void Pop() noexcept { tail_.fetch_add(1, std::memory_order_release); }

 private:
  std::array<Outgoing, kSlots> slots_;
  alignas(64) std::atomic<std::size_t> head_{0};
  alignas(64) std::atomic<std::size_t> tail_{0};
};

void CopyReason(char* dst, std::size_t n, const char* src) {
  const std::size_t len = strnlen(src, n - 1);  // truncates, always terminated
  std::memcpy(dst, src, len);
  dst[len] = '\0';
}

retherm::shot_result_t ToMessage(const Outgoing& o) {
  retherm::shot_result_t m{};
  m.utime = o.utime;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (o.kind == Outgoing::kRejected) {
    m.shot_id = o.shot_id;
    m.outcome = retherm::shot_result_t::OUTCOME_REJECTED;
    m.aim_c = o.aim_c;
    m.t_rise_ms = m.overshoot_pct = m.t_ratio_pct = m.peak_temperature_c = nan;
    m.peak_power_mw = m.energy_mj = 0.0;
    m.fault = 0;
    m.reason = o.reason;
    m.n = 0;
    return m;
  }
  const engine::ShotRecord& r = o.record;
  m.shot_id = r.request.shot_id;
  m.outcome = r.fault == engine::Fault::kNone ? retherm::shot_result_t::OUTCOME_DONE
                                              : retherm::shot_result_t::OUTCOME_FAULT;
  m.aim_c = r.request.aim_c;
  m.t_rise_ms = r.metrics.t_rise_ms;
  m.overshoot_pct = r.metrics.overshoot_pct;
  m.t_ratio_pct = r.metrics.t_ratio_pct;
  m.peak_temperature_c = r.metrics.peak_temperature_c;
  m.peak_power_mw = r.metrics.peak_power_mw;
  m.energy_mj = r.metrics.energy_mj;
  m.fault = static_cast<int16_t>(r.fault);
  m.reason = r.reason.data();
  if (r.trace_truncated) m.reason += std::string(m.reason.empty() ? "" : "; ") + "trace truncated";
  m.n = static_cast<int32_t>(r.trace.size());
  for (const engine::TracePoint& p : r.trace) {
    m.t_ms.push_back(p.t_ms);
    m.temperature_c.push_back(p.temperature_c);
    m.reference_c.push_back(p.reference_c);
    m.power_mw.push_back(p.power_mw);
    m.state.push_back(static_cast<int8_t>(p.state));
  }
  return m;
}

retherm::engine_status_t ToMessage(const StatusSnapshot& s) {
  retherm::engine_status_t m{};
  m.utime = s.utime;
  m.state = static_cast<int8_t>(s.state);
  m.shot_id = s.shot_id;
  m.fault = static_cast<int16_t>(s.fault);
  m.fault_reason = s.fault_reason;
  m.cycles = s.cycles;
  m.latency_p50_us = s.p50_us;
  m.latency_p99_us = s.p99_us;
  m.latency_max_us = s.max_us;
  m.overruns = s.overruns;
  m.oa_samples = s.oa_samples;
  m.oa_lost = s.oa_lost;
  m.foreign_commands = s.foreign_commands;
  m.source_id = s.source_id;
  m.realtime = s.realtime;
  return m;
}

/// The receive side: LCM handlers that only decode, validate and enqueue.
class Receiver {
 public:
  Receiver(lcm::LCM* lcm, const engine::EngineConfig* config, SpscQueue<oa::OaSample, 512>* oa,
           SpscQueue<Command, 16>* commands)
      : lcm_(lcm), config_(config), oa_(oa), commands_(commands) {}

  void OnOa(const lcm::ReceiveBuffer*, const std::string&, const retherm::oa_sample_t* msg) {
    oa::OaSample s;
    s.seq = msg->seq;
    s.amplitude = msg->amplitude;
    s.pulse_energy_uj = msg->pulse_energy_uj;
    s.receipt_us = MonotonicUs();
    const std::int64_t transit_us = s.receipt_us - msg->utime;  // same host, same CLOCK_MONOTONIC
    if (transit_us > -1000000 && transit_us < 1000000) transit.Add(transit_us * 1000);
    if (!oa_->Push(s)) ++oa_overflow;
  }

  void OnShot(const lcm::ReceiveBuffer*, const std::string&, const retherm::shot_request_t* msg) {
    Command c;
    c.kind = Command::kShot;
    c.request.shot_id = msg->shot_id;
    c.request.aim_c = msg->aim_c;
    c.request.duration_ms = msg->duration_ms;
    c.request.max_irradiation_ms = msg->max_irradiation_ms;
    c.request.start_temperature_c = msg->start_temperature_c;
    std::string why = engine::ValidateShotRequest(c.request, *config_);
    if (why.empty() && !commands_->Push(c)) why = "engine command queue full";
    if (!why.empty()) {
      std::fprintf(stderr, "retherm-engine: shot %lld rejected: %s\n", static_cast<long long>(msg->shot_id),
                   why.c_str());
      Outgoing o;
      o.kind = Outgoing::kRejected;
      o.shot_id = msg->shot_id;
      o.aim_c = msg->aim_c;
      o.utime = MonotonicUs();
      CopyReason(o.reason, sizeof o.reason, why.c_str());
      const retherm::shot_result_t m = ToMessage(o);
      lcm_->publish(kShotResultChannel, &m);
    }
  }

  void OnCommand(const lcm::ReceiveBuffer*, const std::string&, const retherm::engine_command_t* msg) {
    Command c;
    if (msg->command == retherm::engine_command_t::COMMAND_ABORT) {
      c.kind = Command::kAbort;
    } else if (msg->command == retherm::engine_command_t::COMMAND_RESET) {
      c.kind = Command::kReset;
    } else {
      std::fprintf(stderr, "retherm-engine: ignoring unknown engine command %d\n", msg->command);
      return;
    }
    if (!commands_->Push(c)) std::fprintf(stderr, "retherm-engine: command queue full, command dropped\n");
  }

  /// AOM commands and status messages of other engines (another source_id).
  void OnAom(const lcm::ReceiveBuffer*, const std::string&, const retherm::aom_command_t* msg) {
    if (msg->source_id != source_id) {
      foreign_source.store(msg->source_id);
      ++foreign_commands;
    }
  }
  void OnStatus(const lcm::ReceiveBuffer*, const std::string&, const retherm::engine_status_t* msg) {
    if (msg->source_id != source_id) {
      foreign_source.store(msg->source_id);
      ++foreign_status;
    }
  }

  std::int64_t source_id = 0;
  std::atomic<std::int64_t> foreign_commands{0}, foreign_status{0}, foreign_source{0};
  std::atomic<std::int64_t> oa_overflow{0};
  LatencyStats transit;  // OA sample one-way LCM latency; read only after the receive thread ends

 private:
  lcm::LCM* lcm_;
  const engine::EngineConfig* config_;
  SpscQueue<oa::OaSample, 512>* oa_;
  SpscQueue<Command, 16>* commands_;
};

int Run(int argc, char** argv) {
  CLI::App app{
      "retherm-engine: the 1 kHz temperature-control engine. Loads a controller config, then treats the shots\n"
      "requested on RETHERM_SHOT_REQUEST: calibrates the OA probe with the laser off, closes the loop on the\n"
      "averaged OA temperature and publishes the AOM command every millisecond on RETHERM_AOM_COMMAND.\n"
      "Exit status: 0 after Ctrl-C/SIGTERM (or a valid --check), 1 on a runtime error, 2 on a bad config or usage."};
  std::string config_path, url = kDefaultLcmUrl;
  bool check = false, no_realtime = false;
  int priority = 80;
  double status_hz = 10.0;
  double run_s = 0.0;
  app.add_option("--config", config_path, "controller config (TOML), e.g. config/paper_pid.toml")->required();
  app.add_option("--lcm-url", url, "LCM URL (udpm on 239.255.x.y with ttl=0 only)")->capture_default_str();
  app.add_flag("--check", check, "validate the config, print it with units, and exit (0 valid, 2 invalid)");
  app.add_option("--priority", priority, "SCHED_FIFO priority of the control thread")
      ->check(CLI::Range(1, 99))
      ->capture_default_str();
  app.add_flag("--no-realtime", no_realtime, "do not ask for SCHED_FIFO or locked memory");
  app.add_option("--status-hz", status_hz, "engine status rate, Hz")->check(CLI::Range(0.1, 100.0))->capture_default_str();
  app.add_option("--run-s", run_s, "stop by itself after this many seconds (0: run until signalled)")
      ->check(CLI::Range(0.0, 1e7));
  if (const std::optional<int> rc = ParseCommandLine(app, argc, argv)) return *rc;

  engine::EngineConfig config;
  try {
    config = io::LoadEngineConfigFile(config_path);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "retherm-engine: invalid config: %s\n", e.what());
    return 2;
  }
  if (check) {
    std::cout << io::Describe(config) << "config OK\n";
    return 0;
  }

  int exit_code = 0;
  const std::unique_ptr<lcm::LCM> lcm_owner = OpenLcm(url, "retherm-engine", &exit_code);
  if (!lcm_owner) return exit_code;
  lcm::LCM& lcm = *lcm_owner;
  // The control thread sends its AOM commands through an LCM instance of its
  // own: LCM serialises sends on one instance with a plain mutex, which the
  // time-shared publisher thread could otherwise hold while preempted.
  const std::unique_ptr<lcm::LCM> tx_owner = OpenLcm(url, "retherm-engine", &exit_code);
  if (!tx_owner) return exit_code;
  lcm::LCM& tx = *tx_owner;
  InstallStopSignals();

  engine::Engine eng(config);
  auto oa_queue = std::make_unique<SpscQueue<oa::OaSample, 512>>();
  auto commands = std::make_unique<SpscQueue<Command, 16>>();
  const std::size_t trace_capacity = eng.record().trace.capacity();
  auto outbox = std::make_unique<Outbox>(trace_capacity);

  Receiver rx(&lcm, &eng.config(), oa_queue.get(), commands.get());
  // Who we are on the transport: a random id in every command and status.
  std::random_device entropy;
  const std::int64_t source_id =
      static_cast<std::int64_t>(((static_cast<std::uint64_t>(entropy()) << 32) | entropy()) >> 1) | 1;
  rx.source_id = source_id;
  // The receive path is real-time just below the control thread: a starved
  // receiver looks like a silent probe (OA timeout) on a loaded machine. LCM's
  // udpm transport starts its own socket-reading thread at the first
  // subscribe, inheriting the policy of the thread that subscribes, so this
  // thread takes the receive priority first; the receive thread started below
  // inherits it too.
  if (!no_realtime) (void)MakeRealtime(priority > 1 ? priority - 1 : 1, false);
  lcm.subscribe(kOaSampleChannel, &Receiver::OnOa, &rx);
  lcm.subscribe(kShotRequestChannel, &Receiver::OnShot, &rx);
  lcm.subscribe(kEngineCommandChannel, &Receiver::OnCommand, &rx);
  lcm.subscribe(kAomCommandChannel, &Receiver::OnAom, &rx);
  lcm.subscribe(kEngineStatusChannel, &Receiver::OnStatus, &rx);

  std::printf("retherm-engine: %s, Kp %.4g mW/degC, Ti %.4g ms, Td %.4g ms, P_max %.4g mW, LCM %s\n",
              config.source.c_str(), config.pid.kp_mw_per_c, config.pid.ti_s * 1e3, config.pid.td_s * 1e3,
              config.limits.power_max_mw, url.c_str());
  std::fflush(stdout);

  std::thread receive([&] {
    while (!g_stop.load()) {
      if (lcm.handleTimeout(50) < 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });

  // Refuse to run beside another engine on the same transport: two engines
  // commanding one laser is a hazard no single engine can see in its own state.
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  if (rx.foreign_commands.load() > 0 || rx.foreign_status.load() > 0) {
    std::fprintf(stderr, "retherm-engine: another engine (source id %lld) is running on %s; not starting\n",
                 static_cast<long long>(rx.foreign_source.load()), url.c_str());
    g_stop.store(true);
    receive.join();
    return 1;
  }

  std::atomic<bool> publisher_stop{false};
  std::thread publisher([&] {
    MakeTimeShared();  // results and status are not time-critical
    while (true) {
      bool did = false;
      while (Outgoing* o = outbox->Front()) {
        if (o->kind == Outgoing::kStatus) {
          const retherm::engine_status_t m = ToMessage(o->status);
          lcm.publish(kEngineStatusChannel, &m);
        } else {
          const retherm::shot_result_t m = ToMessage(*o);
          lcm.publish(kShotResultChannel, &m);
          if (o->kind == Outgoing::kResult) {
            const auto& r = o->record;
            std::printf("retherm-engine: shot %lld %s: rise %.2f ms, M %.2f %%, T_ratio %.2f %%, peak %.1f mW%s%s\n",
                        static_cast<long long>(r.request.shot_id),
                        r.fault == engine::Fault::kNone ? "DONE" : "FAULT", r.metrics.t_rise_ms,
                        r.metrics.overshoot_pct, r.metrics.t_ratio_pct, r.metrics.peak_power_mw,
                        r.reason[0] ? ": " : "", r.reason.data());
          } else {
            std::printf("retherm-engine: shot %lld rejected: %s\n", static_cast<long long>(o->shot_id), o->reason);
          }
          std::fflush(stdout);
        }
        outbox->Pop();
        did = true;
      }
      if (publisher_stop.load() && !did) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  });

  // The control thread is this one.
  RealtimeStatus rt;
  if (no_realtime) {
    rt.message = "NOT real-time: --no-realtime given";
  } else {
    rt = MakeRealtime(priority, true);
  }
  std::printf("retherm-engine: control thread %s\n", rt.message.c_str());
  std::fflush(stdout);

  const std::int64_t period_ns = std::llround(config.ts_s * 1e9);
  const std::int64_t status_every = std::max<std::int64_t>(1, std::llround(1.0 / (status_hz * config.ts_s)));
  const std::int64_t start_ns = MonotonicNs();
  const std::int64_t stop_ns = run_s > 0 ? start_ns + static_cast<std::int64_t>(run_s * 1e9) : 0;
  LatencyStats stats;
  std::int64_t overruns = 0, cycle = 0, seq = 0;
  std::int64_t next_ns = start_ns + period_ns;
  engine::EngineState last_state = eng.state();
  std::array<uint8_t, 256> buf{};
  retherm::aom_command_t cmd{};
  const std::string aom_channel = kAomCommandChannel;  // built once: no allocation per period

  std::int64_t results_dropped = 0;
  std::int64_t foreign_seen = 0;
  cmd.source_id = source_id;
  bool result_pending = false;  // a shot's end that found the outbox full
  auto push_result = [&](std::int64_t now_us) {
    Outgoing* o = outbox->BeginPush();
    if (!o) {
      result_pending = true;  // retried next period
      return;
    }
    o->kind = Outgoing::kResult;
    o->record = eng.record();  // reuses the slot's reserved trace capacity
    o->utime = now_us;
    outbox->CommitPush();
    result_pending = false;
  };
  auto push_status = [&](std::int64_t now_us) {
    if (outbox->Free() <= 2) return;  // the last slots are kept for results and rejections
    Outgoing* o = outbox->BeginPush();
    if (!o) return;
    o->kind = Outgoing::kStatus;
    StatusSnapshot& s = o->status;
    s.utime = now_us;
    s.state = eng.state();
    s.shot_id = eng.record().request.shot_id;
    s.fault = eng.fault();
    CopyReason(s.fault_reason, sizeof s.fault_reason, eng.fault_reason());
    s.cycles = stats.count();
    s.p50_us = stats.QuantileUs(0.5);
    s.p99_us = stats.QuantileUs(0.99);
    s.max_us = stats.max_us();
    s.overruns = overruns;
    s.oa_samples = eng.oa_samples_received();
    s.oa_lost = eng.oa_samples_lost();
    s.foreign_commands = rx.foreign_commands.load(std::memory_order_relaxed);
    s.source_id = source_id;
    s.realtime = rt.fifo;
    outbox->CommitPush();
  };

  while (!g_stop.load()) {
    SleepUntilNs(next_ns);
    const std::int64_t woke_ns = MonotonicNs();
    stats.Add(woke_ns - next_ns);
    if (woke_ns - next_ns > period_ns) {  // missed whole periods: count them, do not run them late
      const std::int64_t missed = (woke_ns - next_ns) / period_ns;
      overruns += missed;
      next_ns += missed * period_ns;
    }
    const std::int64_t now_us = woke_ns / 1000;

    if (result_pending) push_result(now_us);
    Command c;
    while (commands->Pop(&c)) {
      if (c.kind == Command::kShot) {
        if (result_pending) {  // the previous result never left: it is lost with the new shot
          ++results_dropped;
          result_pending = false;
        }
        if (!eng.StartShot(c.request, now_us)) {
          if (Outgoing* o = outbox->BeginPush()) {
            o->kind = Outgoing::kRejected;
            o->shot_id = c.request.shot_id;
            o->aim_c = c.request.aim_c;
            o->utime = now_us;
            std::snprintf(o->reason, sizeof o->reason, "engine busy or faulted (state %s%s%s); send RESET first",
                          engine::ToString(eng.state()), eng.fault_reason()[0] ? ": " : "", eng.fault_reason());
            outbox->CommitPush();
          } else {
            ++results_dropped;
          }
        }
      } else if (c.kind == Command::kAbort) {
        eng.Abort();
      } else {
        (void)eng.Reset();
      }
    }
    oa::OaSample s;
    while (oa_queue->Pop(&s)) eng.PushOaSample(s);
    const std::int64_t foreign = rx.foreign_commands.load(std::memory_order_relaxed);
    if (foreign != foreign_seen) {  // another engine drives the laser: stop our shot
      foreign_seen = foreign;
      eng.ReportForeignCommand();
    }

    const engine::StepOutput out = eng.Step(now_us);

    cmd.utime = now_us;
    cmd.seq = seq++;
    cmd.shot_id = eng.state() == engine::EngineState::kIdle ? 0 : eng.record().request.shot_id;
    cmd.power_mw = out.power_mw;
    cmd.drive_level = out.drive_level;
    cmd.state = static_cast<int8_t>(out.state);
    const int n = cmd.encode(buf.data(), 0, static_cast<int>(buf.size()));
    if (n > 0) tx.publish(aom_channel, buf.data(), static_cast<unsigned int>(n));

    if (out.shot_ended) push_result(now_us);
    if (eng.state() != last_state || cycle % status_every == 0) push_status(now_us);
    last_state = eng.state();
    ++cycle;
    next_ns += period_ns;
    if (stop_ns && woke_ns >= stop_ns) g_stop.store(true);
  }

  // Leave the laser off: a last zero command, then the hardware watchdog.
  cmd.utime = MonotonicUs();
  cmd.seq = seq++;
  cmd.power_mw = 0.0;
  cmd.drive_level = 0.0;
  cmd.state = static_cast<int8_t>(engine::EngineState::kIdle);
  tx.publish(kAomCommandChannel, &cmd);
  // A shot still running ends as a fault with its result; then a last status.
  if (eng.state() == engine::EngineState::kCalibrating || eng.state() == engine::EngineState::kControlling) {
    eng.Abort("engine stopped during the shot");
    if (eng.Step(MonotonicUs()).shot_ended) push_result(MonotonicUs());
  }
  for (int i = 0; i < 100 && result_pending; ++i) {  // up to 100 ms for the outbox to drain
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    push_result(MonotonicUs());
  }
  if (result_pending) ++results_dropped;
  push_status(MonotonicUs());
  publisher_stop.store(true);
  receive.join();
  publisher.join();
  if (results_dropped > 0) {
    std::fprintf(stderr, "retherm-engine: %lld shot results or rejections could not be published (outbox full)\n",
                 static_cast<long long>(results_dropped));
  }
  std::printf("retherm-engine: stopped after %lld cycles; wake-up latency p50 %.0f us, p99 %.0f us, max %.0f us, "
              "%lld missed periods; OA samples %lld (lost %lld, queue overflow %lld); "
              "OA one-way LCM latency p50 %.0f us, p99 %.0f us, max %.0f us\n",
              static_cast<long long>(stats.count()), stats.QuantileUs(0.5), stats.QuantileUs(0.99), stats.max_us(),
              static_cast<long long>(overruns), static_cast<long long>(eng.oa_samples_received()),
              static_cast<long long>(eng.oa_samples_lost()), static_cast<long long>(rx.oa_overflow.load()),
              rx.transit.QuantileUs(0.5), rx.transit.QuantileUs(0.99), rx.transit.max_us());
  return 0;
}

}  // namespace
}  // namespace retherm::apps

int main(int argc, char** argv) {
  return retherm::apps::GuardedMain("retherm-engine", retherm::apps::Run, argc, argv);
}
