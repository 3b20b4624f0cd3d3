#include "source_arbiter.h"

namespace retherm::apps {

bool SourceArbiter::Accept(std::int64_t source_id, std::int64_t t_us) noexcept {
  if (!has_owner_ || t_us - owner_last_us_ > watchdog_us_) {    // free, or its owner went silent
    if (has_other_ && other_ == source_id) has_other_ = false;  // the other source takes over
    has_owner_ = true;
    owner_ = source_id;
  }
  if (source_id == owner_) {
    owner_last_us_ = t_us;
  } else {
    if (!has_other_ || other_ != source_id) ++conflicts_;
    has_other_ = true;
    other_ = source_id;
    other_last_us_ = t_us;
  }
  return !has_other_ || t_us - other_last_us_ > watchdog_us_;
}

}  // namespace retherm::apps
