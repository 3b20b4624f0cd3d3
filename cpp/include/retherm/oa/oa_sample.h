#pragma once

#include <cmath>
#include <cstdint>

namespace retherm::oa {

/// One OA probe pulse as the engine receives it.
struct OaSample {
  std::int64_t seq = 0;          ///< probe pulse counter
  double amplitude = 0.0;        ///< peak pressure amplitude, transducer units
  double pulse_energy_uj = 0.0;  ///< probe pulse energy, uJ
  std::int64_t receipt_us = 0;   ///< when the engine received it, us (engine clock)
};

/// Whether a sample can be a measurement at all: a finite, non-negative
/// pressure amplitude and a finite, positive pulse energy. (Whether its
/// temperature is possible for tissue is judged later, against the last one.)
inline bool IsValid(const OaSample& s) noexcept {
  return std::isfinite(s.amplitude) && s.amplitude >= 0.0 && std::isfinite(s.pulse_energy_uj) &&
         s.pulse_energy_uj > 0.0;
}

}  // namespace retherm::oa
