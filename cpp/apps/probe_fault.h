#pragma once

// Faults of the OA probe, injected by the simulated plant for the safety
// tests (retherm-plant --inject ...): at a chosen time after the shot's loop
// started (the first AOM command in state CONTROLLING), the probe goes
// silent (and optionally comes back), sends non-finite, non-positive or
// physically impossible samples, duplicates or reorders its sequence
// numbers, or loses pulses. Pure logic on the outgoing message; no clock.

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include "retherm/aom_command_t.hpp"
#include "retherm/oa_sample_t.hpp"

namespace retherm::apps {

enum class ProbeFaultKind : int {
  kNone = 0,
  kSilence,        ///< no more samples (until resume_ms, if given)
  kNan,            ///< amplitude NaN
  kInf,            ///< amplitude +inf
  kZeroEnergy,     ///< pulse energy 0
  kNegative,       ///< amplitude negative
  kZeroAmplitude,  ///< amplitude 0: reads about -0.8 degC, impossible for heated tissue
  kSpike,          ///< amplitude x 1.6: tens of degC within 1/3 ms, impossible for tissue
  kDuplicate,      ///< the same sample (sequence number) sent twice
  kBack,           ///< the sequence number goes back by 5
  kGap,            ///< pulses fired but not sent (lost)
};

/// Parses a kind name as given on the command line ("" or "none" = kNone);
/// returns false for an unknown name.
inline bool ParseProbeFaultKind(const std::string& name, ProbeFaultKind* kind) {
  static const struct {
    const char* name;
    ProbeFaultKind kind;
  } kNames[] = {{"none", ProbeFaultKind::kNone},
                {"silence", ProbeFaultKind::kSilence},
                {"nan", ProbeFaultKind::kNan},
                {"inf", ProbeFaultKind::kInf},
                {"zero_energy", ProbeFaultKind::kZeroEnergy},
                {"negative", ProbeFaultKind::kNegative},
                {"zero_amplitude", ProbeFaultKind::kZeroAmplitude},
                {"spike", ProbeFaultKind::kSpike},
                {"duplicate", ProbeFaultKind::kDuplicate},
                {"back", ProbeFaultKind::kBack},
                {"gap", ProbeFaultKind::kGap}};
  for (const auto& n : kNames) {
    if (name == n.name) {
      *kind = n.kind;
      return true;
    }
  }
  return false;
}

inline const char* ProbeFaultKindNames() {
  return "silence, nan, inf, zero_energy, negative, zero_amplitude, spike, duplicate, back, gap";
}

struct ProbeFaultPlan {
  ProbeFaultKind kind = ProbeFaultKind::kNone;
  double at_ms = 20.0;     ///< after the loop start (first CONTROLLING command), ms
  int count = 1;           ///< samples affected (silence: ignored)
  double resume_ms = 0.0;  ///< silence only: the probe comes back after this long (0: never)
};

/// What to do with one outgoing sample.
struct ProbeFaultAction {
  bool send = true;         ///< publish it
  bool send_twice = false;  ///< publish it twice (duplicate)
  bool injected = false;    ///< the fault acted on this sample
};

class ProbeFaultInjector {
 public:
  explicit ProbeFaultInjector(const ProbeFaultPlan& plan) : plan_(plan) {}

  /// Every AOM command the laser applied: arms the plan at the first one in
  /// state CONTROLLING.
  void OnCommand(std::int8_t state, std::int64_t t_us) noexcept {
    if (armed_us_ < 0 && state == retherm::aom_command_t::STATE_CONTROLLING) armed_us_ = t_us;
  }

  /// Applies the plan to the sample about to be sent at `pulse_us`.
  ProbeFaultAction Apply(std::int64_t pulse_us, retherm::oa_sample_t* msg) noexcept {
    ProbeFaultAction a;
    if (plan_.kind == ProbeFaultKind::kNone || armed_us_ < 0) return a;
    const double since_ms = (pulse_us - armed_us_) * 1e-3;
    if (since_ms < plan_.at_ms) return a;
    if (plan_.kind == ProbeFaultKind::kBack) msg->seq -= 5;  // from here on the counter runs 5 behind
    if (plan_.kind == ProbeFaultKind::kSilence) {
      const bool resumed = plan_.resume_ms > 0.0 && since_ms >= plan_.at_ms + plan_.resume_ms;
      a.send = resumed;
      a.injected = !resumed;
      if (!resumed && first_injected_us_ < 0) first_injected_us_ = pulse_us;
      return a;
    }
    if (done_ >= plan_.count) return a;
    ++done_;
    a.injected = true;
    if (first_injected_us_ < 0) first_injected_us_ = pulse_us;
    switch (plan_.kind) {
      case ProbeFaultKind::kNan:
        msg->amplitude = std::numeric_limits<double>::quiet_NaN();
        break;
      case ProbeFaultKind::kInf:
        msg->amplitude = std::numeric_limits<double>::infinity();
        break;
      case ProbeFaultKind::kZeroEnergy:
        msg->pulse_energy_uj = 0.0;
        break;
      case ProbeFaultKind::kNegative:
        msg->amplitude = -std::fabs(msg->amplitude);
        break;
      case ProbeFaultKind::kZeroAmplitude:
        msg->amplitude = 0.0;
        break;
      case ProbeFaultKind::kSpike:
        msg->amplitude *= 1.6;
        break;
      case ProbeFaultKind::kDuplicate:
        a.send_twice = true;
        break;
      case ProbeFaultKind::kBack:
        break;  // shifted above
      case ProbeFaultKind::kGap:
        a.send = false;
        break;
      default:
        break;
    }
    return a;
  }

  bool armed() const { return armed_us_ >= 0; }
  std::int64_t armed_us() const { return armed_us_; }
  /// When the first injected sample was (or would have been) sent, us; -1 if none.
  std::int64_t first_injected_us() const { return first_injected_us_; }
  int injected() const { return done_; }

 private:
  ProbeFaultPlan plan_;
  std::int64_t armed_us_ = -1;
  std::int64_t first_injected_us_ = -1;
  int done_ = 0;
};

}  // namespace retherm::apps
