#pragma once

// Faults of the OA probe, for the safety tests: at a chosen time after the
// shot's loop started (the first AOM command the laser applied in state
// CONTROLLING), the probe goes silent (and optionally comes back), sends
// non-finite, non-positive or physically impossible samples, duplicates or
// reorders its sequence numbers, or loses pulses. One injector for both
// plants: retherm-plant (--inject ..., on the samples it publishes over LCM)
// and the simulation (sim/shot_simulation.h, ShotSimulationOptions::
// probe_fault, on the samples it hands to the engine), so that a simulated
// campaign exercises the same fault table as the LCM tests.
//
// Pure logic on the outgoing sample: no clock, transport or allocation; the
// caller passes the instants (us, on one clock). OnCommand() and Apply()
// neither allocate nor throw.

#include <cmath>
#include <cstdint>
#include <limits>
#include <string>

#include "retherm/enum_names.h"
#include "retherm/oa/oa_sample.h"

namespace retherm::plant {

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

/// The kinds' names, as retherm-plant's --inject spells them.
inline constexpr EnumName<ProbeFaultKind> kProbeFaultKindNames[] = {
    {ProbeFaultKind::kNone, "none"},
    {ProbeFaultKind::kSilence, "silence"},
    {ProbeFaultKind::kNan, "nan"},
    {ProbeFaultKind::kInf, "inf"},
    {ProbeFaultKind::kZeroEnergy, "zero_energy"},
    {ProbeFaultKind::kNegative, "negative"},
    {ProbeFaultKind::kZeroAmplitude, "zero_amplitude"},
    {ProbeFaultKind::kSpike, "spike"},
    {ProbeFaultKind::kDuplicate, "duplicate"},
    {ProbeFaultKind::kBack, "back"},
    {ProbeFaultKind::kGap, "gap"},
};

inline const char* ToString(ProbeFaultKind kind) noexcept { return NameOf(kProbeFaultKindNames, kind); }

/// Parses a kind name as given on the command line ("none" = kNone);
/// returns false (and leaves `*kind`) for an unknown name.
inline bool ParseProbeFaultKind(const std::string& name, ProbeFaultKind* kind) {
  return ValueOf(kProbeFaultKindNames, name, kind);
}

/// The kinds that inject something, for help and error texts.
inline const char* ProbeFaultKindNames() {
  return "silence, nan, inf, zero_energy, negative, zero_amplitude, spike, duplicate, back, gap";
}

struct ProbeFaultPlan {
  ProbeFaultKind kind = ProbeFaultKind::kNone;
  double at_ms = 20.0;     ///< after the loop start (first CONTROLLING command applied), ms
  int count = 1;           ///< samples affected (silence: ignored)
  double resume_ms = 0.0;  ///< silence only: the probe comes back after this long (0: never)
};

/// What to do with one outgoing sample.
struct ProbeFaultAction {
  bool send = true;         ///< send it
  bool send_twice = false;  ///< send it twice (duplicate)
  bool injected = false;    ///< the fault acted on this sample
};

class ProbeFaultInjector {
 public:
  explicit ProbeFaultInjector(const ProbeFaultPlan& plan) noexcept : plan_(plan) {}

  /// Every AOM command the laser applied, at `t_us`, and whether the engine
  /// sent it in state CONTROLLING: arms the plan at the first such one.
  void OnCommand(bool controlling, std::int64_t t_us) noexcept {
    if (armed_us_ < 0 && controlling) armed_us_ = t_us;
  }

  /// Applies the plan to the sample of the pulse fired at `pulse_us`, about
  /// to be sent: alters `*sample` (amplitude, pulse energy, seq) and says
  /// whether and how often to send it.
  ProbeFaultAction Apply(std::int64_t pulse_us, oa::OaSample* sample) noexcept {
    ProbeFaultAction a;
    if (plan_.kind == ProbeFaultKind::kNone || armed_us_ < 0) return a;
    const double since_ms = (pulse_us - armed_us_) * 1e-3;
    if (since_ms < plan_.at_ms) return a;
    if (plan_.kind == ProbeFaultKind::kBack) sample->seq -= 5;  // from here on the counter runs 5 behind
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
        sample->amplitude = std::numeric_limits<double>::quiet_NaN();
        break;
      case ProbeFaultKind::kInf:
        sample->amplitude = std::numeric_limits<double>::infinity();
        break;
      case ProbeFaultKind::kZeroEnergy:
        sample->pulse_energy_uj = 0.0;
        break;
      case ProbeFaultKind::kNegative:
        sample->amplitude = -std::fabs(sample->amplitude);
        break;
      case ProbeFaultKind::kZeroAmplitude:
        sample->amplitude = 0.0;
        break;
      case ProbeFaultKind::kSpike:
        sample->amplitude *= 1.6;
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

  const ProbeFaultPlan& plan() const noexcept { return plan_; }
  bool armed() const noexcept { return armed_us_ >= 0; }
  /// When the plan armed (the first CONTROLLING command applied), us; -1 if not yet.
  std::int64_t armed_us() const noexcept { return armed_us_; }
  /// When the first injected sample was (or would have been) sent, us; -1 if none.
  std::int64_t first_injected_us() const noexcept { return first_injected_us_; }
  /// Samples the plan acted on, counted against `count` (silence: 0).
  int injected() const noexcept { return done_; }

 private:
  ProbeFaultPlan plan_;
  std::int64_t armed_us_ = -1;
  std::int64_t first_injected_us_ = -1;
  int done_ = 0;
};

}  // namespace retherm::plant
