#pragma once

#include <array>
#include <cstdint>

namespace retherm::oa {

/// Reduces the 3 kHz OA temperatures to one 1 kHz measurement: the mean of
/// the newest (up to) `window` temperatures received since the previous
/// control step. When a pulse is lost the mean is over the ones that came;
/// when none came the previous measurement is held and `fresh` is false
/// (the supervisor's OA timeout decides when that becomes a fault).
/// Allocation- and exception-free.
class OaAverager {
 public:
  static constexpr int kMaxWindow = 8;

  /// `window` in [1, kMaxWindow]; throws std::invalid_argument otherwise.
  explicit OaAverager(int window = 3);

  void Reset();

  /// Add the temperature of one sample, degC.
  void Add(double temperature_c) noexcept;

  /// The measurement of this control step; clears the pending samples.
  struct Measurement {
    double temperature_c = 0.0;
    int samples = 0;     ///< how many samples went into the mean
    bool fresh = false;  ///< whether any sample arrived since the last step
  };
  [[nodiscard]] Measurement Take() noexcept;

  int window() const { return window_; }

 private:
  int window_;
  std::array<double, kMaxWindow> ring_{};
  int pending_ = 0;  // samples added since the last Take, saturating at window_
  int head_ = 0;
  double last_c_ = 0.0;
  bool have_last_ = false;
};

}  // namespace retherm::oa
