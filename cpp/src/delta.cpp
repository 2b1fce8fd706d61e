#include "rpdhmm/delta.hpp"

#include <cmath>

#include "rpdhmm/check.hpp"

namespace rpdhmm {
namespace {

// body(k, tau, c) for every non-zero coefficient c = w^(k)(tau), window by
// window and tau from -L(k) to L(k): the order of every sum over the taps.
template <class Body>
void for_each_tap(const DeltaWindows& windows, const Body& body) {
  for (Index k = 0; k < windows.count(); ++k) {
    const Index L = windows.half_width(k);
    const auto& w = windows.window(k);
    for (Index tau = -L; tau <= L; ++tau) {
      const double c = w[static_cast<size_t>(tau + L)];
      if (c != 0.0) body(k, tau, c);
    }
  }
}

}  // namespace

DeltaWindows DeltaWindows::standard() {
  return DeltaWindows({{1.0}, {-0.5, 0.0, 0.5}, {0.25, -0.5, 0.25}});
}

DeltaWindows::DeltaWindows(std::vector<std::vector<double>> windows)
    : windows_(std::move(windows)) {
  RPDHMM_CHECK_ARG(!windows_.empty(), "DeltaWindows", "windows", "at least one window",
                   "an empty list");
  for (size_t k = 0; k < windows_.size(); ++k) {
    const auto& w = windows_[k];
    RPDHMM_CHECK_ARG(w.size() % 2 == 1, "DeltaWindows", "windows",
                     "windows of odd length (centred on the frame)",
                     "window " << k << " of length " << w.size());
    for (double c : w)
      RPDHMM_CHECK_ARG(std::isfinite(c), "DeltaWindows", "windows", "finite coefficients",
                       "a NaN or infinite coefficient in window " << k);
    max_half_width_ = std::max<Index>(max_half_width_, (static_cast<Index>(w.size()) - 1) / 2);
  }
}

const std::vector<double>& DeltaWindows::window(Index k) const {
  RPDHMM_CHECK_ARG(k >= 0 && k < count(), "DeltaWindows.window", "k",
                   "a window index in [0, " << count() << ")", k);
  return windows_[static_cast<size_t>(k)];
}

Index DeltaWindows::num_feature_frames(Index T) const {
  RPDHMM_CHECK_ARG(T >= 0, "num_feature_frames", "T", "a number of positions >= 0", T);
  return T - 2 * max_half_width_;
}

double DeltaWindows::coefficient(Index k, Index tau) const {
  const Index L = half_width(k);
  if (tau < -L || tau > L) return 0.0;
  return window(k)[static_cast<size_t>(tau + L)];
}

RowMatrixXd DeltaWindows::features(const MatrixCRef& x) const {
  const Index T = x.rows(), m = x.cols(), K = count();
  RPDHMM_CHECK_ARG(m >= 1, "features", "x", "a T x m trajectory with m >= 1",
                   "shape " << detail::shape_str(T, m));
  const Index F = num_feature_frames(T);
  RPDHMM_CHECK_ARG(F >= 1, "features", "x",
                   "at least " << 2 * max_half_width_ + 1 << " frames (the windows' span)",
                   T << " frames");
  RPDHMM_CHECK_FINITE(x, "features", "x");
  detail::checked_product("features", "x", {F, K, m});
  RowMatrixXd xi = RowMatrixXd::Zero(F, K * m);
  const Index Lp = max_half_width_;
  for_each_tap(*this, [&](Index k, Index tau, double c) {
    xi.middleCols(k * m, m).noalias() += c * x.middleRows(Lp + tau, F);
  });
  return xi;
}

RowMatrixXd DeltaWindows::transpose_apply(const MatrixCRef& g) const {
  const Index K = count();
  RPDHMM_CHECK_ARG(g.cols() % K == 0 && g.cols() > 0, "transpose_apply", "g",
                   "a multiple of K = " << K << " columns", g.cols() << " columns");
  const Index F = g.rows(), m = g.cols() / K, Lp = max_half_width_;
  RPDHMM_CHECK_ARG(F >= 1, "transpose_apply", "g", "at least one feature frame", "0 rows");
  RPDHMM_CHECK_FINITE(g, "transpose_apply", "g");
  RowMatrixXd y = RowMatrixXd::Zero(F + 2 * Lp, m);
  for_each_tap(*this, [&](Index k, Index tau, double c) {
    y.middleRows(Lp + tau, F).noalias() += c * g.middleCols(k * m, m);
  });
  return y;
}

}  // namespace rpdhmm
