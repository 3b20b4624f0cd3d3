#include "plant_cycle.h"

#include <algorithm>

namespace retherm::apps {

PlantCycle::PlantCycle(plant::SitePlant* plant, const ProbeFaultPlan& fault, std::int64_t watchdog_us,
                       std::int64_t drop_every) noexcept
    : plant_(plant),
      injector_(fault),
      arbiter_(watchdog_us),
      drop_every_(drop_every),
      max_temperature_c_(plant->temperature_c()) {}

bool PlantCycle::Apply(const AomEvent& e, std::int64_t now_us) noexcept {
  const std::int64_t conflicts_before = arbiter_.conflicts();
  const bool ok = arbiter_.Accept(e.source_id, e.t_us);
  plant_->Command(ok ? e.drive_level : 0.0, std::min(e.t_us, now_us));
  injector_.OnCommand(e.state, e.t_us);
  return arbiter_.conflicts() != conflicts_before;
}

int PlantCycle::Fire(std::int64_t now_us, retherm::oa_sample_t* msg) noexcept {
  const plant::OaReading r = plant_->Pulse(now_us);
  max_temperature_c_ = std::max(max_temperature_c_, plant_->temperature_c());
  msg->utime = now_us;  // the pulse's stamp is also its publication time
  msg->seq = seq_++;
  msg->amplitude = r.amplitude;
  msg->pulse_energy_uj = r.pulse_energy_uj;
  const bool dropped = drop_every_ > 0 && msg->seq % drop_every_ == drop_every_ - 1;
  const ProbeFaultAction act = injector_.Apply(now_us, msg);
  if (dropped) {
    ++dropped_;
    return 0;
  }
  return (act.send ? 1 : 0) + (act.send_twice ? 1 : 0);
}

}  // namespace retherm::apps
