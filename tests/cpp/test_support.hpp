// Helpers shared by the C++ tests: random matrices and error messages.
#pragma once

#include <algorithm>
#include <functional>
#include <random>
#include <stdexcept>
#include <string>

#include "rpdhmm/fwd.hpp"

namespace rpdhmm_test {

/// A rows x cols matrix of independent N(0, scale^2) draws from `gen`, row by row.
template <class Generator>
rpdhmm::RowMatrixXd random_matrix(Generator& gen, rpdhmm::Index rows, rpdhmm::Index cols,
                                  double scale = 1.0) {
  std::normal_distribution<double> n(0.0, scale);
  rpdhmm::RowMatrixXd a(rows, cols);
  for (rpdhmm::Index i = 0; i < a.size(); ++i) a.data()[i] = n(gen);
  return a;
}

/// A d x d symmetric positive definite matrix with eigenvalues roughly in [0.5, 5].
template <class Generator>
rpdhmm::RowMatrixXd random_spd(Generator& gen, rpdhmm::Index d) {
  const rpdhmm::RowMatrixXd a = random_matrix(gen, d, d);
  return (a * a.transpose() / static_cast<double>(d) +
          0.5 * rpdhmm::RowMatrixXd::Identity(d, d))
      .eval();
}

/// |a - b| / |b| in the Frobenius norm.
inline double rel_err(const rpdhmm::RowMatrixXd& a, const rpdhmm::RowMatrixXd& b) {
  return (a - b).norm() / std::max(1e-300, b.norm());
}

/// The message of the std::invalid_argument `f` throws, or "no exception".
inline std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "no exception";
}

}  // namespace rpdhmm_test
