#pragma once

// How the control steps met the OA probe: the trigger of each step, the age
// of the averaged samples at the control instant and the latency from the
// pulse that completed a group to the AOM command of its step. Fixed-size
// histograms: Add/Count are O(1) and allocation-free; Summary() walks them.

#include <cstdint>

#include "realtime.h"
#include "retherm/engine/probe_lock.h"
#include "retherm/loop_timing_t.hpp"

namespace retherm::apps {

using engine::ProbeLock;
using engine::ReceivedSample;
using engine::StepTrigger;

class LoopTiming {
 public:
  void Reset() noexcept {
    age_.Reset();
    sample_to_command_.Reset();
    arrival_to_command_.Reset();
    on_sample_ = on_lost_pulse_ = on_clock_ = 0;
  }

  void CountStep(StepTrigger trigger) noexcept {
    if (trigger == StepTrigger::kSample) ++on_sample_;
    if (trigger == StepTrigger::kGroupEnded) ++on_lost_pulse_;
    if (trigger == StepTrigger::kClock) ++on_clock_;
  }
  /// Age of one averaged sample at the control instant, ns.
  void AddSampleAge(std::int64_t ns) noexcept { age_.Add(ns); }
  /// Publication of the group's last pulse -> publication of the step's AOM command, ns.
  void AddSampleToCommand(std::int64_t ns) noexcept { sample_to_command_.Add(ns); }
  /// Arrival of the group's last pulse -> publication of the step's AOM command, ns.
  void AddArrivalToCommand(std::int64_t ns) noexcept { arrival_to_command_.Add(ns); }

  retherm::loop_timing_t Summary() const noexcept {
    retherm::loop_timing_t m{};
    m.steps_on_sample = on_sample_;
    m.steps_on_lost_pulse = on_lost_pulse_;
    m.steps_on_clock = on_clock_;
    m.sample_age_mean_us = age_.mean_us();
    m.sample_age_p50_us = age_.QuantileUs(0.5);
    m.sample_age_p99_us = age_.QuantileUs(0.99);
    m.sample_age_max_us = age_.max_us();
    m.sample_to_command_p50_us = sample_to_command_.QuantileUs(0.5);
    m.sample_to_command_p99_us = sample_to_command_.QuantileUs(0.99);
    m.sample_to_command_max_us = sample_to_command_.max_us();
    m.arrival_to_command_p50_us = arrival_to_command_.QuantileUs(0.5);
    m.arrival_to_command_p99_us = arrival_to_command_.QuantileUs(0.99);
    m.arrival_to_command_max_us = arrival_to_command_.max_us();
    return m;
  }

 private:
  ShotLatencyStats age_, sample_to_command_, arrival_to_command_;
  std::int64_t on_sample_ = 0, on_lost_pulse_ = 0, on_clock_ = 0;
};

}  // namespace retherm::apps
