#pragma once

#include <cstdint>

namespace retherm::oa {

/// One OA probe pulse as the engine receives it.
struct OaSample {
  std::int64_t seq = 0;            ///< probe pulse counter
  double amplitude = 0.0;          ///< peak pressure amplitude, transducer units
  double pulse_energy_uj = 0.0;    ///< probe pulse energy, uJ
  std::int64_t receipt_us = 0;     ///< when the engine received it, us (engine clock)
};

}  // namespace retherm::oa
