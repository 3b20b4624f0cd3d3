#include "retherm/control/discrete_filter.h"

#include <Eigen/Dense>
#include <cmath>
#include <stdexcept>
#include <string>

#include "validation.h"

namespace retherm::control {

DiscreteFilter::DiscreteFilter() : num_{1.0}, den_{1.0}, n_(0) {
  b_[0] = 1.0;
  a_[0] = 1.0;
}

DiscreteFilter::DiscreteFilter(const std::vector<double>& num, const std::vector<double>& den) : num_(num), den_(den) {
  if (num.empty()) throw std::invalid_argument("prefilter.num is empty: must have at least one coefficient");
  if (den.empty()) throw std::invalid_argument("prefilter.den is empty: must have at least one coefficient");
  for (size_t i = 0; i < num.size(); ++i) internal::RequireFinite("prefilter.num[" + std::to_string(i) + "]", num[i]);
  for (size_t i = 0; i < den.size(); ++i) internal::RequireFinite("prefilter.den[" + std::to_string(i) + "]", den[i]);
  if (den[0] == 0.0) internal::Invalid("prefilter.den[0]", den[0], "non-zero (leading coefficient)");
  if (num.size() > den.size()) {
    throw std::invalid_argument("prefilter has " + std::to_string(num.size()) + " numerator and " +
                                std::to_string(den.size()) +
                                " denominator coefficients: must be proper (len(num) <= len(den))");
  }
  n_ = static_cast<int>(den.size()) - 1;
  if (n_ > kMaxOrder) {
    throw std::invalid_argument("prefilter order " + std::to_string(n_) +
                                " is invalid: must be <= " + std::to_string(kMaxOrder));
  }
  // Pad the numerator on the left so both are in powers z^n ... z^0, then
  // divide by z^n: H = (b0 + b1 q^-1 + ...)/(1 + a1 q^-1 + ...).
  const size_t pad = den.size() - num.size();
  for (int i = 0; i <= n_; ++i) {
    b_[i] = (static_cast<size_t>(i) < pad ? 0.0 : num[i - pad]) / den[0];
    a_[i] = den[i] / den[0];
  }
  Reset();
}

void DiscreteFilter::Reset() { state_.fill(0.0); }

double DiscreteFilter::Step(double u) noexcept {
  // Transposed direct form II:
  //   y = b0 u + s0;  s_i = s_{i+1} + b_{i+1} u - a_{i+1} y.
  const double y = b_[0] * u + (n_ > 0 ? state_[0] : 0.0);
  for (int i = 0; i < n_; ++i) {
    const double next = (i + 1 < n_) ? state_[i + 1] : 0.0;
    state_[i] = next + b_[i + 1] * u - a_[i + 1] * y;
  }
  return y;
}

double DiscreteFilter::DcGain() const {
  double nb = 0.0, na = 0.0;
  for (int i = 0; i <= n_; ++i) {
    nb += b_[i];
    na += a_[i];
  }
  return nb / na;
}

void DiscreteFilter::ResetToSteadyState(double u) {
  const double y = DcGain() * u;
  if (!std::isfinite(y)) throw std::invalid_argument("prefilter has a pole at z = 1: no steady state");
  // In steady state: s_i = sum_{j>i} (b_j u - a_j y).
  for (int i = n_ - 1; i >= 0; --i) {
    const double next = (i + 1 < n_) ? state_[i + 1] : 0.0;
    state_[i] = next + b_[i + 1] * u - a_[i + 1] * y;
  }
}

bool DiscreteFilter::IsStable() const {
  if (n_ == 0) return true;
  // Roots of z^n + a1 z^(n-1) + ... + an as eigenvalues of the companion matrix.
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(n_, n_);
  for (int j = 0; j < n_; ++j) c(0, j) = -a_[j + 1];
  for (int i = 1; i < n_; ++i) c(i, i - 1) = 1.0;
  const Eigen::VectorXcd ev = c.eigenvalues();
  for (int i = 0; i < n_; ++i)
    if (std::abs(ev[i]) >= 1.0) return false;
  return true;
}

}  // namespace retherm::control
