// Private to the library: the per-row kernels of the block-banded LDL^T
// factorisation (banded.hpp), shared by banded.cpp and by the generator, which
// assembles a block row, factors it and forward-solves it while the row is in
// cache.
//
// M is the block size (1, 2, 3 or Eigen::Dynamic), B the block bandwidth (2,
// the paper's windows, or Eigen::Dynamic); compile-time sizes let the compiler
// unroll the small products. Storage form: see BlockBandedCholesky.
//
// The factorisation is square-root free: row t depends on row t - 1 through
// one m x m inverse (one division for m <= 3), which keeps the serial
// dependency chain from row to row short.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <type_traits>

#include "rpdhmm/banded.hpp"

// The row kernels are small and called once per block row: always inline.
#if defined(__GNUC__) || defined(__clang__)
#define RPDHMM_KERNEL inline __attribute__((always_inline))
#else
#define RPDHMM_KERNEL inline
#endif

namespace rpdhmm {
namespace kernels {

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
template <int M>
using CVecMap = Eigen::Map<const Vec<M>>;

/// Storage for `count` doubles as BlockBandedMatrix allocates it (64-byte
/// aligned; 2 MiB aligned and on transparent huge pages when large), released
/// by free_storage.
double* allocate_storage(Index count);
void free_storage(double* p) noexcept;

/// A band in BlockBandedMatrix's storage form over storage the caller owns
/// (a work buffer reused from call to call); the kernels below take it or a
/// BlockBandedMatrix.
struct RawBand {
  double* p;
  Index n, m, b;
  double* data() const { return p; }
  Index blocks() const { return n; }
  Index block_size() const { return m; }
  Index bandwidth() const { return b; }
};

template <int M, typename Band>
Index block_size(const Band& a) {
  return M == Eigen::Dynamic ? a.block_size() : M;
}
template <int B, typename Band>
Index bandwidth(const Band& a) {
  return B == Eigen::Dynamic ? a.bandwidth() : B;
}

/// Block addresses from the start of the storage, strides known at compile
/// time when M and B are: block (i, i - d) is at base + i * row + d * sq.
struct Layout {
  Index row, sq;
};
template <int M, int B, typename Band>
Layout layout(const Band& a) {
  const Index m = block_size<M>(a), b = bandwidth<B>(a);
  return {(b + 1) * m * m, m * m};
}

/// Inverse of the symmetric block D (lower triangle read) into `inv`, after
/// checking the pivots p_j of its scalar LDL^T: false unless every
/// p_j > tol * ref(j, j) (and > 0), i.e. D positive definite and not singular
/// to working precision relative to the original diagonal `ref`.
template <int M>
RPDHMM_KERNEL bool invert_pivoted(const Block<M>& d, const Block<M>& ref, double tol,
                                  Block<M>& inv) {
  if constexpr (M == 1) {
    const double p0 = d(0, 0);
    if (!(p0 > 0.0) || !(p0 > tol * ref(0, 0))) return false;
    inv(0, 0) = 1.0 / p0;
    return true;
  } else if constexpr (M == 2) {
    const double d00 = d(0, 0), d10 = d(1, 0), d11 = d(1, 1);
    const double det = d00 * d11 - d10 * d10;  // p0 * p1
    if (!(d00 > 0.0) || !(d00 > tol * ref(0, 0)) || !(det > 0.0) || !(det > tol * ref(1, 1) * d00))
      return false;
    const double r = 1.0 / det;
    inv(0, 0) = d11 * r;
    inv(1, 1) = d00 * r;
    inv(0, 1) = inv(1, 0) = -d10 * r;
    return true;
  } else if constexpr (M == 3) {
    const double a = d(0, 0), b = d(1, 0), c = d(2, 0), e = d(1, 1), f = d(2, 1), g = d(2, 2);
    const double m2 = a * e - b * b;  // p0 * p1
    const double c00 = e * g - f * f, c01 = c * f - b * g, c02 = b * f - c * e;
    const double det = a * c00 + b * c01 + c * c02;  // p0 * p1 * p2
    if (!(a > 0.0) || !(a > tol * ref(0, 0)) || !(m2 > 0.0) || !(m2 > tol * ref(1, 1) * a) ||
        !(det > 0.0) || !(det > tol * ref(2, 2) * m2))
      return false;
    const double r = 1.0 / det;
    inv(0, 0) = c00 * r;
    inv(0, 1) = inv(1, 0) = c01 * r;
    inv(0, 2) = inv(2, 0) = c02 * r;
    inv(1, 1) = (a * g - c * c) * r;
    inv(1, 2) = inv(2, 1) = (b * c - a * f) * r;
    inv(2, 2) = m2 * r;
    return true;
  } else {
    const Index m = d.rows();
    Block<M> l = Block<M>::Zero(m, m);
    Vec<M> p(m);
    for (Index j = 0; j < m; ++j) {
      double pj = d(j, j);
      for (Index k = 0; k < j; ++k) pj -= l(j, k) * l(j, k) * p(k);
      if (!(pj > 0.0) || !(pj > tol * ref(j, j))) return false;
      p(j) = pj;
      l(j, j) = 1.0;
      for (Index i = j + 1; i < m; ++i) {
        double v = d(i, j);
        for (Index k = 0; k < j; ++k) v -= l(i, k) * l(j, k) * p(k);
        l(i, j) = v / pj;
      }
    }
    // inv = l^-T diag(p)^-1 l^-1
    Block<M> linv = l.template triangularView<Eigen::UnitLower>().solve(Block<M>::Identity(m, m));
    inv.noalias() = linv.transpose() * p.cwiseInverse().asDiagonal() * linv;
    return true;
  }
}

// Row kernels take the number of sub-diagonal blocks in use either as an Index
// (first and last rows) or as a std::integral_constant (steady state with a
// compile-time bandwidth), so that the common loops are fully unrolled.

template <int M, typename DMax>
RPDHMM_KERNEL bool factor_row_n(double* base, Layout s, Index m, Index t, DMax dmax, double tol) {
  // With U_t,t-d = L_t,t-d D_t-d (L unit block-lower, D block diagonal):
  //   U_t,t-d = A_t,t-d - sum_{e>d} U_t,t-e L_t-d,t-e^T     (farthest first)
  //   L_t,t-d = U_t,t-d D_t-d^-1
  //   D_t     = A_tt - sum_d U_t,t-d L_t,t-d^T
  // U is formed in the slots first; only L_t,t-1 waits for the previous row.
  double* row = base + t * s.row;
  for (Index d = dmax; d >= 1; --d) {
    BlockMap<M> x(row + d * s.sq, m, m);
    const double* row_d = row - d * s.row;
    for (Index e = d + 1; e <= Index(dmax); ++e)
      x.noalias() -= CBlockMap<M>(row + e * s.sq, m, m) *
                     CBlockMap<M>(row_d + (e - d) * s.sq, m, m).transpose();
  }
  BlockMap<M> diag(row, m, m);
  const Block<M> ref = diag;
  Block<M> dt = ref;
  for (Index d = 1; d <= Index(dmax); ++d) {
    BlockMap<M> x(row + d * s.sq, m, m);
    const Block<M> u = x;
    x.noalias() = u * CBlockMap<M>(row - d * s.row, m, m);  // D^-1 is symmetric
    dt.noalias() -= u * x.transpose();
  }
  Block<M> inv(m, m);
  if (!invert_pivoted<M>(dt, ref, tol, inv)) return false;
  diag = inv;
  return true;
}

// m = 2 and at most two sub-diagonal blocks (the paper's windows): the same
// recursion written out on scalars. The serial chain from row to row runs
// through D_t-1^-1 -> L_t,t-1 -> D_t -> D_t^-1; the terms that do not wait
// for row t - 1 (those of block t - 2) are formed first, so that only the
// last fused multiply-adds, the 2 x 2 determinant and one division are on it.
// Blocks are row-major (b00, b01, b10, b11); D^-1 is stored whole (symmetric).
// One sub-diagonal block U (u00 .. u11) of row t against the inverse pivot e
// of its row: L = U e stored in out, and D -= U Lᵀ on the lower triangle.
RPDHMM_KERNEL void eliminate_m2(double u00, double u01, double u10, double u11, const double* e,
                                double& d00, double& d10, double& d11, double* out) {
  const double l00 = u00 * e[0] + u01 * e[2], l01 = u00 * e[1] + u01 * e[3];
  const double l10 = u10 * e[0] + u11 * e[2], l11 = u10 * e[1] + u11 * e[3];
  d00 -= u00 * l00 + u01 * l01;
  d10 -= u10 * l00 + u11 * l01;
  d11 -= u10 * l10 + u11 * l11;
  out[0] = l00, out[1] = l01, out[2] = l10, out[3] = l11;
}

RPDHMM_KERNEL bool factor_row_m2(double* base, Layout s, Index t, Index dmax, double tol) {
  double* row = base + t * s.row;
  const double a00 = row[0], a10 = row[2], a11 = row[3];
  double d00 = a00, d10 = a10, d11 = a11;
  double* x1 = row + s.sq;
  double u00 = 0.0, u01 = 0.0, u10 = 0.0, u11 = 0.0;  // U_t,t-1
  if (dmax >= 1) u00 = x1[0], u01 = x1[1], u10 = x1[2], u11 = x1[3];
  if (dmax >= 2) {
    double* x2 = row + 2 * s.sq;
    const double v00 = x2[0], v01 = x2[1], v10 = x2[2], v11 = x2[3];  // U_t,t-2 = A_t,t-2
    const double* lp = row - s.row + s.sq;                           // L_t-1,t-2
    u00 -= v00 * lp[0] + v01 * lp[1];
    u01 -= v00 * lp[2] + v01 * lp[3];
    u10 -= v10 * lp[0] + v11 * lp[1];
    u11 -= v10 * lp[2] + v11 * lp[3];
    eliminate_m2(v00, v01, v10, v11, row - 2 * s.row, d00, d10, d11, x2);  // D_t-2^-1
  }
  if (dmax >= 1) eliminate_m2(u00, u01, u10, u11, row - s.row, d00, d10, d11, x1);  // D_t-1^-1
  const double det = d00 * d11 - d10 * d10;  // p0 * p1
  if (!(d00 > 0.0) || !(d00 > tol * a00) || !(det > 0.0) || !(det > tol * a11 * d00))
    return false;
  const double r = 1.0 / det;
  row[0] = d11 * r;
  row[3] = d00 * r;
  row[1] = row[2] = -d10 * r;
  return true;
}

RPDHMM_KERNEL void forward_row_m2(const double* base, Layout s, Index t, Index dmax, double* r) {
  const double* row = base + t * s.row;
  double z0 = r[2 * t], z1 = r[2 * t + 1];
  if (dmax >= 2) {
    const double* l = row + 2 * s.sq;
    const double* y = r + 2 * (t - 2);
    z0 -= l[0] * y[0] + l[1] * y[1];
    z1 -= l[2] * y[0] + l[3] * y[1];
  }
  if (dmax >= 1) {
    const double* l = row + s.sq;
    const double* y = r + 2 * (t - 1);
    z0 -= l[0] * y[0] + l[1] * y[1];
    z1 -= l[2] * y[0] + l[3] * y[1];
  }
  r[2 * t] = z0;
  r[2 * t + 1] = z1;
}

// Row t of x = L^-T D^-1 z: x_t = D_t^-1 z_t - L_t+1,t^T x_t+1 - L_t+2,t^T x_t+2,
// `dmax` the rows below t in use.
RPDHMM_KERNEL void backward_row_m2(const double* base, Layout s, Index t, Index dmax, double* y) {
  const double* e = base + t * s.row;
  const double z0 = y[2 * t], z1 = y[2 * t + 1];
  double x0 = e[0] * z0 + e[1] * z1, x1 = e[2] * z0 + e[3] * z1;
  if (dmax >= 2) {
    const double* l = base + (t + 2) * s.row + 2 * s.sq;
    const double* v = y + 2 * (t + 2);
    x0 -= l[0] * v[0] + l[2] * v[1];
    x1 -= l[1] * v[0] + l[3] * v[1];
  }
  if (dmax >= 1) {
    const double* l = base + (t + 1) * s.row + s.sq;
    const double* v = y + 2 * (t + 1);
    x0 -= l[0] * v[0] + l[2] * v[1];
    x1 -= l[1] * v[0] + l[3] * v[1];
  }
  y[2 * t] = x0;
  y[2 * t + 1] = x1;
}

/// Factor block row t in place (rows < t hold the factor, row t holds A).
/// False when a pivot of D_t fails p_j > tol * A_jj (A not positive definite
/// or singular to working precision).
template <int M, int B, typename Band>
RPDHMM_KERNEL bool factor_row(Band& a, Index t, double tol) {
  const Index m = block_size<M>(a);
  const Layout s = layout<M, B>(a);
  double* base = a.data();
  if constexpr (M == 2) {
    if (bandwidth<B>(a) <= 2) return factor_row_m2(base, s, t, std::min(bandwidth<B>(a), t), tol);
  }
  if constexpr (B != Eigen::Dynamic) {
    if (t >= B) return factor_row_n<M>(base, s, m, t, std::integral_constant<Index, B>{}, tol);
  }
  return factor_row_n<M>(base, s, m, t, std::min(bandwidth<B>(a), t), tol);
}

template <int M, typename DMax>
RPDHMM_KERNEL void forward_row_n(const double* base, Layout s, Index m, Index t, DMax dmax,
                                 double* r) {
  VecMap<M> rt(r + t * m, m);
  const double* row = base + t * s.row;
  for (Index d = 1; d <= Index(dmax); ++d)
    rt.noalias() -= CBlockMap<M>(row + d * s.sq, m, m) * CVecMap<M>(r + (t - d) * m, m);
}

/// Forward substitution of block row t of L z = r (unit L; rows < t of r
/// solved already).
template <int M, int B, typename Band>
RPDHMM_KERNEL void forward_row(const Band& l, Index t, double* r) {
  const Index m = block_size<M>(l);
  const Layout s = layout<M, B>(l);
  const double* base = l.data();
  if constexpr (M == 2) {
    if (bandwidth<B>(l) <= 2) return forward_row_m2(base, s, t, std::min(bandwidth<B>(l), t), r);
  }
  if constexpr (B != Eigen::Dynamic) {
    if (t >= B) return forward_row_n<M>(base, s, m, t, std::integral_constant<Index, B>{}, r);
  }
  forward_row_n<M>(base, s, m, t, std::min(bandwidth<B>(l), t), r);
}

// Row t of x = L^-T w with w_t = S_t z_t: S_t = D_t^-1 for a solve, the
// Cholesky factor of D_t^-1 for sampling (Sample = true).
template <int M, bool Sample, typename DMax>
RPDHMM_KERNEL void backward_row_n(const double* base, Layout s, Index m, Index t, DMax dmax,
                                  double* y) {
  VecMap<M> yt(y + t * m, m);
  CBlockMap<M> dinv(base + t * s.row, m, m);
  Vec<M> x(m);
  if constexpr (Sample) {
    const Block<M> dinv_copy = dinv;
    x.noalias() = Eigen::LLT<Block<M>>(dinv_copy).matrixL() * yt;
  } else {
    x.noalias() = dinv * yt;
  }
  for (Index d = 1; d <= Index(dmax); ++d)
    x.noalias() -= CBlockMap<M>(base + (t + d) * s.row + d * s.sq, m, m).transpose() *
                   CVecMap<M>(y + (t + d) * m, m);
  yt = x;
}

/// Back substitution over all rows, in place: x = L^-T D^-1 z (Sample =
/// false, the second half of a solve) or x = L^-T C z with C C^T = D^-1
/// (Sample = true: z ~ N(0, I) gives x ~ N(0, A^-1)).
template <int M, int B, bool Sample, typename Band>
RPDHMM_KERNEL void backward(const Band& l, double* y) {
  const Index n = l.blocks(), m = block_size<M>(l), b = bandwidth<B>(l);
  const Layout s = layout<M, B>(l);
  const double* base = l.data();
  if constexpr (M == 2 && !Sample) {
    if (b <= 2) {
      Index t = n - 1;
      for (; t >= 0 && t > n - 1 - b; --t) backward_row_m2(base, s, t, n - 1 - t, y);
      for (; t >= 0; --t) backward_row_m2(base, s, t, b, y);
      return;
    }
  }
  Index t = n - 1;
  for (; t >= 0 && t > n - 1 - b; --t) backward_row_n<M, Sample>(base, s, m, t, n - 1 - t, y);
  if constexpr (B != Eigen::Dynamic) {
    for (; t >= 0; --t)
      backward_row_n<M, Sample>(base, s, m, t, std::integral_constant<Index, B>{}, y);
  }
  for (; t >= 0; --t) backward_row_n<M, Sample>(base, s, m, t, b, y);
}

/// Call f.template run<M, B>() for the block size m and bandwidth b, with
/// compile-time sizes for m <= 3 and m = 6 (a pose) at b = 2.
template <typename F>
auto dispatch(Index m, Index b, F&& f) {
  if (b == 2) {
    switch (m) {
      case 1:
        return f.template run<1, 2>();
      case 2:
        return f.template run<2, 2>();
      case 3:
        return f.template run<3, 2>();
      case 6:  // a 3-D pose: [x, v]
        return f.template run<6, 2>();
      default:
        return f.template run<Eigen::Dynamic, 2>();
    }
  }
  switch (m) {
    case 1:
      return f.template run<1, Eigen::Dynamic>();
    case 2:
      return f.template run<2, Eigen::Dynamic>();
    case 3:
      return f.template run<3, Eigen::Dynamic>();
    default:
      return f.template run<Eigen::Dynamic, Eigen::Dynamic>();
  }
}

}  // namespace kernels
}  // namespace rpdhmm
