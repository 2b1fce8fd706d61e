#include "rpdhmm/banded.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>
#include <vector>

#ifdef __linux__
#include <sys/mman.h>
#endif

#include "banded_kernels.hpp"

namespace rpdhmm {
namespace {

using namespace kernels;  // NOLINT(build/namespaces): the kernels of this file

// Storage of `count` doubles; large blocks are 2 MiB aligned and, on Linux,
// backed by transparent huge pages (a million-frame band then takes a few
// hundred page faults instead of tens of thousands).
double* allocate(Index count) {
  const size_t bytes = sizeof(double) * static_cast<size_t>(std::max<Index>(count, 1));
  constexpr size_t kHuge = size_t(2) << 20;
  void* p = nullptr;
  if (bytes >= 4 * kHuge) {
    p = std::aligned_alloc(kHuge, (bytes + kHuge - 1) / kHuge * kHuge);
#ifdef MADV_HUGEPAGE
    if (p) madvise(p, bytes, MADV_HUGEPAGE);
#endif
  } else {
    p = std::malloc(bytes);
  }
  if (!p) throw std::bad_alloc();
  return static_cast<double*>(p);
}

template <int M, int B>
RowMatrixXd inverse_diagonal_impl(const BlockBandedMatrix& l) {
  const Index n = l.blocks(), m = block_size<M>(l), b = bandwidth<B>(l);
  RowMatrixXd out(n * m, m);
  // Ring buffer of S's band for the columns i .. i+b: slot (i mod (b+1), d) holds S_{i+d, i}.
  std::vector<Block<M>, Eigen::aligned_allocator<Block<M>>> ring(
      static_cast<size_t>((b + 1) * (b + 1)), Block<M>::Zero(m, m));
  auto slot = [&](Index col, Index d) -> Block<M>& {
    return ring[static_cast<size_t>((col % (b + 1)) * (b + 1) + d)];
  };
  // S L = L^-T D^-1 (block upper triangular with diagonal D^-1) gives, for j = i + b .. i,
  //   S_ji = delta_ji D_i^-1 - sum_{k=i+1}^{i+b} S_jk L_ki.
  Block<M> x(m, m);
  for (Index i = n - 1; i >= 0; --i) {
    const Index kmax = std::min(b, n - 1 - i);
    for (Index d = kmax; d >= 0; --d) {  // S_{i+d, i}
      if (d == 0)
        x = CBlockMap<M>(l.block(i, 0), m, m);
      else
        x.setZero();
      for (Index e = 1; e <= kmax; ++e) {
        CBlockMap<M> lki(l.block(i + e, e), m, m);
        if (d >= e)
          x.noalias() -= slot(i + e, d - e) * lki;
        else
          x.noalias() -= slot(i + d, e - d).transpose() * lki;
      }
      slot(i, d) = x;
    }
    Block<M>& sii = slot(i, 0);
    sii = 0.5 * (sii + sii.transpose()).eval();
    out.middleRows(i * m, m) = sii;
  }
  return out;
}

struct FactorRows {
  BlockBandedMatrix& a;
  Index begin, end;
  double tol;
  template <int M, int B>
  Index run() const {
    for (Index t = begin; t < end; ++t)
      if (!factor_row<M, B>(a, t, tol)) return t;
    return -1;
  }
};
struct ForwardRows {
  const BlockBandedMatrix& l;
  Index begin, end;
  double* r;
  template <int M, int B>
  int run() const {
    for (Index t = begin; t < end; ++t) forward_row<M, B>(l, t, r);
    return 0;
  }
};
template <bool Sample>
struct Backward {
  const BlockBandedMatrix& l;
  double* y;
  template <int M, int B>
  int run() const {
    backward<M, B, Sample>(l, y);
    return 0;
  }
};
struct InverseDiagonal {
  const BlockBandedMatrix& l;
  template <int M, int B>
  RowMatrixXd run() const {
    return inverse_diagonal_impl<M, B>(l);
  }
};

}  // namespace

void BlockBandedMatrix::Free::operator()(double* p) const { std::free(p); }

BlockBandedMatrix::BlockBandedMatrix(Index blocks, Index block_size, Index bandwidth, bool zero)
    : n_(blocks), m_(block_size), b_(bandwidth) {
  const Index size = n_ * (b_ + 1) * m_ * m_;
  data_.reset(allocate(size));
  if (zero) std::memset(data_.get(), 0, sizeof(double) * static_cast<size_t>(size));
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

RowMatrixXd BlockBandedCholesky::lower_dense() const {
  const Index n = l_.blocks(), m = l_.block_size(), b = l_.bandwidth();
  RowMatrixXd out = RowMatrixXd::Identity(n * m, n * m);
  for (Index i = 0; i < n; ++i)
    for (Index d = 1; d <= std::min(b, i); ++d)
      out.block(i * m, (i - d) * m, m, m) = l_.block_view(i, d);
  return out;
}

RowMatrixXd BlockBandedCholesky::diagonal_blocks() const {
  const Index n = l_.blocks(), m = l_.block_size();
  RowMatrixXd out(n * m, m);
  for (Index i = 0; i < n; ++i) out.middleRows(i * m, m) = l_.block_view(i, 0).inverse();
  return out;
}

BlockBandedCholesky::BlockBandedCholesky(BlockBandedMatrix a, double tolerance) : l_(std::move(a)) {
  info_ = factor_rows(l_, 0, l_.blocks(), tolerance);
}

Index BlockBandedCholesky::factor_rows(BlockBandedMatrix& a, Index begin, Index end,
                                       double tolerance) {
  return dispatch(a.block_size(), a.bandwidth(), FactorRows{a, begin, end, tolerance});
}

void BlockBandedCholesky::forward_rows(const BlockBandedMatrix& l, Index begin, Index end,
                                       double* r) {
  dispatch(l.block_size(), l.bandwidth(), ForwardRows{l, begin, end, r});
}

BlockBandedCholesky BlockBandedCholesky::from_factor(BlockBandedMatrix l) {
  BlockBandedCholesky c;
  c.l_ = std::move(l);
  return c;
}

void BlockBandedCholesky::solve_in_place(double* r) const {
  forward_rows(l_, 0, l_.blocks(), r);
  back_substitute_in_place(r);
}

void BlockBandedCholesky::back_substitute_in_place(double* z) const {
  dispatch(l_.block_size(), l_.bandwidth(), Backward<false>{l_, z});
}

void BlockBandedCholesky::color_in_place(double* z) const {
  dispatch(l_.block_size(), l_.bandwidth(), Backward<true>{l_, z});
}

RowMatrixXd BlockBandedCholesky::inverse_diagonal_blocks() const {
  return dispatch(l_.block_size(), l_.bandwidth(), InverseDiagonal{l_});
}

}  // namespace rpdhmm
