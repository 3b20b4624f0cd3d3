#pragma once

// The plant's receive side: the LCM handler of RETHERM_AOM_COMMAND. It
// decodes without trusting the sender (lcm_decode.h), stamps each command on
// arrival and queues it for the probe thread; a message that does not decode
// is counted and dropped.

#include <atomic>
#include <cstdint>
#include <lcm/lcm-cpp.hpp>

#include "plant_queues.h"
#include "realtime.h"

namespace retherm::apps {

class AomReceiver {
 public:
  explicit AomReceiver(AomQueue* queue) noexcept : queue_(queue) {}

  /// The handler (SubscribeRaw): one received buffer, stamped `receipt_us` now.
  void OnAom(const lcm::ReceiveBuffer* rbuf) { OnAomAt(rbuf, MonotonicUs()); }
  /// The same with the receipt time given.
  void OnAomAt(const lcm::ReceiveBuffer* rbuf, std::int64_t receipt_us);

  std::atomic<std::int64_t> received{0}, overflow{0}, undecodable{0};
  // Age of each AOM command when the laser applies it (at its receipt: the
  // site is integrated exactly from that instant): engine publication to
  // receipt on the same CLOCK_MONOTONIC. Read after the receive thread ends.
  LatencyStats transit;

 private:
  AomQueue* queue_;
};

}  // namespace retherm::apps
