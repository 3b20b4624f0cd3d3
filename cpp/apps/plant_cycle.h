#pragma once

// One probe period of the simulated plant, without transport or clock: the
// AOM commands received since the last pulse drive the laser (through the
// source arbiter: two engines at once hold it off), the site is integrated
// exactly up to the pulse, the probe fires, and the test options act on the
// outgoing sample (a fault plan, every N-th pulse withheld).
// Apply() and Fire() neither allocate nor throw.

#include <cstdint>

#include "plant_queues.h"
#include "probe_fault.h"
#include "retherm/oa_sample_t.hpp"
#include "retherm/plant/site_plant.h"
#include "source_arbiter.h"

namespace retherm::apps {

class PlantCycle {
 public:
  /// Drives `plant` (not owned); commands count as active for `watchdog_us`
  /// (the laser's watchdog); every `drop_every`-th pulse (0: none), the last
  /// of each `drop_every`, is fired but not sent.
  PlantCycle(plant::SitePlant* plant, const ProbeFaultPlan& fault, std::int64_t watchdog_us,
             std::int64_t drop_every) noexcept;

  /// One AOM command, received at e.t_us, applied at min(e.t_us, now_us).
  /// Returns whether it began a conflict of two command sources.
  bool Apply(const AomEvent& e, std::int64_t now_us) noexcept;

  /// Fires the probe at `now_us` (after the commands received by then) and
  /// fills `*msg` with the sample to send, stamped `now_us`. Returns how many
  /// times to publish it: 0 (withheld or lost), 1, or 2 (a duplicate).
  int Fire(std::int64_t now_us, retherm::oa_sample_t* msg) noexcept;

  std::int64_t pulses() const noexcept { return seq_; }
  std::int64_t dropped_pulses() const noexcept { return dropped_; }
  double max_temperature_c() const noexcept { return max_temperature_c_; }
  const SourceArbiter& arbiter() const noexcept { return arbiter_; }
  const ProbeFaultInjector& injector() const noexcept { return injector_; }

 private:
  plant::SitePlant* plant_;
  ProbeFaultInjector injector_;
  SourceArbiter arbiter_;
  std::int64_t drop_every_;
  std::int64_t seq_ = 0;
  std::int64_t dropped_ = 0;
  double max_temperature_c_;
};

}  // namespace retherm::apps
