#include "retherm/engine/dead_time.h"

#include <algorithm>
#include <cmath>

namespace retherm::engine {
namespace {

int BinOf(double us) noexcept {
  const int b = static_cast<int>(us / DeadTimeEstimator::kBinUs);
  return std::clamp(b, 0, DeadTimeEstimator::kBins - 1);
}

}  // namespace

void DeadTimeEstimator::Reset() noexcept {
  ring_.fill(0.0);
  bins_.fill(0);
  head_ = count_ = 0;
  sum_ = 0.0;
  last_us_ = -1;
  total_ = refused_ = 0;
}

void DeadTimeEstimator::Add(double us, std::int64_t now_us) noexcept {
  if (!std::isfinite(us) || us < 0.0 || us > 1e6) {
    ++refused_;
    return;
  }
  if (count_ == kWindow) {  // the oldest leaves the window
    const double old = ring_[static_cast<std::size_t>(head_)];
    sum_ -= old;
    --bins_[static_cast<std::size_t>(BinOf(old))];
    --count_;
  }
  ring_[static_cast<std::size_t>(head_)] = us;
  head_ = (head_ + 1) % kWindow;
  ++count_;
  sum_ += us;
  ++bins_[static_cast<std::size_t>(BinOf(us))];
  last_us_ = now_us;
  ++total_;
}

DeadTimeEstimate DeadTimeEstimator::Estimate() const noexcept {
  DeadTimeEstimate e;
  e.observations = count_;
  e.last_us = last_us_;
  e.total = total_;
  e.refused = refused_;
  if (count_ == 0) return e;
  double lo = ring_[0], hi = ring_[0];
  // The ring's filled slots: all of them once full, else [0, count_).
  for (int i = 0; i < count_; ++i) {
    lo = std::min(lo, ring_[static_cast<std::size_t>(i)]);
    hi = std::max(hi, ring_[static_cast<std::size_t>(i)]);
  }
  e.min_us = lo;
  e.max_us = hi;
  // The median from the histogram, then the regular observations (up to
  // median + kLateUs): their count, mean and 99th percentile. Quantiles are
  // the upper edge of the first bin whose cumulative count reaches the
  // level, capped by the largest observation (the last bin holds everything
  // from 2 ms on, so a quantile there reads 2 ms or more).
  const int need50 = (count_ + 1) / 2;
  int cum = 0, b50 = kBins - 1;
  for (int b = 0; b < kBins; ++b) {
    cum += bins_[static_cast<std::size_t>(b)];
    if (cum >= need50) {
      b50 = b;
      break;
    }
  }
  e.p50_us = std::min((b50 + 1) * kBinUs, hi);
  const double cut_us = e.p50_us + DeadTimeEstimate::kLateUs;
  double sum = 0.0, top = lo;
  int regular = 0;
  for (int i = 0; i < count_; ++i) {
    const double v = ring_[static_cast<std::size_t>(i)];
    if (v > cut_us) continue;
    sum += v;
    top = std::max(top, v);
    ++regular;
  }
  e.late = count_ - regular;
  e.mean_us = regular > 0 ? sum / regular : sum_ / count_;
  const int need99 = static_cast<int>(std::ceil(0.99 * regular));
  cum = 0;
  e.p99_us = regular > 0 ? top : hi;
  for (int b = 0; b < kBins && regular > 0; ++b) {
    cum += bins_[static_cast<std::size_t>(b)];
    if (cum >= need99) {
      e.p99_us = std::min((b + 1) * kBinUs, top);
      break;
    }
  }
  return e;
}

DeadTimePlan PlanFor(const DeadTimeEstimate& e, double margin_us, int min_observations, std::int64_t max_age_us,
                     std::int64_t now_us) noexcept {
  DeadTimePlan p;
  p.valid = e.observations >= std::max(1, min_observations) && e.last_us >= 0 && now_us - e.last_us <= max_age_us &&
            e.late <= DeadTimeEstimate::kLateShareMax * e.observations;
  if (e.observations == 0) return p;
  const double m = std::max(0.0, margin_us);
  p.nominal_us = e.mean_us;
  p.lo_us = std::max(0.0, e.min_us - m);
  p.hi_us = std::max(e.p99_us, e.mean_us) + m;
  return p;
}

}  // namespace retherm::engine
