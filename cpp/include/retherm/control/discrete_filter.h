#pragma once

#include <array>
#include <vector>

namespace retherm::control {

/// A SISO discrete transfer function in z with real coefficients in
/// descending powers,
///
///   H(z) = (b0 z^m + ... + bm) / (a0 z^n + ... + an),   m <= n <= kMaxOrder,
///
/// run in transposed direct form II. Used for the reference prefilter W_R.
/// Step() neither allocates nor throws.
class DiscreteFilter {
 public:
  static constexpr int kMaxOrder = 8;

  /// Identity filter (H = 1).
  DiscreteFilter();

  /// Throws std::invalid_argument if the coefficients are empty, non-finite,
  /// improper (more zeros than poles), of order above kMaxOrder, or a0 == 0.
  DiscreteFilter(const std::vector<double>& num, const std::vector<double>& den);

  /// Zero the internal state.
  void Reset();

  /// Set the state to the steady state for a constant input `u`
  /// (requires H(1) finite, i.e. no pole at z = 1).
  void ResetToSteadyState(double u);

  /// y(k) from u(k).
  [[nodiscard]] double Step(double u) noexcept;

  /// H(1), the gain at DC.
  double DcGain() const;

  /// Whether all poles lie strictly inside the unit circle.
  bool IsStable() const;

  int order() const { return n_; }
  const std::vector<double>& num() const { return num_; }
  const std::vector<double>& den() const { return den_; }

 private:
  std::vector<double> num_, den_;  // as given, for reporting
  int n_ = 0;
  std::array<double, kMaxOrder + 1> b_{};  // normalised, padded to n+1
  std::array<double, kMaxOrder + 1> a_{};
  std::array<double, kMaxOrder> state_{};
};

}  // namespace retherm::control
