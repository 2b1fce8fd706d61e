// Private to the library: the one test of "positive definite" for the
// covariance blocks the HMM and the frames receive.
#pragma once

#include <Eigen/Cholesky>
#include <cmath>

#include "rpdhmm/fwd.hpp"

namespace rpdhmm {
namespace detail {

/// A pivot of the Cholesky factor below this fraction of its diagonal entry
/// means the block is singular to working precision. The smallest pivot ratio
/// is about 400 / cond for the blocks of tests/python/test_numerical_edges.py:
/// condition numbers up to 1e14 pass, 1e16 and beyond are refused whatever
/// their last bits.
constexpr double kSpdPivotTolerance = 1e-12;

/// True when `llt` (the Cholesky factorisation of S) succeeded and every
/// pivot L(j, j)^2 exceeds kSpdPivotTolerance * S(j, j). Eigen's LLT alone
/// accepts a block whose smallest eigenvalue is below the rounding of the
/// others, and whether it does then depends on the last bits of S.
template <class Llt, class Mat>
bool positive_definite(const Llt& llt, const Mat& S) {
  if (llt.info() != Eigen::Success) return false;
  const auto& L = llt.matrixLLT();
  for (Index j = 0; j < S.rows(); ++j) {
    const double pivot = L(j, j) * L(j, j);
    if (!std::isfinite(pivot) || !(pivot > kSpdPivotTolerance * S(j, j))) return false;
  }
  return true;
}

}  // namespace detail
}  // namespace rpdhmm
