#pragma once

#include <array>
#include <cstdint>

namespace retherm::engine {

/// What the engine knows of the loop's dead time.
///
/// The dead time of a control step is the time from the design model's step
/// instant t_k (the probe's time stamp of the newest OA pulse the step
/// averaged: the group's last pulse) to the instant the laser applied that
/// step's command, as the laser bridge reports it (its power monitor). It is
/// the probe's transit, the engine's step, the command's transit and the
/// bridge's own delay together; the design model of the lock-step simulation
/// has 0. The command of step k then acts from t_k + d_k until
/// t_{k+1} + d_{k+1}.
struct DeadTimeEstimate {
  int observations = 0;       ///< in the window (the newest DeadTimeEstimator::kWindow)
  double mean_us = 0.0;       ///< over the window, the late ones left out
  double p50_us = 0.0;        ///< median, from a 5 us histogram
  double p99_us = 0.0;        ///< 99th percentile of the regular ones (not late), 5 us bins (upper edge)
  double min_us = 0.0;        ///< smallest in the window
  double max_us = 0.0;        ///< largest in the window, late ones included
  std::int64_t last_us = -1;  ///< when the newest observation was made, us (engine clock); -1: none
  std::int64_t total = 0;     ///< observations since construction
  std::int64_t refused = 0;   ///< observations refused as impossible (negative, non-finite, over 1 s)
  /// Commands of the window applied more than kLateUs after the window's
  /// median: a host stall held them (the engine, the transport or the
  /// bridge), not the loop's regular timing. p99_us leaves them out; a plan
  /// is refused when they are more than kLateShareMax of the window (5 %: this VM's
  /// stall bursts hold a few commands every 100 ms or so, 2-3 % of a window).
  int late = 0;
  static constexpr double kLateUs = 500.0;
  static constexpr double kLateShareMax = 0.05;
};

/// Running estimate of the dead time from per-command observations: the
/// newest kWindow observations in a ring and a histogram, O(1) per
/// observation, Estimate() O(kWindow). Neither allocates nor throws.
class DeadTimeEstimator {
 public:
  static constexpr int kWindow = 256;  ///< observations kept (a quarter second at 1 kHz)
  static constexpr double kBinUs = 5.0;
  static constexpr int kBins = 400;  ///< 0 .. 2 ms; larger observations land in the last bin

  void Reset() noexcept;

  /// One observation, `dead_time_us`, made at `now_us`. A negative,
  /// non-finite or implausible (> 1 s) value is refused and counted.
  void Add(double dead_time_us, std::int64_t now_us) noexcept;

  DeadTimeEstimate Estimate() const noexcept;

 private:
  std::array<double, kWindow> ring_{};
  std::array<std::int32_t, kBins> bins_{};
  int head_ = 0, count_ = 0;
  double sum_ = 0.0;
  std::int64_t last_us_ = -1, total_ = 0, refused_ = 0;
};

/// The interval of dead times a plan must hold for: [lo, hi] with
/// lo = max(0, min - margin), hi = p99 + margin (the regular timing: the late
/// commands of host stalls left out), and the nominal (the mean of the
/// regular ones) the model predicts with. Valid when the estimate has at
/// least `min_observations`, its newest is at most `max_age_us` old at
/// `now_us`, and at most DeadTimeEstimate::kLateShareMax of the window were
/// late (a host that stalls that often has no regular timing to plan with).
struct DeadTimePlan {
  bool valid = false;
  double nominal_us = 0.0;
  double lo_us = 0.0;
  double hi_us = 0.0;
};

DeadTimePlan PlanFor(const DeadTimeEstimate& e, double margin_us, int min_observations, std::int64_t max_age_us,
                     std::int64_t now_us) noexcept;

}  // namespace retherm::engine
