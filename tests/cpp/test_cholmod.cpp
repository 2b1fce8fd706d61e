#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>
#include <string>
#include <vector>

#include "test_support.hpp"
#include "rpdhmm/cholmod_generator.hpp"
#include "rpdhmm/generator.hpp"

using rpdhmm::DeltaWindows;
using rpdhmm::Index;
using rpdhmm::PrecisionForm;
using rpdhmm::RowMatrixXd;
using IndexVector = Eigen::Matrix<Index, Eigen::Dynamic, 1>;

namespace {

using rpdhmm_test::random_matrix;

// `count` SPD blocks of size d as a (count*d) x d block column.
RowMatrixXd random_spd_stack(std::mt19937_64& gen, Index count, Index d) {
  RowMatrixXd out(count * d, d);
  for (Index s = 0; s < count; ++s) {
    const RowMatrixXd a = random_matrix(gen, d, d);
    out.middleRows(s * d, d) =
        a * a.transpose() / static_cast<double>(d) + 0.3 * RowMatrixXd::Identity(d, d);
  }
  return out;
}

RowMatrixXd random_diag(std::mt19937_64& gen, Index count, Index d) {
  return (random_matrix(gen, count, d).array().abs() + 0.2).matrix();
}

double rel_err(const RowMatrixXd& a, const RowMatrixXd& b) { return (a - b).norm() / b.norm(); }

const std::vector<std::vector<std::vector<double>>>& window_sets() {
  static const std::vector<std::vector<std::vector<double>>> sets = {
      {{1.0}, {-0.5, 0.0, 0.5}, {0.25, -0.5, 0.25}},
      {{1.0}, {-0.2, -0.1, 0.0, 0.1, 0.2}, {0.1, 0.0, -0.2, 0.0, 0.1}},
      {{1.0}, {-0.5, 0.0, 0.5}, {0.1, -0.05, -0.1, -0.05, 0.1}, {0.1, 0, 0, -0.2, 0, 0, 0.1}},
      {{0.5, 1.0, 0.5}, {-1.0, 1.0, 0.0}},
  };
  return sets;
}

}  // namespace

TEST(Cholmod, EqualsBandedPerFrame) {
  std::mt19937_64 gen(11);
  for (const auto& ws : window_sets()) {
    const DeltaWindows w(ws);
    for (Index m : {1, 2, 3})
      for (Index T : {Index(4 * w.max_half_width() + 1), Index(50), Index(500)})
        for (bool full : {true, false}) {
          const Index F = w.num_feature_frames(T), Km = w.count() * m;
          const auto form = full ? PrecisionForm::kFull : PrecisionForm::kDiagonal;
          const RowMatrixXd mu = random_matrix(gen, F, Km);
          const RowMatrixXd p = full ? random_spd_stack(gen, F, Km) : random_diag(gen, F, Km);
          const RowMatrixXd banded = rpdhmm::mlpg(w, mu, p, form);
          const RowMatrixXd sparse = rpdhmm::cholmod_mlpg(w, mu, p, form);
          EXPECT_LT(rel_err(banded, sparse), 1e-9)
              << "L'=" << w.max_half_width() << " m=" << m << " T=" << T << " full=" << full;
        }
  }
}

TEST(Cholmod, EqualsBandedStateIndexed) {
  std::mt19937_64 gen(12);
  for (const auto& ws : window_sets()) {
    const DeltaWindows w(ws);
    for (Index m : {2, 3})
      for (bool full : {true, false}) {
        const Index N = 6, F = 300, Km = w.count() * m;
        const auto form = full ? PrecisionForm::kFull : PrecisionForm::kDiagonal;
        const RowMatrixXd mu = random_matrix(gen, N, Km);
        const RowMatrixXd p = full ? random_spd_stack(gen, N, Km) : random_diag(gen, N, Km);
        IndexVector q(F);
        for (Index i = 0; i < F; ++i) q[i] = (i * N) / F;
        const RowMatrixXd banded = rpdhmm::mlpg_states(w, mu, p, form, q);
        const RowMatrixXd sparse = rpdhmm::cholmod_mlpg_states(w, mu, p, form, q);
        EXPECT_LT(rel_err(banded, sparse), 1e-9) << "m=" << m << " full=" << full;
      }
  }
}

TEST(Cholmod, SingularSystemIsReportedNotSolved) {
  const DeltaWindows w({{-0.5, 0.0, 0.5}, {0.25, -0.5, 0.25}});
  std::mt19937_64 gen(13);
  for (Index T : {5, 200, 20000}) {
    const RowMatrixXd mu = random_matrix(gen, T - 2, 4), p = random_diag(gen, T - 2, 4);
    try {
      rpdhmm::cholmod_mlpg(w, mu, p, PrecisionForm::kDiagonal);
      ADD_FAILURE() << "no exception for T = " << T;
    } catch (const std::invalid_argument& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("rpdhmm.cholmod_mlpg: argument 'precisions'"), std::string::npos) << msg;
    }
  }
}

TEST(Cholmod, UnderdeterminedSystemIsReportedByBothSolvers) {
  // One feature frame of 5-tap windows: 3 m equations for 5 m positions.
  const DeltaWindows w({{1.0}, {-0.2, -0.1, 0.0, 0.1, 0.2}, {0.1, 0.0, -0.2, 0.0, 0.1}});
  std::mt19937_64 gen(15);
  const RowMatrixXd mu = random_matrix(gen, 1, 6), p = random_spd_stack(gen, 1, 6);
  EXPECT_THROW(rpdhmm::mlpg(w, mu, p, PrecisionForm::kFull), std::invalid_argument);
  EXPECT_THROW(rpdhmm::cholmod_mlpg(w, mu, p, PrecisionForm::kFull), std::invalid_argument);
}

TEST(Cholmod, BadInputNamesTheArgument) {
  const DeltaWindows w = DeltaWindows::standard();
  std::mt19937_64 gen(14);
  const RowMatrixXd mu = random_matrix(gen, 3, 6), p = random_spd_stack(gen, 3, 6);
  IndexVector q(4);
  q << 0, 1, 3, 2;
  try {
    rpdhmm::cholmod_mlpg_states(w, mu, p, PrecisionForm::kFull, q);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("argument 'state_index'"), std::string::npos) << e.what();
  }
  EXPECT_THROW(rpdhmm::cholmod_mlpg(w, mu, p.topRows(12), PrecisionForm::kFull),
               std::invalid_argument);
}
