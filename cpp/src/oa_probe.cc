#include "retherm/plant/oa_probe.h"

#include "validation.h"

namespace retherm::plant {

void OaProbeParams::Validate() const {
  grueneisen.Validate();
  internal::RequireRange("probe.site_scale", site_scale, 0.0, 1e12, true);
  internal::RequireRange("probe.pulse_energy_uj", pulse_energy_uj, 0.0, 1e6, true);
  internal::RequireRange("probe.energy_jitter_rel", energy_jitter_rel, 0.0, 0.3, false, true);
  internal::RequireRange("probe.noise_c", noise_c, 0.0, 20.0);
}

OaProbe::OaProbe(const OaProbeParams& params) : params_(params), rng_(params.seed) { params_.Validate(); }

OaReading OaProbe::Fire(double temperature_c) {
  OaReading r;
  const double jitter = params_.energy_jitter_rel > 0.0 ? params_.energy_jitter_rel * normal_(rng_) : 0.0;
  const double noise = params_.noise_c > 0.0 ? params_.noise_c * normal_(rng_) : 0.0;
  r.pulse_energy_uj = params_.pulse_energy_uj * (1.0 + jitter);
  r.amplitude = params_.site_scale * params_.grueneisen.Gamma(temperature_c + noise) * r.pulse_energy_uj;
  return r;
}

}  // namespace retherm::plant
