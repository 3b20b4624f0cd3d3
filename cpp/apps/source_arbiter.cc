#include "source_arbiter.h"

namespace retherm::apps {

bool SourceArbiter::Barred(std::int64_t source_id) const noexcept {
  const std::int64_t n = barred_count_ < kBarred ? barred_count_ : kBarred;
  for (std::int64_t i = 0; i < n; ++i) {
    if (barred_[static_cast<std::size_t>(i)] == source_id) return true;
  }
  return false;
}

bool SourceArbiter::Accept(std::int64_t source_id, std::int64_t t_us) noexcept {
  // A source that appeared beside an active owner (a conflict) never takes over, even once the owner has
  // gone silent: a rogue publishing through an engine's stall would otherwise drive the laser.
  const bool barred = Barred(source_id);
  if (!barred && (!has_owner_ || t_us - owner_last_us_ > watchdog_us_)) {  // free, or its owner went silent
    if (has_other_ && other_ == source_id) has_other_ = false;             // the other source takes over
    has_owner_ = true;
    owner_ = source_id;
  }
  if (barred && source_id != owner_) {
    other_last_us_ = t_us;
    has_other_ = true;
    other_ = source_id;
    return false;
  }
  if (source_id == owner_) {
    owner_last_us_ = t_us;
  } else {
    if (!has_other_ || other_ != source_id) ++conflicts_;
    if (t_us - owner_last_us_ <= watchdog_us_ && !Barred(source_id)) {  // beside an active owner: barred
      barred_[static_cast<std::size_t>(barred_count_ % kBarred)] = source_id;
      ++barred_count_;
    }
    has_other_ = true;
    other_ = source_id;
    other_last_us_ = t_us;
  }
  return !has_other_ || t_us - other_last_us_ > watchdog_us_;
}

}  // namespace retherm::apps
