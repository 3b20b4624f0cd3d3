#include "plant_cycle.h"

#include <algorithm>
#include <cmath>

#include "retherm/aom_command_t.hpp"
#include "retherm/oa/oa_sample.h"

namespace retherm::apps {

PlantCycle::PlantCycle(plant::SitePlant* plant, const ProbeFaultPlan& fault, std::int64_t watchdog_us,
                       std::int64_t drop_every, const ActuationDelay& delay) noexcept
    : plant_(plant),
      injector_(fault),
      arbiter_(watchdog_us),
      drop_every_(drop_every),
      delay_(delay),
      rng_(delay.seed) {}

bool PlantCycle::Apply(const AomEvent& e, std::int64_t now_us) noexcept {
  const std::int64_t conflicts_before = arbiter_.conflicts();
  Pending p{e, arbiter_.Accept(e.source_id, e.t_us), e.t_us};
  if (delay_.delay_us > 0.0 || delay_.jitter_us > 0.0) {
    double d = delay_.delay_us;
    if (delay_.jitter_us > 0.0) d += std::uniform_real_distribution<double>(0.0, delay_.jitter_us)(rng_);
    p.apply_us = std::max<std::int64_t>(e.t_us + std::llround(d), last_apply_us_);  // in the order received
  } else {
    p.apply_us = std::min(e.t_us, now_us);
  }
  last_apply_us_ = std::max(last_apply_us_, p.apply_us);
  if (pending_count_ == kPending) {  // never drop a command: the oldest takes effect now
    ApplyNow(pending_[static_cast<std::size_t>(pending_head_)]);
    pending_head_ = (pending_head_ + 1) % kPending;
    --pending_count_;
  }
  pending_[static_cast<std::size_t>((pending_head_ + pending_count_) % kPending)] = p;
  ++pending_count_;
  ApplyDue(now_us);
  return arbiter_.conflicts() != conflicts_before;
}

void PlantCycle::ApplyDue(std::int64_t now_us) noexcept {
  while (pending_count_ > 0 && pending_[static_cast<std::size_t>(pending_head_)].apply_us <= now_us) {
    ApplyNow(pending_[static_cast<std::size_t>(pending_head_)]);
    pending_head_ = (pending_head_ + 1) % kPending;
    --pending_count_;
  }
}

void PlantCycle::ApplyNow(const Pending& p) noexcept {
  plant_->Command(p.accepted ? p.event.drive_level : 0.0, p.apply_us, ignore_lease ? 0 : p.event.valid_for_us);
  const bool controlling = p.event.state == retherm::aom_command_t::STATE_CONTROLLING;
  if (controlling && !controlling_) plant_->StartDrift(p.apply_us);  // a shot's first heating command
  controlling_ = controlling;
  injector_.OnCommand(p.event.state == retherm::aom_command_t::STATE_CONTROLLING, p.apply_us);
  AppliedCommand a{p.event.source_id, p.event.seq, p.event.utime, p.apply_us, plant_->power_mw()};
  if (applied_count_ == kApplied) {  // the reader fell behind: the oldest report is lost, counted
    std::copy(applied_.begin() + 1, applied_.end(), applied_.begin());
    --applied_count_;
    ++monitor_overflow_;
  }
  applied_[static_cast<std::size_t>(applied_count_++)] = a;
}

int PlantCycle::TakeApplied(AppliedCommand* out) noexcept {
  const int n = applied_count_;
  std::copy(applied_.begin(), applied_.begin() + n, out);
  applied_count_ = 0;
  return n;
}

int PlantCycle::Fire(std::int64_t now_us, retherm::oa_sample_t* msg) noexcept {
  ApplyDue(now_us);
  const plant::OaReading r = plant_->Pulse(now_us);
  msg->utime = now_us;  // the pulse's stamp is also its publication time
  msg->seq = seq_++;
  msg->amplitude = r.amplitude;
  msg->pulse_energy_uj = r.pulse_energy_uj;
  const bool dropped = drop_every_ > 0 && msg->seq % drop_every_ == drop_every_ - 1;
  // The fault acts on the core's sample (seq, amplitude, pulse energy), copied back into the message.
  oa::OaSample s;
  s.seq = msg->seq;
  s.amplitude = msg->amplitude;
  s.pulse_energy_uj = msg->pulse_energy_uj;
  const ProbeFaultAction act = injector_.Apply(now_us, &s);
  msg->seq = s.seq;
  msg->amplitude = s.amplitude;
  msg->pulse_energy_uj = s.pulse_energy_uj;
  if (dropped) {
    ++dropped_;
    return 0;
  }
  return (act.send ? 1 : 0) + (act.send_twice ? 1 : 0);
}

}  // namespace retherm::apps
