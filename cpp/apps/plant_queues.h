#pragma once

// What the plant's receive thread hands its probe thread: each AOM command,
// stamped on arrival, through the one SPSC queue (spsc_queue.h).

#include <cstdint>

#include "spsc_queue.h"

namespace retherm::apps {

/// One AOM command as the laser bridge received it.
struct AomEvent {
  std::int64_t t_us = 0;          ///< receipt, us on this host's CLOCK_MONOTONIC
  double drive_level = 0.0;       ///< AOM drive, 0..1
  std::int64_t source_id = 0;     ///< the sending engine
  std::int8_t state = 0;          ///< the engine's state (aom_command_t STATE_*)
  std::int64_t seq = 0;           ///< the command's counter (aom_command_t seq)
  std::int64_t utime = 0;         ///< its publication stamp (aom_command_t utime), us
  std::int32_t valid_for_us = 0;  ///< its lease (aom_command_t valid_for_us), us; 0: none
};

using AomQueue = SpscQueue<AomEvent, 1024>;

}  // namespace retherm::apps
