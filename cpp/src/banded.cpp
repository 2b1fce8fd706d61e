#include "rpdhmm/banded.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

namespace rpdhmm {
namespace {

// Fixed-size block types for M = 1, 2, 3; Eigen::Dynamic for any other size.
template <int M>
using Block = Eigen::Matrix<double, M, M, Eigen::RowMajor>;
template <int M>
using Vec = Eigen::Matrix<double, M, 1>;
template <int M>
using BlockMap = Eigen::Map<Block<M>>;
template <int M>
using CBlockMap = Eigen::Map<const Block<M>>;
template <int M>
using VecMap = Eigen::Map<Vec<M>>;

// Call f.template run<M>() with M the compile-time block size when m <= 3.
template <typename F>
auto dispatch(Index m, F&& f) {
  switch (m) {
    case 1:
      return f.template run<1>();
    case 2:
      return f.template run<2>();
    case 3:
      return f.template run<3>();
    default:
      return f.template run<Eigen::Dynamic>();
  }
}

template <int M>
Index factor_rows_impl(BlockBandedMatrix& a, Index begin, Index end, double tol) {
  const Index m = a.block_size(), b = a.bandwidth();
  Block<M> s(m, m), l(m, m);
  for (Index t = begin; t < end; ++t) {
    const Index dmax = std::min(b, t);
    // Off-diagonal blocks, farthest first: L_t,t-d = (A_t,t-d - sum_{e>d} L_t,t-e L_t-d,t-e^T)
    // L_t-d,t-d^-T.
    for (Index d = dmax; d >= 1; --d) {
      BlockMap<M> x(a.block(t, d), m, m);
      for (Index e = d + 1; e <= dmax; ++e)
        x.noalias() -= CBlockMap<M>(a.block(t, e), m, m) *
                       CBlockMap<M>(a.block(t - d, e - d), m, m).transpose();
      CBlockMap<M> ldd(a.block(t - d, 0), m, m);
      ldd.transpose()
          .template triangularView<Eigen::Upper>()
          .template solveInPlace<Eigen::OnTheRight>(x);
    }
    // Diagonal block: Cholesky of the Schur complement, pivot by pivot.
    BlockMap<M> diag(a.block(t, 0), m, m);
    s = diag;
    for (Index d = 1; d <= dmax; ++d) {
      CBlockMap<M> ltd(a.block(t, d), m, m);
      s.noalias() -= ltd * ltd.transpose();
    }
    l.setZero();
    for (Index j = 0; j < m; ++j) {
      double p = s(j, j);
      for (Index k = 0; k < j; ++k) p -= l(j, k) * l(j, k);
      if (!(p > 0.0) || !(p > tol * diag(j, j))) return t;
      const double ljj = std::sqrt(p);
      l(j, j) = ljj;
      for (Index i = j + 1; i < m; ++i) {
        double v = s(i, j);
        for (Index k = 0; k < j; ++k) v -= l(i, k) * l(j, k);
        l(i, j) = v / ljj;
      }
    }
    diag = l;
  }
  return -1;
}

template <int M>
void forward_rows_impl(const BlockBandedMatrix& l, Index begin, Index end, double* r) {
  const Index m = l.block_size(), b = l.bandwidth();
  Vec<M> y(m);
  for (Index t = begin; t < end; ++t) {
    VecMap<M> rt(r + t * m, m);
    y = rt;
    const Index dmax = std::min(b, t);
    for (Index d = 1; d <= dmax; ++d)
      y.noalias() -= CBlockMap<M>(l.block(t, d), m, m) * VecMap<M>(r + (t - d) * m, m);
    CBlockMap<M>(l.block(t, 0), m, m).template triangularView<Eigen::Lower>().solveInPlace(y);
    rt = y;
  }
}

template <int M>
void backward_impl(const BlockBandedMatrix& l, double* y) {
  const Index n = l.blocks(), m = l.block_size(), b = l.bandwidth();
  Vec<M> x(m);
  for (Index t = n - 1; t >= 0; --t) {
    VecMap<M> yt(y + t * m, m);
    x = yt;
    const Index dmax = std::min(b, n - 1 - t);
    for (Index d = 1; d <= dmax; ++d)
      x.noalias() -=
          CBlockMap<M>(l.block(t + d, d), m, m).transpose() * VecMap<M>(y + (t + d) * m, m);
    CBlockMap<M>(l.block(t, 0), m, m)
        .transpose()
        .template triangularView<Eigen::Upper>()
        .solveInPlace(x);
    yt = x;
  }
}

template <int M>
RowMatrixXd inverse_diagonal_impl(const BlockBandedMatrix& l) {
  const Index n = l.blocks(), m = l.block_size(), b = l.bandwidth();
  RowMatrixXd out(n * m, m);
  // Ring buffer of S's band for the columns i .. i+b: slot (i mod (b+1), d) holds S_{i+d, i}.
  std::vector<Block<M>, Eigen::aligned_allocator<Block<M>>> ring(
      static_cast<size_t>((b + 1) * (b + 1)), Block<M>::Zero(m, m));
  auto slot = [&](Index col, Index d) -> Block<M>& {
    return ring[static_cast<size_t>((col % (b + 1)) * (b + 1) + d)];
  };
  Block<M> linv(m, m), x(m, m);
  for (Index i = n - 1; i >= 0; --i) {
    CBlockMap<M> lii(l.block(i, 0), m, m);
    linv = lii.template triangularView<Eigen::Lower>().solve(Block<M>::Identity(m, m));
    const Index kmax = std::min(b, n - 1 - i);
    for (Index d = kmax; d >= 1; --d) {  // S_{i+d, i}
      x.setZero();
      for (Index e = 1; e <= kmax; ++e) {
        CBlockMap<M> lki(l.block(i + e, e), m, m);
        if (d >= e)
          x.noalias() -= slot(i + e, d - e) * lki;
        else
          x.noalias() -= slot(i + d, e - d).transpose() * lki;
      }
      slot(i, d).noalias() = x * linv;
    }
    x = linv.transpose();
    for (Index e = 1; e <= kmax; ++e)
      x.noalias() -= slot(i, e).transpose() * CBlockMap<M>(l.block(i + e, e), m, m);
    Block<M>& sii = slot(i, 0);
    sii.noalias() = x * linv;
    sii = 0.5 * (sii + sii.transpose()).eval();
    out.middleRows(i * m, m) = sii;
  }
  return out;
}

struct FactorRows {
  BlockBandedMatrix& a;
  Index begin, end;
  double tol;
  template <int M>
  Index run() const {
    return factor_rows_impl<M>(a, begin, end, tol);
  }
};
struct ForwardRows {
  const BlockBandedMatrix& l;
  Index begin, end;
  double* r;
  template <int M>
  int run() const {
    forward_rows_impl<M>(l, begin, end, r);
    return 0;
  }
};
struct Backward {
  const BlockBandedMatrix& l;
  double* y;
  template <int M>
  int run() const {
    backward_impl<M>(l, y);
    return 0;
  }
};
struct InverseDiagonal {
  const BlockBandedMatrix& l;
  template <int M>
  RowMatrixXd run() const {
    return inverse_diagonal_impl<M>(l);
  }
};

}  // namespace

BlockBandedMatrix::BlockBandedMatrix(Index blocks, Index block_size, Index bandwidth, bool zero)
    : n_(blocks), m_(block_size), b_(bandwidth) {
  const Index size = n_ * (b_ + 1) * m_ * m_;
  data_.reset(zero ? new double[static_cast<size_t>(size)]()
                   : new double[static_cast<size_t>(size)]);
}

BlockBandedMatrix::BlockBandedMatrix(const BlockBandedMatrix& other)
    : BlockBandedMatrix(other.n_, other.m_, other.b_, false) {
  std::memcpy(data_.get(), other.data_.get(),
              sizeof(double) * static_cast<size_t>(n_ * (b_ + 1) * m_ * m_));
}

BlockBandedMatrix& BlockBandedMatrix::operator=(const BlockBandedMatrix& other) {
  if (this != &other) *this = BlockBandedMatrix(other);
  return *this;
}

RowMatrixXd BlockBandedMatrix::to_dense() const {
  RowMatrixXd a = RowMatrixXd::Zero(n_ * m_, n_ * m_);
  for (Index i = 0; i < n_; ++i)
    for (Index d = 0; d <= std::min(b_, i); ++d) {
      a.block(i * m_, (i - d) * m_, m_, m_) = block_view(i, d);
      if (d > 0) a.block((i - d) * m_, i * m_, m_, m_) = block_view(i, d).transpose();
    }
  return a;
}

BlockBandedMatrix BlockBandedMatrix::from_dense(const MatrixCRef& a, Index block_size,
                                                Index bandwidth) {
  const Index n = a.rows() / block_size;
  BlockBandedMatrix out(n, block_size, bandwidth);
  for (Index i = 0; i < n; ++i)
    for (Index d = 0; d <= std::min(bandwidth, i); ++d)
      out.block_view(i, d) = a.block(i * block_size, (i - d) * block_size, block_size, block_size);
  return out;
}

BlockBandedCholesky::BlockBandedCholesky(BlockBandedMatrix a, double tolerance) : l_(std::move(a)) {
  info_ = factor_rows(l_, 0, l_.blocks(), tolerance);
}

Index BlockBandedCholesky::factor_rows(BlockBandedMatrix& a, Index begin, Index end,
                                       double tolerance) {
  return dispatch(a.block_size(), FactorRows{a, begin, end, tolerance});
}

void BlockBandedCholesky::forward_rows(const BlockBandedMatrix& l, Index begin, Index end,
                                       double* r) {
  dispatch(l.block_size(), ForwardRows{l, begin, end, r});
}

BlockBandedCholesky BlockBandedCholesky::from_factor(BlockBandedMatrix l) {
  BlockBandedCholesky c;
  c.l_ = std::move(l);
  return c;
}

void BlockBandedCholesky::solve_in_place(double* r) const {
  solve_lower_in_place(r);
  solve_upper_in_place(r);
}

void BlockBandedCholesky::solve_lower_in_place(double* r) const {
  forward_rows(l_, 0, l_.blocks(), r);
}

void BlockBandedCholesky::solve_upper_in_place(double* y) const {
  dispatch(l_.block_size(), Backward{l_, y});
}

RowMatrixXd BlockBandedCholesky::inverse_diagonal_blocks() const {
  return dispatch(l_.block_size(), InverseDiagonal{l_});
}

}  // namespace rpdhmm
