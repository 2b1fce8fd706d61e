// rpdhmm/banded.hpp - symmetric positive definite block-banded matrices and
// their block LDL^T (Cholesky) factor: the solver behind trajectory generation
// (eq. 24).
//
// The system W^T P W of eq. 24 couples position t only with positions
// t - 2L' .. t + 2L': it is block-banded with m x m blocks and block bandwidth
// b = 2L'. Its factor L (A = L D L^T) is lower block-banded with the
// same bandwidth, so factor, solves, sampling and the diagonal blocks of A^-1
// all cost O(n b^2 m^3) time and O(n b m^2) memory for n block rows, instead
// of O((n m)^3) and O((n m)^2) for a dense matrix. Block sizes 1, 2 and 3 run
// on fixed-size kernels; any other size works through a dynamic one.
//
// Arguments are checked once per call (RPDHMM_CHECK_ARG, std::invalid_argument):
// sizes, block indices, row ranges, tolerances, null buffers and whether a
// factor is usable. The raw buffers of the solves hold n*m doubles; their
// length cannot be checked and is the caller's contract.
#pragma once

#include <memory>

#include "rpdhmm/fwd.hpp"

namespace rpdhmm {

/// A symmetric matrix of n x n blocks, each m x m, with block (i, j) = 0 when
/// |i - j| > b. Only the lower band is stored: for block row i the blocks
/// (i, i - d), d = 0..b, each as a row-major m x m array; slots with i - d < 0
/// exist in storage and are unused.
class BlockBandedMatrix {
 public:
  /// An empty (0 x 0) matrix.
  BlockBandedMatrix() = default;
  /// n x n blocks of size m x m and block bandwidth b, all zero (or left
  /// uninitialised when `zero` is false: the caller then writes every block).
  /// Needs n >= 0, m >= 1, b >= 0 and n (b + 1) m^2 within an Index.
  BlockBandedMatrix(Index blocks, Index block_size, Index bandwidth, bool zero = true);

  /// Moves leave `other` empty (0 x 0), so that no size outlives its storage.
  BlockBandedMatrix(BlockBandedMatrix&& other) noexcept;
  BlockBandedMatrix& operator=(BlockBandedMatrix&& other) noexcept;
  BlockBandedMatrix(const BlockBandedMatrix& other);
  BlockBandedMatrix& operator=(const BlockBandedMatrix& other);

  /// n: the number of block rows.
  Index blocks() const { return n_; }
  /// m: the size of a block.
  Index block_size() const { return m_; }
  /// b: the block bandwidth.
  Index bandwidth() const { return b_; }

  /// Block (i, i - d) as a row-major m x m array, 0 <= i < n and 0 <= d <= b
  /// (else std::invalid_argument).
  double* block(Index i, Index d);
  const double* block(Index i, Index d) const;
  /// The same block as an Eigen view.
  Eigen::Map<RowMatrixXd> block_view(Index i, Index d) { return {block(i, d), m_, m_}; }
  Eigen::Map<const RowMatrixXd> block_view(Index i, Index d) const { return {block(i, d), m_, m_}; }
  /// The storage, unchecked: block (i, i - d) starts at
  /// data() + (i (b + 1) + d) m^2. For kernels that walk the band row by row.
  double* data() { return data_.get(); }
  const double* data() const { return data_.get(); }

  /// The full symmetric (n m) x (n m) matrix; for tests and small problems.
  RowMatrixXd to_dense() const;
  /// A dense row-major matrix's band (entries outside the band are ignored):
  /// `a` square with a multiple of `block_size` >= 1 rows, `bandwidth` >= 0.
  static BlockBandedMatrix from_dense(const MatrixCRef& a, Index block_size, Index bandwidth);

 private:
  struct Free {
    void operator()(double* p) const;
  };
  Index n_ = 0, m_ = 0, b_ = 0;
  std::unique_ptr<double, Free> data_;
};

/// The block LDL^T factorisation A = L D L^T of a symmetric positive definite
/// BlockBandedMatrix: L unit lower block-banded with A's bandwidth, D block
/// diagonal (m x m SPD blocks). It is square-root free, so that the serial
/// dependence of block row t on row t - 1 is one small inverse. The factor
/// lives in A's storage: the off-diagonal slots hold L_i,i-d, the diagonal
/// slot of row i holds D_i^-1.
///
/// A pivot p_j of the scalar recursion (the pivots of each D_i) is accepted
/// when p_j > tolerance * A_jj: a smaller one means that A is not positive
/// definite or singular to working precision (for eq. 24, that the windows and
/// precisions do not determine some position, e.g. delta windows without a
/// static window).
class BlockBandedCholesky {
 public:
  /// Relative pivot tolerance used by default.
  static constexpr double kDefaultTolerance = 1e-11;

  /// An empty factor (of a 0 x 0 matrix).
  BlockBandedCholesky() = default;

  /// Factor `a` (consumed) in O(n b^2 m^3) time. Check info() before use.
  /// `tolerance` must be finite and >= 0.
  explicit BlockBandedCholesky(BlockBandedMatrix a, double tolerance = kDefaultTolerance);

  /// Factor block rows [begin, end) of `a` in place (to the storage form
  /// above), given that rows < begin hold the factor already and rows >= begin
  /// hold A. Returns the first block row whose pivot fails the tolerance, or
  /// -1. Lets a caller interleave assembly and factorisation row by row.
  /// Needs 0 <= begin <= end <= n and a finite tolerance >= 0.
  static Index factor_rows(BlockBandedMatrix& a, Index begin, Index end,
                           double tolerance = kDefaultTolerance);
  /// Forward substitution L z = r for block rows [begin, end) of r (n x m
  /// row-major, in place), given rows < begin of r already solved.
  /// Needs 0 <= begin <= end <= n and r non-null when the range is not empty.
  static void forward_rows(const BlockBandedMatrix& l, Index begin, Index end, double* r);
  /// Adopt an already factored matrix (e.g. from factor_rows over all rows).
  static BlockBandedCholesky from_factor(BlockBandedMatrix l);

  /// -1 on success, else the block row where factorisation stopped.
  Index info() const { return info_; }
  /// The factor in its storage form.
  const BlockBandedMatrix& factor() const { return l_; }
  /// L (unit lower) as a dense (n m) x (n m) matrix; for tests and small
  /// problems. This and diagonal_blocks() need a successful factorisation.
  RowMatrixXd lower_dense() const;
  /// The blocks D_i as an (n m) x m block column; for tests.
  RowMatrixXd diagonal_blocks() const;

  /// Solve A x = r in place; r has n*m entries (an n x m row-major array).
  /// This and the functions below need a successful factorisation (info()
  /// = -1) and a non-null buffer when n > 0, else std::invalid_argument.
  void solve_in_place(double* r) const;
  /// The second half of a solve: x = L^-T D^-1 z in place, for z = L^-1 r
  /// from forward_rows.
  void back_substitute_in_place(double* z) const;
  /// x = L^-T C z in place, with C the lower Cholesky factor of each D_i^-1:
  /// z ~ N(0, I) gives x ~ N(0, A^-1).
  void color_in_place(double* z) const;

  /// The n diagonal m x m blocks of A^-1 as an (n m) x m block column, by the
  /// selected-inverse recursion of Takahashi et al. on the factor: with
  /// S = A^-1, S L = L^-T D^-1 gives, for j = i + b .. i,
  ///   S_ji = delta_ji D_i^-1 - sum_{k=i+1}^{i+b} S_jk L_ki,
  /// which needs only S's band. O(n b^2 m^3) time, O(b^2 m^2) extra memory.
  RowMatrixXd inverse_diagonal_blocks() const;

 private:
  void check_factored(const char* function) const;
  void check_buffer(const double* r, const char* function) const;
  BlockBandedMatrix l_;
  Index info_ = -1;
};

}  // namespace rpdhmm
