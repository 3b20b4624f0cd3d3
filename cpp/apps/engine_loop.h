#pragma once

// The engine's control thread: sleeps until a control step is due (the
// receive thread rings when the last OA pulse of a millisecond's group has
// arrived; a backstop deadline phase-locked to the probe otherwise,
// probe_lock.h), runs the core Engine on the samples of that step, publishes
// the AOM command on its own LCM instance, and leaves results and status in
// the outbox for the publisher thread, and the shot's new trace rows in the
// telemetry queue (telemetry.h). An invalid sample or a silent probe turns
// the laser off between steps. Run() neither allocates, throws nor does I/O
// other than the AOM command's send.

#include <array>
#include <atomic>
#include <cstdint>
#include <lcm/lcm-cpp.hpp>
#include <string>

#include "doorbell.h"
#include "engine_queues.h"
#include "engine_receiver.h"
#include "loop_timing.h"
#include "realtime.h"
#include "retherm/aom_command_t.hpp"
#include "retherm/engine/engine.h"
#include "retherm/engine/probe_lock.h"
#include "telemetry.h"

namespace retherm::apps {

using engine::ProbeLock;
using engine::ReceivedSample;
using engine::StepTrigger;

struct ControlLoopOptions {
  std::int64_t start_ns = 0;       ///< the loop's start, CLOCK_MONOTONIC
  std::int64_t stop_ns = 0;        ///< stop by itself at this instant (0: only when told)
  std::int64_t slack_ns = 400000;  ///< backstop slack after a group's expected last pulse
  bool follow_probe = true;        ///< false: a free-running 1 ms clock (--tick clock)
  double status_hz = 10.0;         ///< engine status rate
  std::int64_t source_id = 0;      ///< this engine's id in its commands and status
  bool realtime = false;           ///< whether the thread runs SCHED_FIFO (reported in status)
};

class ControlLoop {
 public:
  /// None of the pointers is owned; `tx` is the control thread's own LCM;
  /// `telemetry` may be nullptr (no telemetry).
  ControlLoop(engine::Engine* eng, EngineReceiver* rx, OaQueue* oa, CommandQueue* commands, Outbox* outbox,
              Doorbell* bell, lcm::LCM* tx, const ControlLoopOptions& options, TelemetryTap* telemetry = nullptr);

  /// The queue of laser-monitor reports the receiver fills (rx->monitor);
  /// without one the engine never learns the dead time.
  void set_monitor_queue(MonitorQueue* q) { monitor_ = q; }
  /// The queue of interlock messages the receiver fills (rx->interlocks).
  void set_interlock_queue(InterlockQueue* q) { interlocks_ = q; }

  /// Steps until `*stop` is set (or options.stop_ns passes, which sets it).
  void Run(std::atomic<bool>* stop);

  /// After Run(): a last zero command, the running shot (if any) ended as a
  /// fault with its result, a last status.
  void Finish();

  /// Prints the run's timing, stalls and counters on stdout, and the results
  /// that could not be published on stderr. After the other threads ended.
  void Report(const char* tick) const;

 private:
  static constexpr std::size_t kMaxStalls = 256;

  StepTrigger WaitForStep(const std::atomic<bool>& stop);
  void DrainSamples();
  /// The laser bridge's reports of our commands, matched with the steps that
  /// sent them: the loop's dead time (engine/dead_time.h).
  void DrainMonitor(std::int64_t now_us);
  /// The interlock messages received so far into the engine; one that ends
  /// the shot turns the laser off at once.
  void DrainInterlocks();
  std::int64_t RunStep(StepTrigger trigger);
  void CountWakeUp(StepTrigger trigger, std::int64_t woke_ns, std::int64_t deadline_ns);
  bool TakeCommands(std::int64_t now_us, engine::ShotRequest* request);
  void RecordTiming(StepTrigger trigger, int n, bool in_shot, std::int64_t control_ns, std::int64_t publish_ns);
  void StartShot(const engine::ShotRequest& request, std::int64_t woke_ns, std::int64_t now_us);
  /// Publishes an AOM command; returns its seq.
  /// `valid_for_us` 0: the config's maximum lease (commands of no power).
  std::int64_t PublishAom(double power_mw, double drive_level, engine::EngineState state, std::int64_t utime,
                          double valid_for_us = 0.0);
  void PublishOffNow();
  void PushResult(std::int64_t now_us);
  void PushStatus(std::int64_t now_us);
  void RejectBusy(const engine::ShotRequest& request, std::int64_t now_us);
  void Reject(const engine::ShotRequest& request, std::int64_t now_us, const char* why);

  engine::Engine* eng_;
  EngineReceiver* rx_;
  OaQueue* oa_;
  CommandQueue* commands_;
  Outbox* outbox_;
  Doorbell* bell_;
  lcm::LCM* tx_;
  TelemetryTap* telemetry_;
  ControlLoopOptions options_;
  std::int64_t status_every_;
  std::int64_t oa_timeout_ns_;
  int window_;

  ProbeLock lock_;
  std::array<ReceivedSample, ProbeLock::kCapacity> taken_{};
  LatencyStats stats_;      // wake-up latency
  LoopTiming run_timing_;   // since start
  LoopTiming shot_timing_;  // of the current shot
  std::int64_t cycle_ = 0;
  std::array<std::array<std::int64_t, 3>, kMaxStalls> stalls_{};  // {time us, wake-up latency us, periods missed}
  std::size_t stall_count_ = 0;
  std::int64_t missed_before_ = 0;
  engine::EngineState last_state_;
  std::int64_t last_arrival_ns_ = 0, shot_started_ns_ = 0;
  std::int64_t results_dropped_ = 0;
  std::int64_t foreign_seen_ = 0;
  bool result_pending_ = false;  // a shot's end that found the outbox full

  /// What each recent command was, by its seq modulo kLedger: its step and
  /// the probe's stamp of that step's last sample (-1: a step not on a
  /// sample), for the dead time of the laser monitor's report.
  static constexpr std::size_t kLedger = 256;
  struct LedgerEntry {
    std::int64_t seq = -1, step_index = -1, reference_us = -1, published_us = 0;
  };
  std::array<LedgerEntry, kLedger> ledger_{};
  MonitorQueue* monitor_ = nullptr;
  InterlockQueue* interlocks_ = nullptr;
  LatencyStats actuation_;  // command publication -> applied by the laser

  std::int64_t aom_seq_ = 0;
  retherm::aom_command_t cmd_{};
  std::array<std::uint8_t, 256> buf_{};
  const std::string aom_channel_;  // built once: no allocation per period
};

}  // namespace retherm::apps
