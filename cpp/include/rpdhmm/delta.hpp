// rpdhmm/delta.hpp - delta windows and the feature operator W (paper eq. 3-6, 22).
//
// A feature vector stacks the static position and its "delta parameters":
//   xi_t = [Delta^(0) x_t, Delta^(1) x_t, ..., Delta^(K-1) x_t],
//   Delta^(k) x_t = sum_{tau=-L(k)}^{L(k)} w^(k)(tau) x_{t+tau}        (eq. 4)
// The paper uses w^(0) = (1), w^(1) = (-1/2, 0, 1/2), w^(2) = (1/4, -1/2, 1/4)
// (eq. 5-6). Windows are data: any list of odd-length windows works.
//
// Features exist only where every window lies inside the sequence: for a T x m
// trajectory, the F = T - 2L' frames t = L', ..., T-1-L' (0-based), with
// L' = max_k L(k) (eq. 19-21). Training and generation use the same rule.
// W (eq. 22) maps the T*m static vector to the F*K*m feature vector; it is
// applied on the fly and never stored as a matrix.
#pragma once

#include <vector>

#include "rpdhmm/fwd.hpp"

namespace rpdhmm {

/// An ordered list of odd-length delta windows (eq. 4).
class DeltaWindows {
 public:
  /// The paper's three windows: static, first and second difference (eq. 5-6).
  static DeltaWindows standard();

  /// Any non-empty list of windows; each must have odd length and finite
  /// coefficients. Throws std::invalid_argument otherwise.
  explicit DeltaWindows(std::vector<std::vector<double>> windows);

  /// Number of windows K (so a feature frame has K*m entries).
  Index count() const { return static_cast<Index>(windows_.size()); }
  /// Coefficients of window k, from tau = -L(k) to L(k); 0 <= k < count(),
  /// else std::invalid_argument.
  const std::vector<double>& window(Index k) const;
  /// L(k): half width of window k (0 <= k < count()).
  Index half_width(Index k) const { return (static_cast<Index>(window(k).size()) - 1) / 2; }
  /// L' = max_k L(k) (eq. 21).
  Index max_half_width() const { return max_half_width_; }
  /// F = T - 2L', the number of frames with features (may be <= 0), for a
  /// number of positions T >= 0 (else std::invalid_argument).
  Index num_feature_frames(Index T) const;
  /// Coefficient w^(k)(tau), zero outside the window (0 <= k < count()).
  double coefficient(Index k, Index tau) const;

  /// Features xi = W x of a T x m trajectory: an F x (K*m) matrix whose row i
  /// is frame t = L' + i and whose columns [k*m, (k+1)*m) hold Delta^(k) x_t.
  RowMatrixXd features(const MatrixCRef& x) const;

  /// The adjoint: W^T g for an F x (K*m) matrix g of finite values, F >= 1,
  /// returned as T x m with T = F + 2L'.
  RowMatrixXd transpose_apply(const MatrixCRef& g) const;

 private:
  std::vector<std::vector<double>> windows_;
  Index max_half_width_ = 0;
};

}  // namespace rpdhmm
