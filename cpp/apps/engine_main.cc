// retherm-engine: the 1 kHz closed-loop engine over LCM.
//
// Threads: a receive thread (LCM handle loop: OA samples, shot requests,
// operator commands) hands data to the control thread through lock-free
// SPSC queues and rings a futex doorbell when a sample completes a group of
// the probe's pulses; the control thread (SCHED_FIFO, memory locked where
// allowed) sleeps until then or until a 1 ms backstop deadline phase-locked
// to the probe (probe_lock.h), runs the core Engine and publishes the AOM
// command; a publisher thread sends results and status, so that encoding
// them never delays a control period.

#include <csignal>
#include <random>
#include <cstdio>
#include <iostream>
#include <thread>
#include <type_traits>

#include <CLI/CLI.hpp>
#include <lcm/lcm-cpp.hpp>

#include "app_main.h"
#include "channels.h"
#include "doorbell.h"
#include "lcm_decode.h"
#include "lcm_session.h"
#include "loop_timing.h"
#include "probe_lock.h"
#include "protocol_checks.h"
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
  std::int64_t oa_samples = 0, oa_lost = 0, oa_duplicates = 0, oa_rejected = 0;
  std::int64_t foreign_commands = 0;
  std::int64_t undecodable = 0;
  std::int64_t source_id = 0;
  bool realtime = false;
  retherm::loop_timing_t timing{};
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
  retherm::loop_timing_t timing{};  // of the shot (kResult)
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

/// `now_ns` minus a sender's microsecond stamp, in ns; a stamp that cannot
/// be on this host's monotonic clock (overflow) gives INT64_MAX.
std::int64_t SinceUsStampNs(std::int64_t now_ns, std::int64_t stamp_us) {
  constexpr std::int64_t kLimitUs = std::numeric_limits<std::int64_t>::max() / 2000;
  if (stamp_us <= -kLimitUs || stamp_us >= kLimitUs) return std::numeric_limits<std::int64_t>::max();
  return now_ns - stamp_us * 1000;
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
    m.controller_used = 0;
    m.fallback_ms = m.estimated_tau_ms = m.estimated_kappa_c_per_mw = nan;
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
  m.controller_used = static_cast<int8_t>(r.controller_used);
  m.controller_reason = r.controller_reason.data();
  m.fallback_ms = r.fallback_ms;
  m.estimated_tau_ms = r.estimated_tau_ms;
  m.estimated_kappa_c_per_mw = r.estimated_kappa_c_per_mw;
  m.timing = o.timing;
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
  m.oa_duplicates = s.oa_duplicates;
  m.oa_rejected = s.oa_rejected;
  m.foreign_commands = s.foreign_commands;
  m.undecodable = s.undecodable;
  m.source_id = s.source_id;
  m.realtime = s.realtime;
  m.timing = s.timing;
  return m;
}

/// The receive side: LCM handlers that only decode, validate and enqueue.
class Receiver {
 public:
  Receiver(lcm::LCM* lcm, const engine::EngineConfig* config, SpscQueue<ReceivedSample, 512>* oa,
           Doorbell* bell, SpscQueue<Command, 16>* commands)
      : lcm_(lcm), config_(config), oa_(oa), bell_(bell), commands_(commands) {}

  void OnOa(const retherm::oa_sample_t* msg) {
    if (!ProbeLock::PlausibleSeq(msg->seq)) {  // not a probe's pulse counter: dropped, counted
      undecodable.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    ReceivedSample r;
    r.receipt_ns = MonotonicNs();
    r.probe_us = msg->utime;
    r.sample.seq = msg->seq;
    r.sample.amplitude = msg->amplitude;
    r.sample.pulse_energy_uj = msg->pulse_energy_uj;
    r.sample.receipt_us = r.receipt_ns / 1000;
    const std::int64_t transit_ns = SinceUsStampNs(r.receipt_ns, msg->utime);  // same host, same CLOCK_MONOTONIC
    if (transit_ns > -1000000000 && transit_ns < 1000000000) transit.Add(transit_ns);
    if (!oa_->Push(r)) ++oa_overflow;
    // Wake the control thread when this pulse makes a step due, or at once
    // for an invalid one (the laser goes off without waiting for the step).
    if (ProbeLock::Rings(msg->seq, last_seq_, config_->calibration.average_window) || !oa::IsValid(r.sample)) {
      bell_->Ring();
    }
    last_seq_ = msg->seq;
  }

  void OnShot(const retherm::shot_request_t* msg) {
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

  void OnCommand(const retherm::engine_command_t* msg) {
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
  void OnAom(const retherm::aom_command_t* msg) {
    if (msg->source_id != source_id) {
      foreign_source.store(msg->source_id);
      ++foreign_commands;
    }
  }
  void OnStatus(const retherm::engine_status_t* msg) {
    if (msg->source_id != source_id) {
      foreign_source.store(msg->source_id);
      ++foreign_status;
    }
  }

  /// The LCM handler of every channel: decodes without trusting the sender
  /// (lcm_decode.h); a message that does not decode is counted and dropped.
  template <typename Message, void (Receiver::*Handle)(const Message*)>
  void OnRaw(const lcm::ReceiveBuffer* rbuf) {
    Message m{};
    bool plausible = true;
    if constexpr (std::is_same_v<Message, retherm::engine_status_t>) {
      plausible = rbuf != nullptr && status_layout_.Plausible(static_cast<const std::uint8_t*>(rbuf->data),
                                                              rbuf->data_size);
    }
    if (!plausible || !Decode(rbuf, &m)) {
      undecodable.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    (this->*Handle)(&m);
  }

  std::int64_t source_id = 0;
  std::atomic<std::int64_t> undecodable{0};  // messages on our channels that did not decode
  std::atomic<std::int64_t> foreign_commands{0}, foreign_status{0}, foreign_source{0};
  std::atomic<std::int64_t> oa_overflow{0};
  LatencyStats transit;  // OA sample one-way LCM latency; read only after the receive thread ends

 private:
  lcm::LCM* lcm_;
  const engine::EngineConfig* config_;
  SpscQueue<ReceivedSample, 512>* oa_;
  Doorbell* bell_;
  SpscQueue<Command, 16>* commands_;
  const OneStringLayout<retherm::engine_status_t, &retherm::engine_status_t::fault_reason> status_layout_;
  std::int64_t last_seq_ = -1;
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
  std::string tick = "probe";
  double slack_us = 400.0;  // beyond the next group's first pulse (333 us): that one reports a lost last pulse
  app.add_option("--tick", tick,
                 "what runs a control step: 'probe' (the last OA pulse of each millisecond, a 1 ms clock as "
                 "backstop) or 'clock' (a free-running 1 ms clock, for comparison)")
      ->check(CLI::IsMember({"probe", "clock"}))
      ->capture_default_str();
  app.add_option("--lock-slack-us", slack_us,
                 "backstop: a step runs on what arrived this long after the expected arrival of the "
                 "millisecond's last OA pulse, us")
      ->check(CLI::Range(20.0, 900.0))
      ->capture_default_str();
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
  auto oa_queue = std::make_unique<SpscQueue<ReceivedSample, 512>>();
  auto commands = std::make_unique<SpscQueue<Command, 16>>();
  const std::size_t trace_capacity = eng.record().trace.capacity();
  auto outbox = std::make_unique<Outbox>(trace_capacity);
  Doorbell bell;

  Receiver rx(&lcm, &eng.config(), oa_queue.get(), &bell, commands.get());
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
  SubscribeRaw<Receiver, &Receiver::OnRaw<retherm::oa_sample_t, &Receiver::OnOa>>(lcm, kOaSampleChannel, &rx);
  SubscribeRaw<Receiver, &Receiver::OnRaw<retherm::shot_request_t, &Receiver::OnShot>>(lcm, kShotRequestChannel, &rx);
  SubscribeRaw<Receiver, &Receiver::OnRaw<retherm::engine_command_t, &Receiver::OnCommand>>(lcm, kEngineCommandChannel,
                                                                                          &rx);
  SubscribeRaw<Receiver, &Receiver::OnRaw<retherm::aom_command_t, &Receiver::OnAom>>(lcm, kAomCommandChannel, &rx);
  SubscribeRaw<Receiver, &Receiver::OnRaw<retherm::engine_status_t, &Receiver::OnStatus>>(lcm, kEngineStatusChannel,
                                                                                        &rx);

  std::printf("retherm-engine: %s, Kp %.4g mW/degC, Ti %.4g ms, Td %.4g ms, P_max %.4g mW, LCM %s\n",
              config.source.c_str(), config.pid.kp_mw_per_c, config.pid.ti_s * 1e3, config.pid.td_s * 1e3,
              config.limits.power_max_mw, url.c_str());
  std::fflush(stdout);

  std::thread receive([&] {
    while (!g_stop.load()) {
      int rc = -1;
      try {  // nothing a sender can do may end the engine (the handlers do not throw; LCM might)
        rc = lcm.handleTimeout(50);
      } catch (...) {
        rx.undecodable.fetch_add(1, std::memory_order_relaxed);
      }
      if (rc < 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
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
  const int window = config.calibration.average_window;
  ProbeLock lock(window, period_ns, std::llround(slack_us * 1e3), start_ns, tick == "probe");
  std::printf("retherm-engine: control step %s\n",
              tick == "probe" ? "on the last OA pulse of each millisecond (1 ms backstop clock)"
                              : "on a free-running 1 ms clock (--tick clock)");
  std::fflush(stdout);
  std::array<ReceivedSample, ProbeLock::kCapacity> taken{};
  LatencyStats stats;
  auto run_timing = std::make_unique<LoopTiming>();   // since start
  auto shot_timing = std::make_unique<LoopTiming>();  // of the current shot
  std::int64_t cycle = 0, seq = 0;
  std::array<std::array<std::int64_t, 3>, 256> stall_us{};  // {time, wake-up latency, periods missed}
  std::size_t stall_count = 0;
  std::int64_t missed_before = 0;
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
    o->timing = shot_timing->Summary();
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
    s.overruns = lock.missed_periods();
    s.oa_samples = eng.oa_samples_received();
    s.oa_lost = eng.oa_samples_lost();
    s.oa_duplicates = eng.oa_duplicates();
    s.oa_rejected = eng.oa_samples_rejected();
    s.foreign_commands = rx.foreign_commands.load(std::memory_order_relaxed);
    s.undecodable = rx.undecodable.load(std::memory_order_relaxed);
    s.source_id = source_id;
    s.realtime = rt.fifo;
    s.timing = run_timing->Summary();
    outbox->CommitPush();
  };
  auto reject_busy = [&](const engine::ShotRequest& request, std::int64_t now_us) {
    if (Outgoing* o = outbox->BeginPush()) {
      o->kind = Outgoing::kRejected;
      o->shot_id = request.shot_id;
      o->aim_c = request.aim_c;
      o->utime = now_us;
      std::snprintf(o->reason, sizeof o->reason, "engine busy or faulted (state %s%s%s); send RESET first",
                    engine::ToString(eng.state()), eng.fault_reason()[0] ? ": " : "", eng.fault_reason());
      outbox->CommitPush();
    } else {
      ++results_dropped;
    }
  };

  // The OA timeout is watched between steps too: the control thread also
  // wakes at the instant it passes, and a silent probe turns the laser off
  // then, not at the next step.
  const std::int64_t oa_timeout_ns = std::llround(config.supervisor.oa_timeout_ms * 1e6);
  std::int64_t last_arrival_ns = 0, shot_started_ns = 0;
  auto publish_off_now = [&](engine::EngineState state) {
    cmd.seq = seq++;
    cmd.power_mw = 0.0;
    cmd.drive_level = 0.0;
    cmd.state = static_cast<int8_t>(state);
    cmd.utime = MonotonicUs();
    const int len = cmd.encode(buf.data(), 0, static_cast<int>(buf.size()));
    if (len > 0) tx.publish(aom_channel, buf.data(), static_cast<unsigned int>(len));
  };

  while (!g_stop.load()) {
    // Sleep until a step is due: the last pulse of the next millisecond's
    // group has arrived (the receive thread rings), or the backstop deadline.
    StepTrigger trigger = StepTrigger::kNone;
    while (true) {
      const std::uint32_t rung = bell.Peek();
      ReceivedSample r;
      bool off_now = false;
      while (oa_queue->Pop(&r)) {
        off_now = eng.CheckSampleNow(r.sample) || off_now;
        lock.Add(r);
        last_arrival_ns = std::max(last_arrival_ns, r.receipt_ns);
      }
      if (off_now) {  // an invalid sample: the laser off now; the next step reports the shot's end
        publish_off_now(eng.state());
        push_status(MonotonicNs() / 1000);
      }
      const std::int64_t now_ns = MonotonicNs();
      trigger = lock.Due(now_ns);
      if (trigger != StepTrigger::kNone || g_stop.load()) break;
      std::int64_t wake_ns = lock.deadline_ns();
      const engine::EngineState st = eng.state();
      if (st == engine::EngineState::kCalibrating || st == engine::EngineState::kControlling) {
        const std::int64_t timeout_at_ns = std::max(last_arrival_ns, shot_started_ns) + oa_timeout_ns + 1000;
        if (now_ns >= timeout_at_ns) {
          if (eng.CheckOaTimeout(now_ns / 1000, last_arrival_ns / 1000)) {
            publish_off_now(eng.state());  // the laser off now; the next step reports the shot's end
            push_status(now_ns / 1000);
            continue;
          }
        } else {
          wake_ns = std::min(wake_ns, timeout_at_ns);
        }
      }
      bell.WaitUntil(rung, wake_ns);
    }
    if (trigger == StepTrigger::kNone) break;
    const std::int64_t woke_ns = MonotonicNs();
    const std::int64_t deadline_ns = lock.deadline_ns();
    const int n = lock.Take(trigger, woke_ns, taken.data());
    // Wake-up latency: from the arrival that made the step due, or from the deadline.
    std::int64_t wake_ns = -1;
    if (lock.has_trigger_sample()) {
      wake_ns = woke_ns - lock.trigger_sample().receipt_ns;
    } else if (trigger == StepTrigger::kClock) {
      wake_ns = woke_ns - deadline_ns;
    }
    if (wake_ns >= 0) stats.Add(wake_ns);
    // Host stalls (a wake-up over 0.5 ms late, or periods without a step), kept for the exit report.
    const std::int64_t missed_now = lock.missed_periods();
    if ((wake_ns > 500000 || missed_now != missed_before) && stall_count < stall_us.size()) {
      stall_us[stall_count] = {woke_ns / 1000, std::max<std::int64_t>(wake_ns, 0) / 1000, missed_now - missed_before};
      ++stall_count;
    }
    missed_before = missed_now;
    const std::int64_t now_us = woke_ns / 1000;

    if (result_pending) push_result(now_us);
    // Operator commands act in this step; a shot starts after it, so that its
    // calibration begins with the next millisecond's group of pulses.
    Command c;
    bool start_shot = false;
    engine::ShotRequest request;
    while (commands->Pop(&c)) {
      if (c.kind == Command::kShot) {
        if (start_shot) {  // two requests in one period: the first wins
          reject_busy(c.request, now_us);
        } else {
          start_shot = true;
          request = c.request;
        }
      } else if (c.kind == Command::kAbort) {
        eng.Abort();
      } else {
        (void)eng.Reset();
      }
    }
    for (int i = 0; i < n; ++i) eng.PushOaSample(taken[static_cast<size_t>(i)].sample);
    const std::int64_t foreign = rx.foreign_commands.load(std::memory_order_relaxed);
    if (foreign != foreign_seen) {  // another engine drives the laser: stop our shot
      foreign_seen = foreign;
      eng.ReportForeignCommand();
    }

    const std::int64_t control_ns = MonotonicNs();  // the control instant
    const engine::StepOutput out = eng.Step(control_ns / 1000);

    cmd.seq = seq++;
    cmd.shot_id = eng.state() == engine::EngineState::kIdle ? 0 : eng.record().request.shot_id;
    cmd.power_mw = out.power_mw;
    cmd.drive_level = out.drive_level;
    cmd.state = static_cast<int8_t>(out.state);
    const std::int64_t publish_ns = MonotonicNs();
    cmd.utime = publish_ns / 1000;
    const int len = cmd.encode(buf.data(), 0, static_cast<int>(buf.size()));
    if (len > 0) tx.publish(aom_channel, buf.data(), static_cast<unsigned int>(len));

    // Timing of this step: the age of the samples the engine averaged (the
    // newest `window` of this step), and the latency from the pulse that
    // completed the group to the command.
    const bool in_shot = out.state == engine::EngineState::kControlling;
    run_timing->CountStep(trigger);
    if (in_shot) shot_timing->CountStep(trigger);
    for (int i = std::max(0, n - window); i < n; ++i) {
      const std::int64_t age_ns = SinceUsStampNs(control_ns, taken[static_cast<size_t>(i)].probe_us);
      if (age_ns <= -1000000000 || age_ns >= 1000000000) continue;  // not the engine's clock
      run_timing->AddSampleAge(age_ns);
      if (in_shot) shot_timing->AddSampleAge(age_ns);
    }
    if (lock.has_trigger_sample()) {
      const ReceivedSample& t = lock.trigger_sample();
      const std::int64_t s2c_ns = SinceUsStampNs(publish_ns, t.probe_us);
      const std::int64_t a2c_ns = publish_ns - t.receipt_ns;
      if (s2c_ns > -1000000000 && s2c_ns < 1000000000) {
        run_timing->AddSampleToCommand(s2c_ns);
        if (in_shot) shot_timing->AddSampleToCommand(s2c_ns);
      }
      run_timing->AddArrivalToCommand(a2c_ns);
      if (in_shot) shot_timing->AddArrivalToCommand(a2c_ns);
    }

    if (out.shot_ended) push_result(now_us);
    if (start_shot) {
      if (result_pending) {  // the previous result never left: it is lost with the new shot
        ++results_dropped;
        result_pending = false;
      }
      if (eng.StartShot(request, now_us)) {
        shot_timing->Reset();
        shot_started_ns = woke_ns;
      } else {
        reject_busy(request, now_us);
      }
    }
    if (eng.state() != last_state || cycle % status_every == 0) push_status(now_us);
    last_state = eng.state();
    ++cycle;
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
  const retherm::loop_timing_t tm = run_timing->Summary();
  std::printf("retherm-engine: tick %s: %lld steps on the last OA pulse of their millisecond, %lld on a lost pulse, "
              "%lld on the backstop clock; sample age at the control instant mean %.1f us, p50 %.0f us, p99 %.0f us, "
              "max %.0f us; OA publication -> AOM publication p50 %.0f us, p99 %.0f us, max %.0f us; "
              "OA arrival -> AOM publication p50 %.0f us, p99 %.0f us, max %.0f us\n",
              tick.c_str(), static_cast<long long>(tm.steps_on_sample), static_cast<long long>(tm.steps_on_lost_pulse),
              static_cast<long long>(tm.steps_on_clock), tm.sample_age_mean_us, tm.sample_age_p50_us,
              tm.sample_age_p99_us, tm.sample_age_max_us, tm.sample_to_command_p50_us, tm.sample_to_command_p99_us,
              tm.sample_to_command_max_us, tm.arrival_to_command_p50_us, tm.arrival_to_command_p99_us,
              tm.arrival_to_command_max_us);
  for (std::size_t i = 0; i < stall_count; ++i) {
    std::printf("retherm-engine: stall at %lld us (CLOCK_MONOTONIC): wake-up %lld us late, %lld periods missed\n",
                static_cast<long long>(stall_us[i][0]), static_cast<long long>(stall_us[i][1]),
                static_cast<long long>(stall_us[i][2]));
  }
  std::printf("retherm-engine: stopped after %lld cycles; wake-up latency p50 %.0f us, p99 %.0f us, p99.9 %.0f us, "
              "max %.0f us, "
              "%lld missed periods; OA samples %lld (lost %lld, queue overflow %lld); "
              "OA one-way LCM latency p50 %.0f us, p99 %.0f us, max %.0f us\n",
              static_cast<long long>(stats.count()), stats.QuantileUs(0.5), stats.QuantileUs(0.99),
              stats.QuantileUs(0.999), stats.max_us(), static_cast<long long>(lock.missed_periods()), static_cast<long long>(eng.oa_samples_received()),
              static_cast<long long>(eng.oa_samples_lost()), static_cast<long long>(rx.oa_overflow.load()),
              rx.transit.QuantileUs(0.5), rx.transit.QuantileUs(0.99), rx.transit.max_us());
  return 0;
}

}  // namespace
}  // namespace retherm::apps

int main(int argc, char** argv) {
  return retherm::apps::GuardedMain("retherm-engine", retherm::apps::Run, argc, argv);
}
