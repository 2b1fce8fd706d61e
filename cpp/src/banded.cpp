#include "rpdhmm/banded.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <new>
#include <vector>

#ifdef __linux__
#include <sys/mman.h>
#endif

#include "banded_kernels.hpp"
#include "rpdhmm/check.hpp"

namespace rpdhmm {
namespace {

using namespace kernels;  // NOLINT(build/namespaces): the kernels of this file

// Storage of `count` doubles; large blocks are 2 MiB aligned and, on Linux,
// backed by transparent huge pages (a million-frame band then takes a few
// hundred page faults instead of tens of thousands). Every block is at least
// 64-byte aligned: Eigen's vectorised products over blocks of a run-time size
// split their sums where the data reaches a packet boundary, so a base address
// that varied with the heap's state would make the last bits vary from call to
// call; with a fixed alignment they are a function of the input alone.
double* allocate(Index count) {
  const size_t bytes = sizeof(double) * static_cast<size_t>(std::max<Index>(count, 1));
  constexpr size_t kHuge = size_t(2) << 20, kAlign = 64;
  void* p = nullptr;
  if (bytes >= 4 * kHuge) {
    p = std::aligned_alloc(kHuge, (bytes + kHuge - 1) / kHuge * kHuge);
#ifdef MADV_HUGEPAGE
    if (p) madvise(p, bytes, MADV_HUGEPAGE);
#endif
  } else {
    p = std::aligned_alloc(kAlign, (bytes + kAlign - 1) / kAlign * kAlign);
  }
  if (!p) throw std::bad_alloc();
  return static_cast<double*>(p);
}

template <int M, int B>
RowMatrixXd inverse_diagonal_impl(const BlockBandedMatrix& l) {
  const Index n = l.blocks(), m = block_size<M>(l), b = bandwidth<B>(l);
  const Layout s = layout<M, B>(l);
  const double* base = l.data();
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
        x = CBlockMap<M>(base + i * s.row, m, m);
      else
        x.setZero();
      for (Index e = 1; e <= kmax; ++e) {
        CBlockMap<M> lki(base + (i + e) * s.row + e * s.sq, m, m);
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

double* kernels::allocate_storage(Index count) { return allocate(count); }
void kernels::free_storage(double* p) noexcept { std::free(p); }

namespace {

// Checked number of doubles of an n x n band of m x m blocks and bandwidth b.
Index band_size(Index n, Index m, Index b) {
  const char* fn = "BlockBandedMatrix";
  RPDHMM_CHECK_ARG(n >= 0, fn, "blocks", "a number of block rows >= 0", n);
  RPDHMM_CHECK_ARG(m >= 1, fn, "block_size", "a block size >= 1", m);
  RPDHMM_CHECK_ARG(b >= 0 && b < std::numeric_limits<Index>::max(), fn, "bandwidth",
                   "a block bandwidth >= 0", b);
  const Index size = detail::checked_product(fn, "blocks", {n, b + 1, m, m});
  // In bytes as well: the storage is allocated and cleared by byte count.
  constexpr Index kMaxDoubles = std::numeric_limits<Index>::max() / Index(sizeof(double));
  RPDHMM_CHECK_ARG(size <= kMaxDoubles, fn, "blocks",
                   "a band of at most " << kMaxDoubles << " doubles", size << " doubles");
  return size;
}

}  // namespace

BlockBandedMatrix::BlockBandedMatrix(Index blocks, Index block_size, Index bandwidth, bool zero)
    : n_(blocks), m_(block_size), b_(bandwidth) {
  const Index size = band_size(n_, m_, b_);
  data_.reset(allocate(size));
  if (zero) std::memset(data_.get(), 0, sizeof(double) * static_cast<size_t>(size));
}

BlockBandedMatrix::BlockBandedMatrix(const BlockBandedMatrix& other)
    : n_(other.n_), m_(other.m_), b_(other.b_) {
  if (!other.data_) return;  // an empty matrix
  const size_t size = static_cast<size_t>(n_ * (b_ + 1) * m_ * m_);
  data_.reset(allocate(static_cast<Index>(size)));
  std::memcpy(data_.get(), other.data_.get(), sizeof(double) * size);
}

BlockBandedMatrix::BlockBandedMatrix(BlockBandedMatrix&& other) noexcept
    : n_(other.n_), m_(other.m_), b_(other.b_), data_(std::move(other.data_)) {
  other.n_ = other.m_ = other.b_ = 0;
}

BlockBandedMatrix& BlockBandedMatrix::operator=(BlockBandedMatrix&& other) noexcept {
  if (this != &other) {
    n_ = other.n_;
    m_ = other.m_;
    b_ = other.b_;
    data_ = std::move(other.data_);
    other.n_ = other.m_ = other.b_ = 0;
  }
  return *this;
}

double* BlockBandedMatrix::block(Index i, Index d) {
  return const_cast<double*>(static_cast<const BlockBandedMatrix&>(*this).block(i, d));
}

const double* BlockBandedMatrix::block(Index i, Index d) const {
  RPDHMM_CHECK_ARG(i >= 0 && i < n_, "BlockBandedMatrix.block", "i",
                   "a block row in [0, " << n_ << ")", i);
  RPDHMM_CHECK_ARG(d >= 0 && d <= b_, "BlockBandedMatrix.block", "d",
                   "a sub-diagonal in [0, " << b_ << "] (the bandwidth)", d);
  return data_.get() + (i * (b_ + 1) + d) * m_ * m_;
}

BlockBandedMatrix& BlockBandedMatrix::operator=(const BlockBandedMatrix& other) {
  if (this != &other) *this = BlockBandedMatrix(other);
  return *this;
}

RowMatrixXd BlockBandedMatrix::to_dense() const {
  detail::checked_product("BlockBandedMatrix.to_dense", "this", {n_, m_, n_, m_});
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
  const char* fn = "BlockBandedMatrix.from_dense";
  RPDHMM_CHECK_ARG(block_size >= 1, fn, "block_size", "a block size >= 1", block_size);
  RPDHMM_CHECK_ARG(bandwidth >= 0, fn, "bandwidth", "a block bandwidth >= 0", bandwidth);
  RPDHMM_CHECK_ARG(a.rows() == a.cols() && a.rows() % block_size == 0, fn, "a",
                   "a square matrix whose size is a multiple of block_size = " << block_size,
                   "shape " << detail::shape_str(a.rows(), a.cols()));
  const Index n = a.rows() / block_size;
  BlockBandedMatrix out(n, block_size, bandwidth);
  for (Index i = 0; i < n; ++i)
    for (Index d = 0; d <= std::min(bandwidth, i); ++d)
      out.block_view(i, d) = a.block(i * block_size, (i - d) * block_size, block_size, block_size);
  return out;
}

RowMatrixXd BlockBandedCholesky::lower_dense() const {
  const Index n = l_.blocks(), m = l_.block_size(), b = l_.bandwidth();
  check_factored("BlockBandedCholesky.lower_dense");
  detail::checked_product("BlockBandedCholesky.lower_dense", "this", {n, m, n, m});
  RowMatrixXd out = RowMatrixXd::Identity(n * m, n * m);
  for (Index i = 0; i < n; ++i)
    for (Index d = 1; d <= std::min(b, i); ++d)
      out.block(i * m, (i - d) * m, m, m) = l_.block_view(i, d);
  return out;
}

RowMatrixXd BlockBandedCholesky::diagonal_blocks() const {
  const Index n = l_.blocks(), m = l_.block_size();
  check_factored("BlockBandedCholesky.diagonal_blocks");
  RowMatrixXd out(n * m, m);
  for (Index i = 0; i < n; ++i) out.middleRows(i * m, m) = l_.block_view(i, 0).inverse();
  return out;
}

namespace {

void check_tolerance(double tolerance, const char* function) {
  RPDHMM_CHECK_ARG(std::isfinite(tolerance) && tolerance >= 0.0, function, "tolerance",
                   "a finite relative pivot tolerance >= 0", tolerance);
}

void check_rows(const BlockBandedMatrix& a, Index begin, Index end, const char* function) {
  RPDHMM_CHECK_ARG(begin >= 0 && begin <= end && end <= a.blocks(), function, "begin",
                   "a row range 0 <= begin <= end <= " << a.blocks() << " (the block rows)",
                   "[" << begin << ", " << end << ")");
}

}  // namespace

void BlockBandedCholesky::check_factored(const char* function) const {
  RPDHMM_CHECK_ARG(info_ < 0, function, "this",
                   "a successful factorisation (info() = -1)",
                   "a factorisation that stopped at block row " << info_);
}

void BlockBandedCholesky::check_buffer(const double* r, const char* function) const {
  check_factored(function);
  RPDHMM_CHECK_ARG(r != nullptr || l_.blocks() == 0, function, "r",
                   "a buffer of " << l_.blocks() << " x " << l_.block_size() << " doubles",
                   "a null pointer");
}

BlockBandedCholesky::BlockBandedCholesky(BlockBandedMatrix a, double tolerance) : l_(std::move(a)) {
  check_tolerance(tolerance, "BlockBandedCholesky");
  info_ = factor_rows(l_, 0, l_.blocks(), tolerance);
}

Index BlockBandedCholesky::factor_rows(BlockBandedMatrix& a, Index begin, Index end,
                                       double tolerance) {
  check_tolerance(tolerance, "BlockBandedCholesky.factor_rows");
  check_rows(a, begin, end, "BlockBandedCholesky.factor_rows");
  if (begin == end) return -1;
  return dispatch(a.block_size(), a.bandwidth(), FactorRows{a, begin, end, tolerance});
}

void BlockBandedCholesky::forward_rows(const BlockBandedMatrix& l, Index begin, Index end,
                                       double* r) {
  check_rows(l, begin, end, "BlockBandedCholesky.forward_rows");
  if (begin == end) return;
  RPDHMM_CHECK_ARG(r != nullptr, "BlockBandedCholesky.forward_rows", "r",
                   "a buffer of " << l.blocks() << " x " << l.block_size() << " doubles",
                   "a null pointer");
  dispatch(l.block_size(), l.bandwidth(), ForwardRows{l, begin, end, r});
}

BlockBandedCholesky BlockBandedCholesky::from_factor(BlockBandedMatrix l) {
  BlockBandedCholesky c;
  c.l_ = std::move(l);
  return c;
}

void BlockBandedCholesky::solve_in_place(double* r) const {
  check_buffer(r, "BlockBandedCholesky.solve_in_place");
  if (l_.blocks() == 0) return;
  dispatch(l_.block_size(), l_.bandwidth(), ForwardRows{l_, 0, l_.blocks(), r});
  dispatch(l_.block_size(), l_.bandwidth(), Backward<false>{l_, r});
}

void BlockBandedCholesky::back_substitute_in_place(double* z) const {
  check_buffer(z, "BlockBandedCholesky.back_substitute_in_place");
  if (l_.blocks() == 0) return;
  dispatch(l_.block_size(), l_.bandwidth(), Backward<false>{l_, z});
}

void BlockBandedCholesky::color_in_place(double* z) const {
  check_buffer(z, "BlockBandedCholesky.color_in_place");
  if (l_.blocks() == 0) return;
  dispatch(l_.block_size(), l_.bandwidth(), Backward<true>{l_, z});
}

RowMatrixXd BlockBandedCholesky::inverse_diagonal_blocks() const {
  check_factored("BlockBandedCholesky.inverse_diagonal_blocks");
  if (l_.blocks() == 0) return RowMatrixXd(0, l_.block_size());
  return dispatch(l_.block_size(), l_.bandwidth(), InverseDiagonal{l_});
}

}  // namespace rpdhmm
