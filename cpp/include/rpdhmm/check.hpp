// rpdhmm/check.hpp - argument checks at the library boundary.
//
// Every public entry point validates its arguments with RPDHMM_CHECK_ARG and
// throws std::invalid_argument (ValueError in Python) whose message names the
// argument, says what was expected and what came, e.g.
//   rpdhmm.generate: argument 'precisions': expected 38 blocks of 6x6, got 37 blocks of 6x6
// The library never aborts on user input; internal invariants stay assert()s.
#pragma once

#include <cmath>
#include <initializer_list>
#include <sstream>
#include <stdexcept>
#include <string>

#include "rpdhmm/fwd.hpp"

namespace rpdhmm {
namespace detail {

[[noreturn]] void throw_invalid_argument(const char* function, const char* argument,
                                         const std::string& expected, const std::string& got);

/// "(3, 4)"-style text for a shape.
std::string shape_str(Index rows, Index cols);

/// The product of non-negative counts (rows, columns, blocks, draws), or
/// std::invalid_argument naming `function` and `argument` when a count is
/// negative or the product does not fit in an Index (2^63 - 1): sizes are
/// multiplied through this before anything is allocated or indexed with them.
Index checked_product(const char* function, const char* argument,
                      std::initializer_list<Index> counts);

/// Index of the first non-finite entry of a matrix, or -1.
template <typename Derived>
Index first_non_finite(const Eigen::DenseBase<Derived>& a) {
  for (Index i = 0; i < a.rows(); ++i)
    for (Index j = 0; j < a.cols(); ++j)
      if (!std::isfinite(a(i, j))) return i;
  return -1;
}

}  // namespace detail
}  // namespace rpdhmm

/// Throw std::invalid_argument unless `cond`; `expected` and `got` are stream
/// expressions, e.g. RPDHMM_CHECK_ARG(x.cols() == m, "generate", "x", "m = " << m, x.cols()).
#define RPDHMM_CHECK_ARG(cond, function, argument, expected, got)                          \
  do {                                                                                     \
    if (!(cond)) {                                                                         \
      std::ostringstream rpdhmm_expected_, rpdhmm_got_;                                    \
      rpdhmm_expected_ << expected;                                                        \
      rpdhmm_got_ << got;                                                                  \
      ::rpdhmm::detail::throw_invalid_argument(function, argument, rpdhmm_expected_.str(), \
                                               rpdhmm_got_.str());                         \
    }                                                                                      \
  } while (0)

/// Check that every entry of a matrix expression is finite.
#define RPDHMM_CHECK_FINITE(mat, function, argument)                             \
  do {                                                                           \
    const ::rpdhmm::Index rpdhmm_bad_ = ::rpdhmm::detail::first_non_finite(mat); \
    RPDHMM_CHECK_ARG(rpdhmm_bad_ < 0, function, argument, "finite values",       \
                     "a NaN or infinite value in row " << rpdhmm_bad_);          \
  } while (0)
