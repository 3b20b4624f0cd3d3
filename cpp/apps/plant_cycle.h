#pragma once

// One probe period of the simulated plant, without transport or clock: the
// AOM commands received since the last pulse drive the laser (through the
// source arbiter: two engines at once hold it off) once their actuation
// delay has passed (the laser bridge's own delay, for tests of a slower
// bridge), the site is integrated exactly up to the pulse, the probe fires,
// and the test options act on the outgoing sample (a fault plan, every N-th
// pulse withheld). Each command applied is recorded for the laser monitor's
// report. Apply() and Fire() neither allocate nor throw.

#include <array>
#include <cstdint>
#include <random>

#include "plant_queues.h"
#include "retherm/oa_sample_t.hpp"
#include "retherm/plant/probe_fault.h"
#include "retherm/plant/site_plant.h"
#include "source_arbiter.h"

namespace retherm::apps {

// The probe's faults are the core's (retherm/plant/probe_fault.h), shared with the simulation.
using plant::ProbeFaultAction;
using plant::ProbeFaultInjector;
using plant::ProbeFaultKind;
using plant::ProbeFaultPlan;

/// The laser bridge's delay from a command's receipt to its application:
/// `delay_us` plus a draw uniform on [0, jitter_us] per command (seeded).
struct ActuationDelay {
  double delay_us = 0.0;
  double jitter_us = 0.0;
  std::uint64_t seed = 1;
};

/// A command the laser applied, as its power monitor reports it.
struct AppliedCommand {
  std::int64_t source_id = 0;
  std::int64_t seq = 0;
  std::int64_t utime = 0;       ///< the command's publication stamp, us
  std::int64_t applied_us = 0;  ///< when the laser took it, us
  double power_mw = 0.0;        ///< the power it then delivers (0: held off)
};

class PlantCycle {
 public:
  static constexpr int kPending = 64;  ///< commands waiting for their actuation delay
  static constexpr int kApplied = 64;  ///< applied commands kept for the next report

  /// Drives `plant` (not owned); commands count as active for `watchdog_us`
  /// (the laser's watchdog); every `drop_every`-th pulse (0: none), the last
  /// of each `drop_every`, is fired but not sent.
  PlantCycle(plant::SitePlant* plant, const ProbeFaultPlan& fault, std::int64_t watchdog_us, std::int64_t drop_every,
             const ActuationDelay& delay = {}) noexcept;

  /// A bridge that does not honour the command lease (aom_command_t
  /// valid_for_us): it holds each command until the next one or its
  /// watchdog, as bridges did before the lease (--ignore-lease, to measure
  /// what the lease is worth).
  bool ignore_lease = false;

  /// One AOM command received at e.t_us: judged by the source arbiter at once
  /// and applied at e.t_us + the actuation delay (in the order received;
  /// at once when that is not after `now_us` - with no delay, at
  /// min(e.t_us, now_us)). Returns whether it began a conflict of two command
  /// sources.
  bool Apply(const AomEvent& e, std::int64_t now_us) noexcept;

  /// Applies the commands whose delay has passed by `now_us`, fires the probe
  /// at `now_us` and fills `*msg` with the sample to send, stamped `now_us`.
  /// Returns how many times to publish it: 0 (withheld or lost), 1, or 2 (a
  /// duplicate).
  int Fire(std::int64_t now_us, retherm::oa_sample_t* msg) noexcept;

  /// A pulse fired (Fire) at its own instant after the host held this process past it: the probe's
  /// hardware fires on its own clock whatever the bridge, and the bridge publishes what it buffered, late.
  /// Counted for the report.
  void CountLatePulse() noexcept { ++late_; }
  std::int64_t late_pulses() const noexcept { return late_; }

  /// The commands applied since the last call (oldest first, at most
  /// kApplied; older ones beyond are counted in monitor_overflow()).
  int TakeApplied(AppliedCommand* out) noexcept;

  std::int64_t pulses() const noexcept { return seq_; }
  std::int64_t dropped_pulses() const noexcept { return dropped_; }
  /// The highest true temperature so far, exact (between pulses too).
  double max_temperature_c() const noexcept { return plant_->max_temperature_c(); }
  std::int64_t monitor_overflow() const noexcept { return monitor_overflow_; }
  const SourceArbiter& arbiter() const noexcept { return arbiter_; }
  const ProbeFaultInjector& injector() const noexcept { return injector_; }

 private:
  struct Pending {
    AomEvent event;
    bool accepted;
    std::int64_t apply_us;
  };
  void ApplyDue(std::int64_t now_us) noexcept;
  void ApplyNow(const Pending& p) noexcept;

  plant::SitePlant* plant_;
  bool controlling_ = false;  // the last command applied was CONTROLLING
  ProbeFaultInjector injector_;
  SourceArbiter arbiter_;
  std::int64_t drop_every_;
  ActuationDelay delay_;
  std::mt19937_64 rng_;
  std::array<Pending, kPending> pending_{};
  int pending_head_ = 0, pending_count_ = 0;
  std::int64_t last_apply_us_ = 0;
  std::array<AppliedCommand, kApplied> applied_{};
  int applied_count_ = 0;
  std::int64_t monitor_overflow_ = 0;
  std::int64_t seq_ = 0;
  std::int64_t dropped_ = 0;
  std::int64_t late_ = 0;
};

}  // namespace retherm::apps
