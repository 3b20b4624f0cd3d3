#include "aom_receiver.h"

#include "lcm_decode.h"
#include "lcm_translate.h"
#include "retherm/aom_command_t.hpp"

namespace retherm::apps {

void AomReceiver::OnAomAt(const lcm::ReceiveBuffer* rbuf, std::int64_t receipt_us) {
  retherm::aom_command_t msg{};
  if (!Decode(rbuf, &msg)) {
    ++undecodable;
    return;
  }
  const AomEvent e = ToAomEvent(msg, receipt_us);
  // Same host, same CLOCK_MONOTONIC; a stamp further than 1 s off is not comparable (and cannot overflow).
  if (msg.utime > e.t_us - 1000000 && msg.utime < e.t_us + 1000000) transit.Add((e.t_us - msg.utime) * 1000);
  if (!queue_->Push(e)) ++overflow;
  ++received;
}

}  // namespace retherm::apps
