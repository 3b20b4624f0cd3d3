// libFuzzer target: arbitrary text as an engine config. The loader either
// refuses it with std::invalid_argument (whose message names a field or the
// TOML error) or returns a config that validates, builds an engine and runs a
// shot that never commands above the power limit. Any other exception, crash,
// hang or sanitizer report is a finding.

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <string_view>

#include "retherm/engine/engine.h"
#include "retherm/io/config_toml.h"

namespace {
// A broken invariant: say which, then abort (libFuzzer keeps the input).
#define Require(ok) RequireAt((ok), #ok, __LINE__)
void RequireAt(bool ok, const char* what, int line) {
  if (!ok) {
    std::fprintf(stderr, "invariant broken at line %d: %s\n", line, what);
    std::abort();
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  retherm::engine::EngineConfig config;
  try {
    config = retherm::io::ParseEngineConfig(text, "fuzz.toml");
  } catch (const std::invalid_argument& e) {
    Require(std::string(e.what()).size() > 0);
    return 0;
  }
  retherm::engine::Engine eng(config);  // a loaded config is valid: must not throw
  retherm::engine::ShotRequest r;
  r.shot_id = 1;
  r.aim_c = std::min(40.0, config.limits.temperature_max_c - 1.0);
  r.duration_ms = 20.0;
  if (!retherm::engine::ValidateShotRequest(r, eng.config()).empty() || !eng.StartShot(r, 0)) return 0;
  const retherm::oa::GrueneisenModel& g = eng.config().calibration.grueneisen;
  double t_c = eng.config().calibration.start_temperature_c;
  std::int64_t seq = 0;
  for (int k = 1; k <= 60; ++k) {
    for (int m = 0; m < eng.config().calibration.average_window; ++m) {
      retherm::oa::OaSample s;
      s.seq = seq++;
      s.amplitude = g.Gamma(t_c);
      s.pulse_energy_uj = 1.0;
      s.receipt_us = k * 1000 - 100;
      eng.PushOaSample(s);
    }
    const retherm::engine::StepOutput out = eng.Step(k * 1000);
    Require(std::isfinite(out.power_mw) && out.power_mw >= 0.0 && out.power_mw <= eng.config().limits.power_max_mw);
    t_c += 0.01 * out.power_mw;  // a crude site: enough to move the loop
  }
  return 0;
}
