// The block-banded matrix and its block LDL^T factor (rpdhmm/banded.hpp)
// against dense Eigen: solves, the factor, row-by-row factorisation, coloured
// noise and the selected inverse.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>

#include "rpdhmm/banded.hpp"
#include "test_support.hpp"

using rpdhmm::BlockBandedCholesky;
using rpdhmm::BlockBandedMatrix;
using rpdhmm::Index;
using rpdhmm::RowMatrixXd;

namespace {

using rpdhmm_test::random_matrix;
using rpdhmm_test::random_spd;
using rpdhmm_test::rel_err;

// A random SPD block-banded matrix (diagonally dominant by blocks).
RowMatrixXd random_banded_spd(std::mt19937_64& gen, Index n, Index m, Index b) {
  RowMatrixXd a = RowMatrixXd::Zero(n * m, n * m);
  for (Index i = 0; i < n; ++i)
    for (Index d = 1; d <= std::min(b, i); ++d) {
      const RowMatrixXd blk = 0.3 * random_matrix(gen, m, m);
      a.block(i * m, (i - d) * m, m, m) = blk;
      a.block((i - d) * m, i * m, m, m) = blk.transpose();
    }
  for (Index i = 0; i < n; ++i)
    a.block(i * m, i * m, m, m) += random_spd(gen, m) + 2.0 * b * RowMatrixXd::Identity(m, m);
  return a;
}

// The dense solution of A x = r for r an n x m row-major right-hand side.
RowMatrixXd dense_solve(const RowMatrixXd& A, const RowMatrixXd& r) {
  const Eigen::VectorXd x = A.llt().solve(Eigen::Map<const Eigen::VectorXd>(r.data(), r.size()));
  return Eigen::Map<const RowMatrixXd>(x.data(), r.rows(), r.cols());
}

}  // namespace

TEST(Banded, CholeskySolveAndInverseMatchDense) {
  std::mt19937_64 gen(1);
  for (Index m : {1, 2, 3, 4, 6})  // 6 at b = 2: the compiled pose kernel
    for (Index b : {0, 1, 2, 4})
      for (Index n : {1, 2, 5, 17}) {
        const RowMatrixXd A = random_banded_spd(gen, n, m, b);
        const BlockBandedMatrix band = BlockBandedMatrix::from_dense(A, m, b);
        ASSERT_LT(rel_err(band.to_dense(), A), 1e-15);
        const BlockBandedCholesky chol(band);
        ASSERT_EQ(chol.info(), -1) << "m=" << m << " b=" << b << " n=" << n;
        const RowMatrixXd r = random_matrix(gen, n, m);
        RowMatrixXd x = r;
        chol.solve_in_place(x.data());
        const Eigen::VectorXd xd =
            A.llt().solve(Eigen::Map<const Eigen::VectorXd>(r.data(), r.size()));
        EXPECT_LT((Eigen::Map<const Eigen::VectorXd>(x.data(), x.size()) - xd).norm(),
                  1e-12 * xd.norm())
            << "m=" << m << " b=" << b << " n=" << n;
        const RowMatrixXd inv = A.inverse();
        const RowMatrixXd blocks = chol.inverse_diagonal_blocks();
        for (Index i = 0; i < n; ++i)
          EXPECT_LT(rel_err(blocks.middleRows(i * m, m), inv.block(i * m, i * m, m, m)), 1e-12)
              << "m=" << m << " b=" << b << " n=" << n << " block " << i;
        // L D L^T reproduces A.
        const RowMatrixXd L = chol.lower_dense(), Dblocks = chol.diagonal_blocks();
        RowMatrixXd D = RowMatrixXd::Zero(n * m, n * m);
        for (Index i = 0; i < n; ++i) D.block(i * m, i * m, m, m) = Dblocks.middleRows(i * m, m);
        EXPECT_LT(rel_err(L * D * L.transpose(), A), 1e-13);
      }
}

TEST(Banded, ReportsTheFirstRowThatIsNotPositiveDefinite) {
  RowMatrixXd A(3, 3);
  A << 2, -1, 0, -1, 2, -1, 0, -1, -5;
  const BlockBandedCholesky chol(BlockBandedMatrix::from_dense(A, 1, 1));
  EXPECT_EQ(chol.info(), 2);
  // A singular path Laplacian: the last pivot vanishes.
  RowMatrixXd Lap = RowMatrixXd::Zero(6, 6);
  for (Index i = 0; i < 5; ++i) {
    Lap(i, i) += 1;
    Lap(i + 1, i + 1) += 1;
    Lap(i, i + 1) = Lap(i + 1, i) = -1;
  }
  EXPECT_EQ(BlockBandedCholesky(BlockBandedMatrix::from_dense(Lap, 1, 1)).info(), 5);
}

TEST(Banded, RowByRowFactorAndSolveEqualTheWholeOnes) {
  std::mt19937_64 gen(2);
  for (Index m : {1, 2, 3, 5})
    for (Index b : {1, 2, 4}) {
      const Index n = 19;
      const RowMatrixXd A = random_banded_spd(gen, n, m, b);
      // Factor rows [0, 7) then [7, n), as a caller that assembles row by row does.
      BlockBandedMatrix rows = BlockBandedMatrix::from_dense(A, m, b);
      ASSERT_EQ(BlockBandedCholesky::factor_rows(rows, 0, 7), -1);
      ASSERT_EQ(BlockBandedCholesky::factor_rows(rows, 7, n), -1);
      const BlockBandedCholesky by_rows = BlockBandedCholesky::from_factor(std::move(rows));
      const BlockBandedCholesky whole(BlockBandedMatrix::from_dense(A, m, b));
      ASSERT_EQ(whole.info(), -1);
      EXPECT_LT(rel_err(by_rows.lower_dense(), whole.lower_dense()), 1e-14)
          << "m=" << m << " b=" << b;
      EXPECT_LT(rel_err(by_rows.diagonal_blocks(), whole.diagonal_blocks()), 1e-14)
          << "m=" << m << " b=" << b;
      // Forward substitution in two ranges, then the back substitution: a solve.
      const RowMatrixXd r = random_matrix(gen, n, m);
      RowMatrixXd z = r;
      BlockBandedCholesky::forward_rows(by_rows.factor(), 0, 5, z.data());
      BlockBandedCholesky::forward_rows(by_rows.factor(), 5, n, z.data());
      by_rows.back_substitute_in_place(z.data());
      RowMatrixXd x = r;
      whole.solve_in_place(x.data());
      EXPECT_LT(rel_err(z, x), 1e-14) << "m=" << m << " b=" << b;
      const RowMatrixXd ref = dense_solve(A, r);
      EXPECT_LT(rel_err(x, ref), 1e-12) << "m=" << m << " b=" << b;
    }
}

TEST(Banded, ColouredNoiseHasTheInverseAsCovariance) {
  // x = L^-T C z for each unit vector z: the columns X satisfy X X^T = A^-1.
  std::mt19937_64 gen(3);
  for (Index m : {1, 2, 3})
    for (Index b : {0, 1, 3}) {
      const Index n = 9, size = n * m;
      const RowMatrixXd A = random_banded_spd(gen, n, m, b);
      const BlockBandedCholesky chol(BlockBandedMatrix::from_dense(A, m, b));
      ASSERT_EQ(chol.info(), -1);
      RowMatrixXd X(size, size);
      for (Index k = 0; k < size; ++k) {
        Eigen::VectorXd z = Eigen::VectorXd::Unit(size, k);
        chol.color_in_place(z.data());
        X.col(k) = z;
      }
      EXPECT_LT(rel_err(X * X.transpose(), A.inverse()), 1e-12) << "m=" << m << " b=" << b;
    }
}

TEST(Banded, ABandedMatrixWithFewerBlocksThanItsBandwidthIsDense) {
  // Bandwidth beyond n - 1 stores the whole matrix: the solve is the dense one.
  std::mt19937_64 gen(4);
  const Index n = 3, m = 2;
  const RowMatrixXd A = random_banded_spd(gen, n, m, n - 1);
  const BlockBandedCholesky chol(BlockBandedMatrix::from_dense(A, m, 5));
  ASSERT_EQ(chol.info(), -1);
  const RowMatrixXd r = random_matrix(gen, n, m);
  RowMatrixXd x = r;
  chol.solve_in_place(x.data());
  EXPECT_LT(rel_err(x, dense_solve(A, r)), 1e-13);
}
