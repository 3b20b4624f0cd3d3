#pragma once

// The engine's receive side: the LCM handlers of every channel the engine
// listens to. They only decode (without trusting the sender, lcm_decode.h),
// validate and enqueue for the control thread; a message that does not
// decode is counted and dropped. A shot request that fails validation is
// answered at once with a REJECTED result, from this thread.
//
// Ring the control thread's doorbell when an OA sample makes a step due
// (ProbeLock::Rings) or is invalid (the laser goes off without waiting).

#include <atomic>
#include <cstdint>
#include <lcm/lcm-cpp.hpp>

#include "doorbell.h"
#include "engine_queues.h"
#include "lcm_decode.h"
#include "realtime.h"
#include "retherm/aom_command_t.hpp"
#include "retherm/engine/engine_config.h"
#include "retherm/engine_command_t.hpp"
#include "retherm/engine_status_t.hpp"
#include "retherm/interlock_t.hpp"
#include "retherm/laser_monitor_t.hpp"
#include "retherm/oa_sample_t.hpp"
#include "retherm/shot_request_t.hpp"

namespace retherm::apps {

class EngineReceiver {
 public:
  /// Rejections are published on `lcm`; none of the pointers is owned.
  EngineReceiver(lcm::LCM* lcm, const engine::EngineConfig* config, OaQueue* oa, Doorbell* bell,
                 CommandQueue* commands) noexcept
      : lcm_(lcm), config_(config), oa_(oa), bell_(bell), commands_(commands) {}

  /// Subscribes the handlers to their channels on `lcm` (channels.h).
  void SubscribeAll(lcm::LCM& lcm);

  void OnOa(const retherm::oa_sample_t* msg) { OnOaAt(msg, MonotonicNs()); }
  /// OnOa with the receipt time given, ns on CLOCK_MONOTONIC.
  void OnOaAt(const retherm::oa_sample_t* msg, std::int64_t receipt_ns);
  void OnShot(const retherm::shot_request_t* msg);
  void OnCommand(const retherm::engine_command_t* msg);
  /// AOM commands and status messages of other engines (another source_id).
  void OnAom(const retherm::aom_command_t* msg);
  void OnStatus(const retherm::engine_status_t* msg);
  /// The laser bridge's report of a command it applied: ours go to `monitor`.
  void OnMonitor(const retherm::laser_monitor_t* msg);
  /// The bridge's interlock message: to `interlocks`, and the control thread
  /// woken (a released foot switch turns the laser off without waiting for
  /// the step).
  void OnInterlock(const retherm::interlock_t* msg) { OnInterlockAt(msg, MonotonicNs()); }
  void OnInterlockAt(const retherm::interlock_t* msg, std::int64_t receipt_ns);

  /// The LCM handler of every channel: decodes, then hands the message on.
  template <typename Message, void (EngineReceiver::*Handle)(const Message*)>
  void OnRaw(const lcm::ReceiveBuffer* rbuf) {
    Message m{};
    bool plausible = true;
    if constexpr (std::is_same_v<Message, retherm::engine_status_t>) {
      plausible =
          rbuf != nullptr && status_layout_.Plausible(static_cast<const std::uint8_t*>(rbuf->data), rbuf->data_size);
    }
    if (!plausible || !Decode(rbuf, &m)) {
      undecodable.fetch_add(1, std::memory_order_relaxed);
      return;
    }
    (this->*Handle)(&m);
  }

  std::int64_t source_id = 0;            ///< this engine's: set before subscribing
  MonitorQueue* monitor = nullptr;       ///< where our commands' laser-monitor reports go (none: dropped)
  InterlockQueue* interlocks = nullptr;  ///< where interlock messages go (none: dropped)
  std::atomic<std::int64_t> interlock_messages{0}, interlock_overflow{0};
  std::atomic<std::int64_t> monitor_reports{0}, monitor_overflow{0};
  std::atomic<std::int64_t> undecodable{0};  ///< messages on our channels that did not decode
  std::atomic<std::int64_t> foreign_commands{0}, foreign_status{0}, foreign_source{0};
  std::atomic<std::int64_t> oa_overflow{0};  ///< OA samples the full queue refused
  LatencyStats transit;                      ///< OA sample one-way LCM latency; read only after the receive thread ends

 private:
  lcm::LCM* lcm_;
  const engine::EngineConfig* config_;
  OaQueue* oa_;
  Doorbell* bell_;
  CommandQueue* commands_;
  const OneStringLayout<retherm::engine_status_t, &retherm::engine_status_t::fault_reason> status_layout_;
  std::int64_t last_seq_ = -1;
};

}  // namespace retherm::apps
