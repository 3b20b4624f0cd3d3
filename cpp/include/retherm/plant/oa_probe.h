#pragma once

#include <cstdint>
#include <random>

#include "retherm/oa/grueneisen.h"

namespace retherm::plant {

/// The OA probe: a 3 kHz pulsed laser whose pressure transients have a peak
/// amplitude
///
///   A = site_scale * Gamma(T + n_T) * E,   E = E0 (1 + jitter n_E),
///
/// n_T ~ N(0, noise_c^2) the measurement noise in degC equivalent and
/// n_E ~ N(0, 1) the relative pulse-energy jitter (the probe reports E).
struct OaProbeParams {
  oa::GrueneisenModel grueneisen;
  double site_scale = 1000.0;      ///< transducer units per uJ per unit Gamma (> 0)
  double pulse_energy_uj = 1.0;    ///< nominal E0, uJ (> 0)
  double energy_jitter_rel = 0.0;  ///< std of E/E0 - 1 (>= 0, < 0.3)
  double noise_c = 0.0;            ///< measurement noise, degC equivalent (>= 0)
  std::uint64_t seed = 1;
  void Validate() const;
};

struct OaReading {
  double amplitude = 0.0;
  double pulse_energy_uj = 0.0;
};

class OaProbe {
 public:
  explicit OaProbe(const OaProbeParams& params);
  /// One pulse on a site at `temperature_c`.
  OaReading Fire(double temperature_c);
  const OaProbeParams& params() const { return params_; }
  /// Change the measurement noise from the next pulse on (e.g. none while
  /// calibrating); a negative or non-finite value is ignored.
  void SetNoiseC(double noise_c) noexcept {
    if (noise_c >= 0.0 && noise_c <= 20.0) params_.noise_c = noise_c;
  }

 private:
  OaProbeParams params_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
};

}  // namespace retherm::plant
