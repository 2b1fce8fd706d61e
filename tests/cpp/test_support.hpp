// Helpers shared by the C++ tests: random matrices and error messages.
#pragma once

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
