#include "retherm/oa/oa_averager.h"

#include <algorithm>
#include <limits>

#include "validation.h"

namespace retherm::oa {

OaAverager::OaAverager(int window) : window_(window) {
  internal::RequireRange("calibration.average_window", window, 1, kMaxWindow);
}

void OaAverager::Reset() {
  pending_ = 0;
  head_ = 0;
  have_last_ = false;
  last_c_ = 0.0;
}

void OaAverager::Add(double temperature_c) noexcept {
  ring_[head_] = temperature_c;
  head_ = (head_ + 1) % window_;
  pending_ = std::min(pending_ + 1, window_);
}

OaAverager::Measurement OaAverager::Take() noexcept {
  Measurement m;
  if (pending_ == 0) {
    m.temperature_c = have_last_ ? last_c_ : std::numeric_limits<double>::quiet_NaN();
    m.samples = 0;
    m.fresh = false;
    return m;
  }
  double sum = 0.0;
  for (int i = 1; i <= pending_; ++i) sum += ring_[(head_ - i + window_) % window_];
  m.temperature_c = sum / pending_;
  m.samples = pending_;
  m.fresh = true;
  last_c_ = m.temperature_c;
  have_last_ = true;
  pending_ = 0;
  return m;
}

}  // namespace retherm::oa
