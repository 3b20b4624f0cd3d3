#include "telemetry.h"

#include <algorithm>

namespace retherm::apps {

void TelemetryTap::Begin(std::int64_t shot_id) noexcept {
  shot_id_ = shot_id;
  following_ = true;
  next_ = 0;
}

void TelemetryTap::Follow(const engine::ShotRecord& record, engine::EngineState state) noexcept {
  if (!following_ || state == engine::EngineState::kCalibrating) return;
  const std::size_t size = record.trace.size();
  for (; next_ < size; ++next_) {
    TelemetryRow* row = queue_->BeginPush();
    if (row == nullptr) {  // the publisher fell behind: these rows are lost to the telemetry
      dropped_.fetch_add(static_cast<std::int64_t>(size - next_), std::memory_order_relaxed);
      next_ = size;
      return;
    }
    row->shot_id = shot_id_;
    row->index = static_cast<std::int32_t>(next_);
    row->point = record.trace[next_];
    queue_->CommitPush();
  }
}

std::int32_t TelemetryTap::Take(retherm::engine_telemetry_t* m, std::int32_t max_rows) {
  const TelemetryRow* row = queue_->Front();
  if (row == nullptr) return 0;
  const std::int32_t cap = std::clamp(max_rows, std::int32_t{1}, kMaxBatchRows);
  m->shot_id = row->shot_id;
  m->first_index = row->index;
  m->t_ms.clear();
  m->temperature_c.clear();
  m->reference_c.clear();
  m->power_mw.clear();
  m->state.clear();
  m->omega.clear();
  std::int32_t n = 0;
  while (n < cap && row != nullptr && row->shot_id == m->shot_id && row->index == m->first_index + n) {
    m->t_ms.push_back(row->point.t_ms);
    m->temperature_c.push_back(row->point.temperature_c);
    m->reference_c.push_back(row->point.reference_c);
    m->power_mw.push_back(row->point.power_mw);
    m->state.push_back(static_cast<std::int8_t>(row->point.state));
    m->omega.push_back(row->point.dose);
    queue_->PopFront();
    ++n;
    row = queue_->Front();
  }
  m->n = n;
  m->dropped = dropped();
  return n;
}

}  // namespace retherm::apps
