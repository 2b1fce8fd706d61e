#include "rpdhmm/generator.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <utility>
#include <vector>

#ifdef __linux__
#include <sys/mman.h>
#endif

#include <Eigen/Cholesky>
#include <Eigen/QR>

#if defined(__AVX__) || defined(__AVX512F__)
#include <immintrin.h>
#endif

#include "banded_kernels.hpp"
#include "rpdhmm/check.hpp"

namespace rpdhmm {
namespace detail {
namespace {

// Blocks checked at once by cholesky_succeeds_lanes.
constexpr Index kLanes = 8;

// Unrolling of the small loops over packets of kLanes (complete where the
// block size is known at compile time): with AVX-512 a packet is one
// register (of 32); with narrower vectors it is several, and the unrolled
// code spills and runs slower than the loop.
#if defined(__AVX512F__)
#define RPDHMM_UNROLL_LANES _Pragma("GCC unroll 18")
#else
#define RPDHMM_UNROLL_LANES
#endif

// One entry of kLanes matrices (a packet: the loops over the lanes vectorise).
using Lanes = Eigen::Array<double, kLanes, 1>;
using LanesMap = Eigen::Map<Lanes>;

// Whether every lane is > 0 (false for NaN).
bool all_positive(const Lanes& x) {
#if defined(__AVX512F__)
  return _mm512_cmp_pd_mask(_mm512_loadu_pd(x.data()), _mm512_setzero_pd(), _CMP_GT_OQ) == 0xFF;
#else
  bool all = true;
  for (Index w = 0; w < kLanes; ++w) all &= x[w] > 0.0;
  return all;
#endif
}

// Whether a[w] <= b[w] in every lane (false for NaN).
bool all_less_equal(const Lanes& a, const Lanes& b) {
#if defined(__AVX512F__)
  return _mm512_cmp_pd_mask(_mm512_loadu_pd(a.data()), _mm512_loadu_pd(b.data()), _CMP_LE_OQ) ==
         0xFF;
#else
  return (a <= b).all();
#endif
}

// Whether every lane is in [lo, hi] (false for NaN).
bool all_within(const Lanes& x, double lo, double hi) {
#if defined(__AVX512F__)
  const __m512d v = _mm512_loadu_pd(x.data());
  return (_mm512_cmp_pd_mask(v, _mm512_set1_pd(lo), _CMP_GE_OQ) &
          _mm512_cmp_pd_mask(v, _mm512_set1_pd(hi), _CMP_LE_OQ)) == 0xFF;
#else
  return (x >= lo).all() && (x <= hi).all();
#endif
}

// The correctly rounded square roots of a packet (std::sqrt lane by lane, in
// vector instructions where there are some).
Lanes sqrt_lanes(const Lanes& x) {
  Lanes r;
#if defined(__AVX512F__)
  _mm512_storeu_pd(r.data(), _mm512_sqrt_pd(_mm512_loadu_pd(x.data())));
#elif defined(__AVX__)
  for (Index w = 0; w < kLanes; w += 4)
    _mm256_storeu_pd(r.data() + w, _mm256_sqrt_pd(_mm256_loadu_pd(x.data() + w)));
#else
  for (Index w = 0; w < kLanes; ++w) r[w] = std::sqrt(x[w]);
#endif
  return r;
}

// In-place Cholesky of kLanes symmetric n x n matrices at once (lower
// triangle), entry (i, j) of matrix w at a[(i n + j) kLanes + w]: the same
// operations on every lane, true when every lane's pivots are positive. N is
// n when known at compile time (the loops unroll), else 0. It is the one
// decision on a block's definiteness: check_block runs it on the block in
// every lane, so that a block is accepted or refused whatever its
// neighbours (a scalar loop would contract its products into FMAs
// differently, and disagree on blocks at the edge of definiteness).
template <int N>
bool cholesky_succeeds_lanes(double* a, Index n_dynamic) {
  const Index n = N > 0 ? Index(N) : n_dynamic;
  auto at = [&](Index i, Index j) { return LanesMap(a + (i * n + j) * kLanes); };
  for (Index j = 0; j < n; ++j) {
    LanesMap ajj = at(j, j);
    Lanes p = ajj;
    for (Index k = 0; k < j; ++k) {
      const Lanes ajk = at(j, k);
      p -= ajk * ajk;
    }
    // a lane with a pivot <= 0 fails the group (cholesky_succeeds fails there)
    if (!all_positive(p)) return false;
    const Lanes ljj = sqrt_lanes(p);
    ajj = ljj;
    for (Index i = j + 1; i < n; ++i) {
      LanesMap aij = at(i, j);
      Lanes v = aij;
      for (Index k = 0; k < j; ++k) v -= at(i, k) * at(j, k);
      aij = v / ljj;
    }
  }
  return true;
}

// A sufficient condition, cheaper than cholesky_succeeds_lanes, for
// the Cholesky to succeed on every lane (false: not known; the caller
// then runs the Cholesky itself). Same layout, `a` is left as it is, `work`
// holds n^2 kLanes doubles.
//
// A square-root-free LDL^T with one reciprocal per pivot, L D L^T = A + dA,
// and a bound on the scaled determinant. With H = S A S, S = diag(A)^-1/2,
// the computed factors are exact for H + E with every |E_ij| <= eps =
// g / (1 - g), g = (n + 3) u (u = 2^-53: the usual inner-product bound, the
// two roundings of l_ij = u_ij (1/p_j) included), so ||E||_2 <= n eps. H + E
// = M diag(p_j / a_jj) M^T (M unit lower) is positive definite when every
// p_j > 0; its eigenvalues have the product delta = prod_j p_j / a_jj and a
// sum of at most n (1 + eps), so the smallest is at least delta over the
// largest possible product of the other n - 1, (n (1 + eps) / (n - 1))^(n-1)
// < 2.75 (e = 2.718... bounds (n / (n - 1))^(n-1)). Hence lambda_min(H) >=
// delta / 2.75 - n eps. Cholesky in floating point succeeds on A when
// lambda_min(H) > n (n + 1) u / (1 - n (n + 1) u) (Demmel; Higham, Accuracy
// and Stability of Numerical Algorithms, Theorem 10.7, barring underflow: the
// diagonal is kept within [1e-100, 1e100]). The condition delta > 1e-12 n
// (n + 3) is over a thousand times what that needs: a well-conditioned block
// passes it, an ill-conditioned one takes the exact route.
template <int N>
bool cholesky_certain_lanes(const double* a, Index n_dynamic, double* work) {
  const Index n = N > 0 ? Index(N) : n_dynamic;
  const double tau = 1e-12 * double(n) * double(n + 3);
  // U = L D at (i, j), L at (j, i) of `work`, i > j
  auto in = [&](Index i, Index j) { return Eigen::Map<const Lanes>(a + (i * n + j) * kLanes); };
  auto at = [&](Index i, Index j) { return LanesMap(work + (i * n + j) * kLanes); };
  // delta = prod_j p_j / a_jj, three factors to a division (a product of
  // three diagonal entries stays within [1e-300, 1e300]; the few roundings
  // more are nothing against the margin above)
  Lanes delta = Lanes::Ones(), num = Lanes::Ones(), den = Lanes::Ones();
  // no early exit (a failed lane makes the rest garbage, which is then not
  // looked at): with AVX-512 and a compile-time n one basic block, which the
  // compiler and the core can overlap with the work around it
  bool ok = true;
RPDHMM_UNROLL_LANES
  for (Index j = 0; j < n; ++j) {
    const Lanes ajj = in(j, j);
    ok &= all_within(ajj, 1e-100, 1e100);
    Lanes p = ajj;
RPDHMM_UNROLL_LANES
    for (Index k = 0; k < j; ++k) p -= at(j, k) * at(k, j);
    ok &= all_positive(p);
    const Lanes r = 1.0 / p;
    num *= p;
    den *= ajj;
    if (j % 3 == 2 || j == n - 1) {
      delta *= num / den;
      num = Lanes::Ones();
      den = Lanes::Ones();
    }
RPDHMM_UNROLL_LANES
    for (Index i = j + 1; i < n; ++i) {
      Lanes v = in(i, j);
RPDHMM_UNROLL_LANES
      for (Index k = 0; k < j; ++k) v -= at(i, k) * at(k, j);
      at(i, j) = v;
      at(j, i) = v * r;
    }
  }
  return ok && all_positive(delta - tau);
}

#if defined(__AVX512F__) && defined(__AVX512VL__)
// The n contiguous doubles src[w], w < kLanes = 8, interleaved: src[w][e] to
// a[e kLanes + w]. One 8 x 8 transpose per 8 entries: the loads pair the
// halves of rows w and w + 4 (an insert, which can run beside the shuffles),
// then two rounds of 8 shuffles.
void interleave_rows(const double* const* src, Index n, double* a) {
  const __m512i lo = _mm512_set_epi64(13, 12, 5, 4, 9, 8, 1, 0);
  const __m512i hi = _mm512_set_epi64(15, 14, 7, 6, 11, 10, 3, 2);
  for (Index e0 = 0; e0 < n; e0 += 8) {
    const Index cnt = std::min<Index>(8, n - e0);
    const __mmask8 m0 = static_cast<__mmask8>((1u << std::min<Index>(cnt, 4)) - 1u);
    const __mmask8 m1 = static_cast<__mmask8>((1u << std::max<Index>(cnt - 4, 0)) - 1u);
    __m512d A[4], B[4];  // A[w]: entries 0-3 of rows w, w + 4; B[w]: entries 4-7
    for (int w = 0; w < 4; ++w) {
      const double* r0 = src[w] + e0;
      const double* r1 = src[w + 4] + e0;
      if (cnt == 8) {
        A[w] = _mm512_insertf64x4(_mm512_castpd256_pd512(_mm256_loadu_pd(r0)),
                                  _mm256_loadu_pd(r1), 1);
        B[w] = _mm512_insertf64x4(_mm512_castpd256_pd512(_mm256_loadu_pd(r0 + 4)),
                                  _mm256_loadu_pd(r1 + 4), 1);
      } else {
        A[w] = _mm512_insertf64x4(_mm512_castpd256_pd512(_mm256_maskz_loadu_pd(m0, r0)),
                                  _mm256_maskz_loadu_pd(m0, r1), 1);
        B[w] = _mm512_insertf64x4(_mm512_castpd256_pd512(_mm256_maskz_loadu_pd(m1, r0 + 4)),
                                  _mm256_maskz_loadu_pd(m1, r1 + 4), 1);
      }
    }
    // entry k of rows (0, 1, 4, 5) and (2, 3, 6, 7), k = 0, 1 (A) and 4, 5 (B)
    // in L, 2, 3 and 6, 7 in H
    const __m512d L01 = _mm512_unpacklo_pd(A[0], A[1]), H01 = _mm512_unpackhi_pd(A[0], A[1]);
    const __m512d L23 = _mm512_unpacklo_pd(A[2], A[3]), H23 = _mm512_unpackhi_pd(A[2], A[3]);
    const __m512d M01 = _mm512_unpacklo_pd(B[0], B[1]), N01 = _mm512_unpackhi_pd(B[0], B[1]);
    const __m512d M23 = _mm512_unpacklo_pd(B[2], B[3]), N23 = _mm512_unpackhi_pd(B[2], B[3]);
    __m512d col[8];
    col[0] = _mm512_permutex2var_pd(L01, lo, L23);
    col[2] = _mm512_permutex2var_pd(L01, hi, L23);
    col[1] = _mm512_permutex2var_pd(H01, lo, H23);
    col[3] = _mm512_permutex2var_pd(H01, hi, H23);
    col[4] = _mm512_permutex2var_pd(M01, lo, M23);
    col[6] = _mm512_permutex2var_pd(M01, hi, M23);
    col[5] = _mm512_permutex2var_pd(N01, lo, N23);
    col[7] = _mm512_permutex2var_pd(N01, hi, N23);
    double* out = a + e0 * 8;
    for (Index k = 0; k < cnt; ++k) _mm512_storeu_pd(out + k * 8, col[k]);
  }
}
#endif

// The rows x cols blocks src[w] (rows `stride` apart), w < kLanes,
// interleaved: entry (i, j) of block w to a[(i cols + j) kLanes + w]. With
// AVX-512, 8 x 8 transposes: of the whole block when its rows are contiguous
// (interleave_rows), else of row pieces (kLanes = 8 blocks, 8 columns at a
// time).
void interleave_blocks(const double* const* src, Index stride, Index rows, Index cols,
                       double* a) {
#if defined(__AVX512F__)
  static_assert(kLanes == 8, "one 8 x 8 transpose per row piece");
#if defined(__AVX512VL__)  // interleave_rows' masked 256-bit loads
  if (stride == cols || rows == 1) return interleave_rows(src, rows * cols, a);
#endif
  const __m512i lo = _mm512_set_epi64(13, 12, 5, 4, 9, 8, 1, 0);
  const __m512i hi = _mm512_set_epi64(15, 14, 7, 6, 11, 10, 3, 2);
  for (Index i = 0; i < rows; ++i)
    for (Index c0 = 0; c0 < cols; c0 += 8) {
      const Index cnt = std::min<Index>(8, cols - c0);
      const __mmask8 mask = static_cast<__mmask8>((1u << cnt) - 1u);
      __m512d r[8];
      for (int w = 0; w < 8; ++w) r[w] = _mm512_maskz_loadu_pd(mask, src[w] + i * stride + c0);
      // pairs of blocks, then quadruples, then halves: column k of the piece
      const __m512d t0 = _mm512_unpacklo_pd(r[0], r[1]), t1 = _mm512_unpackhi_pd(r[0], r[1]);
      const __m512d t2 = _mm512_unpacklo_pd(r[2], r[3]), t3 = _mm512_unpackhi_pd(r[2], r[3]);
      const __m512d t4 = _mm512_unpacklo_pd(r[4], r[5]), t5 = _mm512_unpackhi_pd(r[4], r[5]);
      const __m512d t6 = _mm512_unpacklo_pd(r[6], r[7]), t7 = _mm512_unpackhi_pd(r[6], r[7]);
      const __m512d u0 = _mm512_permutex2var_pd(t0, lo, t2);
      const __m512d u1 = _mm512_permutex2var_pd(t0, hi, t2);
      const __m512d u2 = _mm512_permutex2var_pd(t1, lo, t3);
      const __m512d u3 = _mm512_permutex2var_pd(t1, hi, t3);
      const __m512d u4 = _mm512_permutex2var_pd(t4, lo, t6);
      const __m512d u5 = _mm512_permutex2var_pd(t4, hi, t6);
      const __m512d u6 = _mm512_permutex2var_pd(t5, lo, t7);
      const __m512d u7 = _mm512_permutex2var_pd(t5, hi, t7);
      __m512d col[8];
      col[0] = _mm512_shuffle_f64x2(u0, u4, 0x44);
      col[4] = _mm512_shuffle_f64x2(u0, u4, 0xEE);
      col[2] = _mm512_shuffle_f64x2(u1, u5, 0x44);
      col[6] = _mm512_shuffle_f64x2(u1, u5, 0xEE);
      col[1] = _mm512_shuffle_f64x2(u2, u6, 0x44);
      col[5] = _mm512_shuffle_f64x2(u2, u6, 0xEE);
      col[3] = _mm512_shuffle_f64x2(u3, u7, 0x44);
      col[7] = _mm512_shuffle_f64x2(u3, u7, 0xEE);
      double* out = a + (i * cols + c0) * 8;
      for (Index k = 0; k < cnt; ++k) _mm512_storeu_pd(out + k * 8, col[k]);
    }
#else
  for (Index i = 0; i < rows; ++i)
    for (Index j = 0; j < cols; ++j)
      for (Index w = 0; w < kLanes; ++w) a[(i * cols + j) * kLanes + w] = src[w][i * stride + j];
#endif
}

// Block s of `g`, checked alone: throws the first failing check's error.
// KM as in cholesky_succeeds_lanes (the same instantiation as the group's).
template <int KM>
void check_block(const char* function, const GaussianView& g, Index s) {
  const char* a_prec = g.state_index ? "state_precisions" : "precisions";
  const Index Km = KM > 0 ? Index(KM) : g.features, stride = g.precisions_stride;
  std::vector<double> work(static_cast<size_t>(Km * Km * kLanes));
  const double* blk = g.precisions + s * Km * stride;  // row i at blk + i * stride
  const double* src[kLanes];
  for (Index w = 0; w < kLanes; ++w) src[w] = blk;
  interleave_blocks(src, stride, Km, Km, work.data());
  double scale = 0.0;
  for (Index i = 0; i < Km; ++i)
    for (Index j = 0; j < Km; ++j) {
      const double v = blk[i * stride + j];
      RPDHMM_CHECK_ARG(std::isfinite(v), function, a_prec, "finite values",
                       "a NaN or infinite value in block " << s << " at (" << i << ", " << j
                                                           << ")");
      scale = std::max(scale, std::abs(v));
    }
  for (Index i = 0; i < Km; ++i)
    for (Index j = 0; j < i; ++j) {
      const double vij = blk[i * stride + j], vji = blk[j * stride + i];
      RPDHMM_CHECK_ARG(std::abs(vij - vji) <= 1e-10 * scale, function, a_prec,
                       "symmetric blocks",
                       "block " << s << " with entries (" << i << ", " << j << ") = " << vij
                                << " and (" << j << ", " << i << ") = " << vji);
    }
  RPDHMM_CHECK_ARG(cholesky_succeeds_lanes<KM>(work.data(), Km), function, a_prec,
                   "positive definite blocks (precisions are inverse covariances)",
                   "block " << s << ", which is not positive definite");
}

// The blocks [s0, s0 + kLanes) of `g` (those past `end` repeat block s0)
// interleaved into `lanes` as interleave_blocks does; the blocks two groups
// ahead are fetched towards the cache (the checks are slower than the
// memory's stream, which alone would not run ahead of them).
template <int KM>
void interleave_group(const GaussianView& g, Index s0, Index end, double* lanes, bool fetch) {
  const Index Km = KM > 0 ? Index(KM) : g.features, stride = g.precisions_stride;
  const double* data = g.precisions;
  const Index nl = std::min<Index>(kLanes, end - s0);
  const double* src[kLanes];
  for (Index w = 0; w < kLanes; ++w) src[w] = data + (s0 + (w < nl ? w : 0)) * Km * stride;
  const Index ahead = s0 + 2 * kLanes;
  if (fetch && ahead < g.sources) {
    const char* p0 = reinterpret_cast<const char*>(data + ahead * Km * stride);
    const Index frames = std::min<Index>(g.sources, ahead + kLanes) - ahead;
    const Index bytes = ((frames * Km - 1) * stride + Km) * Index(sizeof(double));
    for (Index off = 0; off < bytes; off += 64) __builtin_prefetch(p0 + off);
  }
  interleave_blocks(src, stride, Km, Km, lanes);
}

// Whether the kLanes interleaved blocks in `lanes` all pass check_block's
// checks, each decided as check_block decides it alone. `lanes` is left as
// it is; `work` holds Km^2 kLanes doubles.
template <int KM>
bool blocks_pass_lanes(const double* lanes, Index Km, double* work) {
  // check_block's finite and scale (0 v is 0 for finite v, else NaN), and the
  // symmetry check as a largest asymmetry: the same outcome, lane by lane
  // (in two independent chains each: a sum of zeros and a largest value do
  // not depend on the order)
  Lanes bad0 = Lanes::Zero(), bad1 = Lanes::Zero(), scale0 = Lanes::Zero(),
        scale1 = Lanes::Zero(), asym0 = Lanes::Zero(), asym1 = Lanes::Zero();
  auto at = [&](Index e) { return Eigen::Map<const Lanes>(lanes + e * kLanes); };
  const Index entries = Km * Km;
  Index e = 0;
  for (; e + 1 < entries; e += 2) {
    const Lanes x0 = at(e), x1 = at(e + 1);
    bad0 += x0 * 0.0;
    bad1 += x1 * 0.0;
    scale0 = scale0.max(x0.abs());
    scale1 = scale1.max(x1.abs());
  }
  if (e < entries) {
    const Lanes x0 = at(e);
    bad0 += x0 * 0.0;
    scale0 = scale0.max(x0.abs());
  }
  for (Index i = 0; i < Km; ++i)
    for (Index j = 0; j < i; ++j) {
      const Lanes d = (at(i * Km + j) - at(j * Km + i)).abs();
      if (j % 2 == 0)
        asym0 = asym0.max(d);
      else
        asym1 = asym1.max(d);
    }
  bad0 += bad1;
  scale0 = scale0.max(scale1);
  asym0 = asym0.max(asym1);
  if (!(all_within(bad0, 0.0, 0.0) && all_less_equal(asym0, 1e-10 * scale0))) return false;
  if (cholesky_certain_lanes<KM>(lanes, Km, work)) return true;
  std::copy(lanes, lanes + entries * kLanes, work);
  return cholesky_succeeds_lanes<KM>(work, Km);
}

// The checks of check_block on kLanes blocks at once (per-frame input has a
// block per frame): blocks_pass_lanes on the group, which gives each block
// the decision check_block gives it alone; a group with a failing block is
// checked again block by block for the error. KM is the block size when
// known at compile time, else 0.
template <int KM>
void check_blocks_lanes(const char* function, const GaussianView& g, Index begin, Index end,
                        double* lanes) {
  const Index Km = KM > 0 ? Index(KM) : g.features;
  for (Index s0 = begin; s0 < end; s0 += kLanes) {
    interleave_group<KM>(g, s0, end, lanes, true);
    if (!blocks_pass_lanes<KM>(lanes, Km, lanes + Km * Km * kLanes))
      for (Index w = 0; w < std::min<Index>(kLanes, end - s0); ++w)
        check_block<KM>(function, g, s0 + w);
  }
}

// Frame s's precision block and mean towards the cache. A frame at a time, a
// few lines each, some frames ahead of its use: the memory's stream keeps
// up with the solve where a group's block of lines at once stalls it.
// (Inlined by force: as a function of its own GCC finds it free of side
// effects, and drops its calls.)
__attribute__((always_inline)) inline void prefetch_frame(const GaussianView& g, Index s) {
  const Index Km = g.features, stride = g.precisions_stride;
  const char* p = reinterpret_cast<const char*>(g.precisions + s * Km * stride);
  const Index bytes = ((Km - 1) * stride + Km) * Index(sizeof(double));
  for (Index off = 0; off < bytes; off += 64) __builtin_prefetch(p + off);
  __builtin_prefetch(g.mean(s));
}

// Per-frame input, the kLanes frames [s0, s0 + kLanes) at once (those past
// `end` repeat frame s0): their means interleaved into `mu` (entry j of
// frame w at mu[j kLanes + w]) and their precision blocks into `prec`
// (interleave_blocks), and checked as check_mean_rows and
// check_precision_blocks check them, with their errors, unless `g` says they
// were. `work` holds Km^2 kLanes doubles.
template <int KM>
void load_frame_group(const char* function, const GaussianView& g, Index s0, Index end,
                      double* mu, double* prec, double* work) {
  const Index Km = KM > 0 ? Index(KM) : g.features;
  const Index nl = std::min<Index>(kLanes, end - s0);
  const double* src[kLanes];
  for (Index w = 0; w < kLanes; ++w) src[w] = g.mean(s0 + (w < nl ? w : 0));
  interleave_blocks(src, 0, 1, Km, mu);
  if (!g.means_checked) {
    Lanes bad = Lanes::Zero();  // 0 for finite values, else NaN
    for (Index j = 0; j < Km; ++j) bad += LanesMap(mu + j * kLanes) * 0.0;
    if (!all_within(bad, 0.0, 0.0)) check_mean_rows(function, g, s0, s0 + nl);
  }
  interleave_group<KM>(g, s0, end, prec, false);  // fetched by prefetch_frame
  if (!g.blocks_checked && !blocks_pass_lanes<KM>(prec, Km, work))
    for (Index w = 0; w < nl; ++w) check_block<KM>(function, g, s0 + w);
}

}  // namespace

void check_precision_blocks(const char* function, const GaussianView& g, Index begin,
                            Index end, double* lanes_buffer) {
  switch (g.features) {
    case 6:  // m = 2 with three windows
      return check_blocks_lanes<6>(function, g, begin, end, lanes_buffer);
    case 9:
      return check_blocks_lanes<9>(function, g, begin, end, lanes_buffer);
    case 18:
      return check_blocks_lanes<18>(function, g, begin, end, lanes_buffer);
    default:
      return check_blocks_lanes<0>(function, g, begin, end, lanes_buffer);
  }
}

GaussianView check_gaussians(const char* function, const DeltaWindows& windows,
                             const MatrixCRef& means, const MatrixCRef& precisions,
                             PrecisionForm form, const IndexVectorCRef* state_index,
                             bool defer_blocks) {
  RPDHMM_CHECK_ARG(form == PrecisionForm::kFull || form == PrecisionForm::kDiagonal, function,
                   "form", "PrecisionForm::kFull or PrecisionForm::kDiagonal",
                   "the value " << static_cast<int>(form));
  const bool per_state = state_index != nullptr;
  const char* a_means = per_state ? "state_means" : "means";
  const char* a_prec = per_state ? "state_precisions" : "precisions";
  const char* count = per_state ? "N" : "F";
  const Index K = windows.count();
  const Index S = means.rows(), Km = means.cols();
  RPDHMM_CHECK_ARG(S >= 1 && Km >= K && Km % K == 0, function, a_means,
                   "a " << count << " x (K m) array with " << count << " >= 1, K = " << K
                        << " windows and m >= 1",
                   "shape " << shape_str(S, Km));
  const Index m = Km / K;
  // deferred with the blocks (per-frame full input): checked row by row in
  // the solve, and before any other error is raised
  const bool defer_means = defer_blocks && !per_state && form == PrecisionForm::kFull;
  if (!defer_means) RPDHMM_CHECK_FINITE(means, function, a_means);

  if (form == PrecisionForm::kFull) {
    try {
      // S * Km * Km: the size of the block column asked for, checked before it is compared.
      checked_product(function, a_prec, {S, Km, Km});
      RPDHMM_CHECK_ARG(precisions.rows() == S * Km && precisions.cols() == Km, function, a_prec,
                       S << " blocks of " << Km << " x " << Km << " (a (" << S * Km << ", "
                         << Km << ") block column)",
                       "shape " << shape_str(precisions.rows(), precisions.cols()));
    } catch (...) {
      if (defer_means) RPDHMM_CHECK_FINITE(means, function, a_means);
      throw;
    }
  } else {
    RPDHMM_CHECK_ARG(precisions.rows() == S && precisions.cols() == Km, function, a_prec,
                     "a " << S << " x " << Km << " array of diagonal precisions",
                     "shape " << shape_str(precisions.rows(), precisions.cols()));
    for (Index s = 0; s < S; ++s)
      for (Index j = 0; j < Km; ++j) {
        const double v = precisions(s, j);
        RPDHMM_CHECK_ARG(std::isfinite(v) && v > 0.0, function, a_prec,
                         "finite diagonal precisions > 0",
                         v << " in row " << s << " at column " << j);
      }
  }

  GaussianView g;
  g.sources = S;
  g.dim = m;
  g.features = Km;
  g.form = form;
  g.means = means.data();
  g.means_stride = means.outerStride();
  g.precisions = precisions.data();
  g.precisions_stride = precisions.outerStride();
  if (per_state) {
    const IndexVectorCRef& q = *state_index;
    RPDHMM_CHECK_ARG(q.size() >= 1, function, "state_index", "at least one feature frame",
                     "an empty index");
    RPDHMM_CHECK_ARG(q.innerStride() == 1, function, "state_index", "a contiguous index",
                     "stride " << q.innerStride());
    for (Index i = 0; i < q.size(); ++i)
      RPDHMM_CHECK_ARG(q[i] >= 0 && q[i] < S, function, "state_index",
                       "state indices in [0, " << S << ")", q[i] << " at frame " << i);
    g.frames = q.size();
    g.state_index = q.data();
  } else {
    g.frames = S;
  }
  g.means_checked = !defer_means;
  if (form == PrecisionForm::kFull) {
    if (defer_blocks) {
      g.blocks_checked = false;
    } else {
      std::vector<double> lanes(static_cast<size_t>(precision_check_work(Km)));
      check_precision_blocks(function, g, 0, S, lanes.data());
    }
  }
  return g;
}

void check_mean_rows(const char* function, const GaussianView& g, Index begin, Index end) {
  const Index Km = g.features;
  for (Index i = begin; i < end; ++i) {
    const double* mu = g.mean(i);
    bool finite = true;
    for (Index j = 0; j < Km; ++j) finite &= std::abs(mu[j]) <= std::numeric_limits<double>::max();
    RPDHMM_CHECK_ARG(finite, function, g.state_index ? "state_means" : "means", "finite values",
                     "a NaN or infinite value in row " << i);
  }
}

void throw_singular(const char* function, const GaussianView& g, Index position) {
  RPDHMM_CHECK_ARG(
      false, function, g.state_index ? "state_precisions" : "precisions",
      "windows and precisions that make W^T P W (eq. 24) positive definite, so "
      "that every position is determined (e.g. a static window with positive "
      "precision)",
      "a singular system (position " << position << " is not determined to working precision)");
}

void check_solution(const char* function, const GaussianView& g, const RowMatrixXd& x) {
  const Index bad = first_non_finite(x);
  RPDHMM_CHECK_ARG(bad < 0, function, g.state_index ? "state_means" : "means",
                   "means and precisions whose products P mu (eq. 24) and solution stay "
                   "within the range of a double (about 1e308)",
                   "an overflow to inf or NaN at position " << bad);
}

}  // namespace detail

namespace {

// Assembles W^T P W and W^T P mu (eq. 24) in band storage. Feature frame i
// touches positions i + a, a = 0..2L'; its window matrices are A_a = c_a (x) I_m
// with c_a[k] = w^(k)(a - L'), so its block (i + a, i + c) is
//   A_a^T P_i A_c = sum_{k,k'} c_a[k] c_c[k'] P_i^{k k'}
// and its right-hand side at i + a is sum_k c_a[k] (P_i mu_i)^k.
class Assembler {
 public:
  Assembler(const DeltaWindows& w, const detail::GaussianView& g)
      : g_(g),
        m_(g.dim),
        K_(w.count()),
        Km_(g.features),
        lp_(w.max_half_width()),
        span_(2 * lp_ + 1) {
    coef_.resize(static_cast<size_t>(span_ * K_));
    for (Index a = 0; a < span_; ++a)
      for (Index k = 0; k < K_; ++k)
        coef_[static_cast<size_t>(a * K_ + k)] = w.coefficient(k, a - lp_);
    pairs_ = span_ * (span_ + 1) / 2;
    size_ = pairs_ * m_ * m_ + span_ * m_;
    nz_.resize(static_cast<size_t>(span_));
    for (Index a = 0; a < span_; ++a)
      for (Index k = 0; k < K_; ++k)
        if (coef(a, k) != 0.0) nz_[static_cast<size_t>(a)].push_back({k, coef(a, k)});
    for (Index a = 0; a < span_; ++a)
      for (Index c = 0; c <= a; ++c) {
        std::vector<Term> terms;
        for (Index k = 0; k < K_; ++k)
          if (coef(a, k) * coef(c, k) != 0.0) terms.push_back({k, coef(a, k) * coef(c, k)});
        pair_terms_.push_back(std::move(terms));
      }
    q_.resize(static_cast<size_t>(span_ * m_ * Km_));
    pmu_.resize(static_cast<size_t>(Km_));
    // the paper's window shapes: three windows over three positions, two
    // non-zero coefficients at each offset a (contribution_frame)
    two_terms_ = K_ == 3 && span_ == 3 && g.form == PrecisionForm::kFull;
    for (Index a = 0; a < span_ && two_terms_; ++a) {
      const auto& nz = nz_[static_cast<size_t>(a)];
      two_terms_ = nz.size() == 2;
      if (!two_terms_) break;
      for (Index n = 0; n < 2; ++n) {
        tk_[a][n] = nz[static_cast<size_t>(n)].k;
        tf_[a][n] = nz[static_cast<size_t>(n)].f;
      }
    }
  }

  // Whether contribution_frame applies: full precisions, three windows of
  // span 3 with two non-zero coefficients at each offset (the paper's).
  bool two_terms() const { return two_terms_; }

  // contribution() for those windows and a compile-time m, with the same
  // operations in the same order for every entry it writes; the blocks (a, a)
  // get their lower triangle only (the factorisation reads no other entry of
  // a diagonal block; the slots' upper triangles stay as they are). The
  // window products are formed straight from the precision rows: Q_a =
  // A_a^T P has two rows of P per row, and block (a, c) two columns of Q_a.
  template <int M>
  void contribution_frame(Index s, double* out) const {
    constexpr Index m = M, Km = 3 * M, mm = M * M;
    const double* P = g_.precisions + s * Km * g_.precisions_stride;
    const Index ps = g_.precisions_stride;
    const double* mu = g_.mean(s);
    double pmu[Km];
    for (Index r = 0; r < Km; ++r) {
      const double* prow = P + r * ps;
      double v = 0.0;
      for (Index j = 0; j < Km; ++j) v += prow[j] * mu[j];
      pmu[r] = v;
    }
    double q[3][m * Km];
    double* h = out + 6 * mm;
    for (Index a = 0; a < 3; ++a) {
      const double f0 = tf_[a][0], f1 = tf_[a][1];
      const double* p0 = P + tk_[a][0] * m * ps;
      const double* p1 = P + tk_[a][1] * m * ps;
      for (Index i = 0; i < m; ++i)
        for (Index col = 0; col < Km; ++col) {
          double v = 0.0;
          v += f0 * p0[i * ps + col];
          v += f1 * p1[i * ps + col];
          q[a][i * Km + col] = v;
        }
      const Index k0 = tk_[a][0] * m, k1 = tk_[a][1] * m;
      for (Index j = 0; j < m; ++j) {
        double v = 0.0;
        v += f0 * pmu[k0 + j];
        v += f1 * pmu[k1 + j];
        h[a * m + j] = v;
      }
    }
    double* o = out;
    for (Index a = 0; a < 3; ++a)
      for (Index c = 0; c <= a; ++c, o += mm) {
        const double f0 = tf_[c][0], f1 = tf_[c][1];
        const double* q0 = q[a] + tk_[c][0] * m;
        const double* q1 = q[a] + tk_[c][1] * m;
        for (Index i = 0; i < m; ++i)
          for (Index j = 0; j < (c == a ? i + 1 : m); ++j) {
            double v = 0.0;
            v += f0 * q0[i * Km + j];
            v += f1 * q1[i * Km + j];
            o[i * m + j] = v;
          }
      }
  }

  // contribution_frame for detail::kLanes frames at once, in the layout of
  // detail::interleave_blocks: P holds their precision blocks, mu their means
  // (entry j of frame w at mu[j kLanes + w]), and out receives their
  // contributions (entry e of frame w at out[e kLanes + w]). The same
  // operations in the same order, lane by lane: the same values.
  template <int M>
  void contribution_lanes(const double* P, const double* mu, double* out) const {
    using detail::kLanes;
    using L = detail::Lanes;
    constexpr Index m = M, Km = 3 * M, mm = M * M;
    auto p = [&](Index r, Index c) { return Eigen::Map<const L>(P + (r * Km + c) * kLanes); };
    auto o = [&](Index e) { return Eigen::Map<L>(out + e * kLanes); };
    L pmu[Km];
    for (Index r = 0; r < Km; ++r) {
      L v = L::Zero();
      for (Index j = 0; j < Km; ++j) v += p(r, j) * Eigen::Map<const L>(mu + j * kLanes);
      pmu[r] = v;
    }
    L q[3][m * Km];
    for (Index a = 0; a < 3; ++a) {
      const double f0 = tf_[a][0], f1 = tf_[a][1];
      const Index r0 = tk_[a][0] * m, r1 = tk_[a][1] * m;
      for (Index i = 0; i < m; ++i)
        for (Index col = 0; col < Km; ++col) {
          L v = L::Zero();
          v += f0 * p(r0 + i, col);
          v += f1 * p(r1 + i, col);
          q[a][i * Km + col] = v;
        }
      for (Index j = 0; j < m; ++j) {
        L v = L::Zero();
        v += f0 * pmu[r0 + j];
        v += f1 * pmu[r1 + j];
        o(6 * mm + a * m + j) = v;
      }
    }
    Index base = 0;
    for (Index a = 0; a < 3; ++a)
      for (Index c = 0; c <= a; ++c, base += mm) {
        const double f0 = tf_[c][0], f1 = tf_[c][1];
        const Index c0 = tk_[c][0] * m, c1 = tk_[c][1] * m;
        for (Index i = 0; i < m; ++i)
          for (Index j = 0; j < (c == a ? i + 1 : m); ++j) {
            L v = L::Zero();
            v += f0 * q[a][i * Km + c0 + j];
            v += f1 * q[a][i * Km + c1 + j];
            o(base + i * m + j) = v;
          }
      }
  }

  Index bandwidth() const { return 2 * lp_; }
  Index contribution_size() const { return size_; }
  // Offsets in a contribution of block (a, c <= a) and of right-hand side h_a.
  Index pair_offset(Index a, Index c) const { return (a * (a + 1) / 2 + c) * m_ * m_; }
  Index rhs_offset(Index a) const { return (pairs_ * m_ + a) * m_; }

  // The blocks of Gaussian s for the pairs (a, c <= a) in order, then the
  // right-hand sides h_a. M is the compile-time m (or Eigen::Dynamic); only the
  // non-zero window coefficients are visited.
  template <int M>
  void contribution(Index s, double* out) {
    // the paper's windows (K = 3, L' = 1) with a fixed m: every loop below has
    // compile-time bounds (the same operations in the same order)
    if constexpr (M != Eigen::Dynamic) {
      if (K_ == 3 && span_ == 3) return contribution_impl<M, 3, 3>(s, out);
    }
    contribution_impl<M, Eigen::Dynamic, Eigen::Dynamic>(s, out);
  }

  template <int M, int KC, int SC>
  void contribution_impl(Index s, double* out) {
    const Index m = M == Eigen::Dynamic ? m_ : M, mm = m * m;
    const Index Km = (M == Eigen::Dynamic || KC == Eigen::Dynamic) ? Km_ : Index(M) * KC;
    const Index span = SC == Eigen::Dynamic ? span_ : SC;
    const Index pairs = span * (span + 1) / 2;
    double* h = out + pairs * mm;
    const double* mu = g_.mean(s);
    if (g_.form == PrecisionForm::kDiagonal) {
      const double* p = g_.precision_row(s, 0);
      double* o = out;
      for (Index pr = 0; pr < pairs; ++pr, o += mm) {
        for (Index i = 0; i < mm; ++i) o[i] = 0.0;
        for (const Term& term : pair_terms_[static_cast<size_t>(pr)])
          for (Index j = 0; j < m; ++j) o[j * m + j] += term.f * p[term.k * m + j];
      }
      for (Index a = 0; a < span; ++a)
        for (Index j = 0; j < m; ++j) {
          double v = 0.0;
          for (const Term& term : nz_[static_cast<size_t>(a)])
            v += term.f * p[term.k * m + j] * mu[term.k * m + j];
          h[a * m + j] = v;
        }
      return;
    }
    // Full precision: P mu, then Q_a = A_a^T P (m x Km), then Q_a A_c.
    for (Index r = 0; r < Km; ++r) {
      const double* prow = g_.precision_row(s, r);
      double v = 0.0;
      for (Index j = 0; j < Km; ++j) v += prow[j] * mu[j];
      pmu_[static_cast<size_t>(r)] = v;
    }
    for (Index a = 0; a < span; ++a) {
      double* qa = q_.data() + a * m * Km;
      for (Index i = 0; i < m * Km; ++i) qa[i] = 0.0;
      for (const Term& term : nz_[static_cast<size_t>(a)])
        for (Index j = 0; j < m; ++j) {
          const double* prow = g_.precision_row(s, term.k * m + j);
          double* qrow = qa + j * Km;
          for (Index col = 0; col < Km; ++col) qrow[col] += term.f * prow[col];
        }
      for (Index j = 0; j < m; ++j) {
        double v = 0.0;
        for (const Term& term : nz_[static_cast<size_t>(a)])
          v += term.f * pmu_[static_cast<size_t>(term.k * m + j)];
        h[a * m + j] = v;
      }
    }
    double* o = out;
    for (Index a = 0; a < span; ++a) {
      const double* qa = q_.data() + a * m * Km;
      for (Index c = 0; c <= a; ++c, o += mm) {
        for (Index i = 0; i < mm; ++i) o[i] = 0.0;
        for (const Term& term : nz_[static_cast<size_t>(c)])
          for (Index i = 0; i < m; ++i)
            for (Index j = 0; j < m; ++j) o[i * m + j] += term.f * qa[i * Km + term.k * m + j];
      }
    }
  }

  // Block (a, c <= a) and right-hand side h_a of a contribution.
  const double* pair_block(const double* contrib, Index a, Index c) const {
    return contrib + pair_offset(a, c);
  }
  const double* rhs(const double* contrib, Index a) const { return contrib + rhs_offset(a); }

 private:
  double coef(Index a, Index k) const { return coef_[static_cast<size_t>(a * K_ + k)]; }

  // A non-zero window coefficient (or product of two) and its window k.
  struct Term {
    Index k;
    double f;
  };

  const detail::GaussianView& g_;
  Index m_, K_, Km_, lp_, span_, pairs_ = 0, size_ = 0;
  bool two_terms_ = false;
  Index tk_[3][2] = {};  // the windows k of the two terms at each offset
  double tf_[3][2] = {};  // and their coefficients
  std::vector<std::vector<Term>> nz_, pair_terms_;
  std::vector<double> coef_, q_, pmu_;
};

// The conditions of a system of T positions, resolved against the windows:
// the fixed entries (equalities on a window with one non-zero coefficient)
// per position, the Gaussian terms with their supports, and the equalities
// left for the KKT correction. apply_row() adds the Gaussian terms to block
// row t and eliminates the fixed entries from it (see Conditions).
class ConditionPlan {
 public:
  ConditionPlan(const char* function, const DeltaWindows& w, const Conditions& c, Index T,
                Index m)
      : w_(w), m_(m) {
    const char* arg = "conditions";
    const Index K = w.count();
    auto check_window = [&](Index t, Index k, const char* what, size_t n) {
      RPDHMM_CHECK_ARG(k >= 0 && k < K, function, arg,
                       what << " " << n << " on a window in [0, " << K << ")", "window " << k);
      RPDHMM_CHECK_ARG(t >= 0 && t < T, function, arg,
                       what << " " << n << " at a position in [0, " << T << ")",
                       "position " << t);
      const Index L = w.half_width(k);
      RPDHMM_CHECK_ARG(t - L >= 0 && t + L < T, function, arg,
                       what << " " << n << " on window " << k << " (half width " << L
                            << ") at a position in [" << L << ", " << T - L << ")",
                       "position " << t);
    };
    // fixed entries, keyed by flat index t m + i
    std::vector<std::pair<Index, double>> fixed;
    for (size_t n = 0; n < c.equalities.size(); ++n) {
      const Conditions::Equality& e = c.equalities[n];
      check_window(e.position, e.window, "equality", n);
      RPDHMM_CHECK_ARG(e.coordinate >= 0 && e.coordinate < m, function, arg,
                       "equality " << n << " on a coordinate in [0, " << m << ")",
                       "coordinate " << e.coordinate);
      RPDHMM_CHECK_ARG(std::isfinite(e.value), function, arg,
                       "equality " << n << " with a finite value", e.value);
      const Index L = w.half_width(e.window);
      Index nonzero = 0, tau0 = 0;
      for (Index tau = -L; tau <= L; ++tau)
        if (w.coefficient(e.window, tau) != 0.0) ++nonzero, tau0 = tau;
      if (nonzero == 1) {
        const double v = e.value / w.coefficient(e.window, tau0);
        RPDHMM_CHECK_ARG(std::isfinite(v), function, arg,
                         "equality " << n << " whose fixed value is finite", v);
        fixed.push_back({(e.position + tau0) * m + e.coordinate, v});
      } else {
        kkt_.push_back(e);
      }
    }
    std::stable_sort(fixed.begin(), fixed.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
    for (size_t n = 0; n < fixed.size(); ++n) {
      if (n > 0 && fixed[n].first == fixed[n - 1].first) {
        RPDHMM_CHECK_ARG(fixed[n].second == fixed[n - 1].second, function, arg,
                         "equalities that fix each entry to one value",
                         "position " << fixed[n].first / m << ", coordinate "
                                     << fixed[n].first % m << " fixed to both "
                                     << fixed[n - 1].second << " and " << fixed[n].second);
        continue;
      }
      const Index t = fixed[n].first / m;
      if (rows_.empty() || rows_.back().t != t) {
        rows_.push_back({t, std::vector<char>(static_cast<size_t>(m), 0),
                         std::vector<double>(static_cast<size_t>(m), 0.0), RowMatrixXd(),
                         RowMatrixXd(), Eigen::VectorXd()});
      }
      rows_.back().fixed[static_cast<size_t>(fixed[n].first % m)] = 1;
      rows_.back().value[static_cast<size_t>(fixed[n].first % m)] = fixed[n].second;
    }
    for (size_t n = 0; n < c.gaussians.size(); ++n) {
      const Conditions::Gaussian& g = c.gaussians[n];
      check_window(g.position, g.window, "Gaussian", n);
      RPDHMM_CHECK_ARG(g.mean.size() == m, function, arg,
                       "Gaussian " << n << " with a mean of " << m << " entries",
                       g.mean.size() << " entries");
      RPDHMM_CHECK_ARG(g.precision.rows() == m && g.precision.cols() == m, function, arg,
                       "Gaussian " << n << " with an " << m << " x " << m << " precision",
                       "shape " << detail::shape_str(g.precision.rows(), g.precision.cols()));
      RPDHMM_CHECK_ARG(g.mean.allFinite() && g.precision.allFinite(), function, arg,
                       "Gaussian " << n << " with a finite mean and precision",
                       "a NaN or infinite value");
      const double scale = g.precision.cwiseAbs().maxCoeff();
      RPDHMM_CHECK_ARG((g.precision - g.precision.transpose()).cwiseAbs().maxCoeff() <=
                           1e-10 * scale,
                       function, arg, "Gaussian " << n << " with a symmetric precision",
                       "an asymmetric one");
      // pivoted LDL^T: semi-definite when no pivot is below -tolerance
      const Eigen::LDLT<Eigen::MatrixXd> ldlt(g.precision);
      const double pmin = m > 0 ? ldlt.vectorD().minCoeff() : 0.0;
      RPDHMM_CHECK_ARG(ldlt.info() == Eigen::Success && pmin >= -1e-12 * scale, function, arg,
                       "Gaussian " << n << " with a positive semi-definite precision",
                       "a precision with a negative pivot " << pmin);
      const Index L = w.half_width(g.window);
      Soft s;
      s.lo = g.position - L;
      s.hi = g.position + L;
      s.center = g.position;
      s.window = g.window;
      s.p = RowMatrixXd(g.precision);
      s.pv = g.precision * g.mean;
      soft_.push_back(std::move(s));
    }
    std::stable_sort(soft_.begin(), soft_.end(),
                     [](const Soft& a, const Soft& b) { return a.lo < b.lo; });
    for (size_t n = 0; n < c.linear.size(); ++n) {
      const Conditions::Linear& l = c.linear[n];
      RPDHMM_CHECK_ARG(l.position >= 0 && l.position < T, function, arg,
                       "linear condition " << n << " at a position in [0, " << T << ")",
                       "position " << l.position);
      RPDHMM_CHECK_ARG(l.coefficients.size() == m, function, arg,
                       "linear condition " << n << " with " << m << " coefficients",
                       l.coefficients.size() << " coefficients");
      RPDHMM_CHECK_ARG(l.coefficients.allFinite() && std::isfinite(l.value), function, arg,
                       "linear condition " << n << " with finite coefficients and value",
                       "a NaN or infinite value");
      RPDHMM_CHECK_ARG(l.coefficients.cwiseAbs().maxCoeff() > 0.0, function, arg,
                       "linear condition " << n << " with a coefficient other than 0",
                       "all zero");
      if (l.curvature.size() > 0) {
        RPDHMM_CHECK_ARG(l.curvature.rows() == m && l.curvature.cols() == m &&
                             l.curvature.allFinite() &&
                             (l.curvature - l.curvature.transpose()).cwiseAbs().maxCoeff() <=
                                 1e-10 * l.curvature.cwiseAbs().maxCoeff(),
                         function, arg,
                         "linear condition " << n << " with a finite symmetric " << m << " x "
                                             << m << " curvature",
                         "shape " << detail::shape_str(l.curvature.rows(), l.curvature.cols())
                                  << " or values that are not");
        RPDHMM_CHECK_ARG(l.center.size() == m && l.center.allFinite(), function, arg,
                         "linear condition " << n << " with a finite centre of " << m
                                             << " entries beside its curvature",
                         l.center.size() << " entries or values that are not finite");
      }
    }
    // Positions with linear conditions: with the fixed coordinates there, a
    // set of k <= m independent rows A^T x_t = v. With A = Q R (Householder),
    // y = Q^T x_t has its first k entries fixed to R^-T v and is eliminated
    // like a fixed coordinate: the block row and column of t are turned by Q.
    std::vector<size_t> order(c.linear.size());
    for (size_t n = 0; n < order.size(); ++n) order[n] = n;
    std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
      return c.linear[a].position < c.linear[b].position;
    });
    std::vector<Row> turned;
    for (size_t s0 = 0; s0 < order.size();) {
      const Index t = c.linear[order[s0]].position;
      size_t s1 = s0;
      while (s1 < order.size() && c.linear[order[s1]].position == t) ++s1;
      std::vector<Eigen::VectorXd> cols;
      std::vector<double> vals;
      if (const Row* r = row_at(t)) {
        for (Index i = 0; i < m; ++i)
          if (r->fixed[static_cast<size_t>(i)]) {
            cols.push_back(Eigen::VectorXd::Unit(m, i));
            vals.push_back(r->value[static_cast<size_t>(i)]);
          }
      }
      for (size_t s = s0; s < s1; ++s) {
        cols.push_back(c.linear[order[s]].coefficients);
        vals.push_back(c.linear[order[s]].value);
      }
      const Index k = static_cast<Index>(cols.size());
      RPDHMM_CHECK_ARG(k <= m, function, arg,
                       "at most " << m << " conditions on one position",
                       k << " at position " << t);
      RowMatrixXd Q(m, m);
      Eigen::VectorXd y(k);
      if (k == 1) {
        // one condition a . x = v: the reflector H = I - 2 w w^T / w^T w with
        // w = u + s e_0 (u = a / |a|, s the sign of u_0) has H e_0 = -s u
        const Eigen::VectorXd& a = cols[0];
        const double norm = a.norm();
        const double sgn = a[0] >= 0.0 ? 1.0 : -1.0;
        Eigen::VectorXd wv = a / norm;
        wv[0] += sgn;
        const double ww = wv.squaredNorm();
        for (Index i = 0; i < m; ++i)
          for (Index j = 0; j < m; ++j) Q(i, j) = (i == j ? 1.0 : 0.0) - 2.0 * wv[i] * wv[j] / ww;
        y[0] = -sgn * vals[0] / norm;
      } else {
        Eigen::MatrixXd A(m, k);
        for (Index j = 0; j < k; ++j) A.col(j) = cols[static_cast<size_t>(j)];
        const Eigen::HouseholderQR<Eigen::MatrixXd> qr(A);
        const Eigen::MatrixXd R = qr.matrixQR().topRows(k).triangularView<Eigen::Upper>();
        double rmax = 0.0;
        for (Index j = 0; j < k; ++j) rmax = std::max(rmax, std::abs(R(j, j)));
        bool independent = true;
        for (Index j = 0; j < k; ++j)
          independent = independent && std::abs(R(j, j)) > 1e-10 * rmax;
        RPDHMM_CHECK_ARG(independent, function, arg,
                         "independent conditions on each position",
                         "conditions on position " << t << " that are not independent");
        const Eigen::VectorXd v = Eigen::Map<const Eigen::VectorXd>(vals.data(), k);
        y = R.transpose().triangularView<Eigen::Lower>().solve(v);
        Q = qr.householderQ() * Eigen::MatrixXd::Identity(m, m);
      }
      Row r{t, std::vector<char>(static_cast<size_t>(m), 0),
            std::vector<double>(static_cast<size_t>(m), 0.0), std::move(Q), RowMatrixXd(),
            Eigen::VectorXd()};
      for (size_t s = s0; s < s1; ++s) {
        const Eigen::MatrixXd& h = c.linear[order[s]].curvature;
        if (h.size() == 0) continue;
        if (r.curvature.size() == 0) {
          r.curvature = RowMatrixXd::Zero(m, m);
          r.curvature_rhs = Eigen::VectorXd::Zero(m);
        }
        r.curvature += h;
        r.curvature_rhs += h * c.linear[order[s]].center;
      }
      for (Index j = 0; j < k; ++j) {
        r.fixed[static_cast<size_t>(j)] = 1;
        r.value[static_cast<size_t>(j)] = y[j];
      }
      turned.push_back(std::move(r));
      s0 = s1;
    }
    if (!turned.empty()) {
      for (Row& r : rows_) {
        bool replaced = false;
        for (const Row& u : turned) replaced = replaced || u.t == r.t;
        if (!replaced) turned.push_back(std::move(r));
      }
      std::stable_sort(turned.begin(), turned.end(),
                       [](const Row& a, const Row& b) { return a.t < b.t; });
      rows_ = std::move(turned);
    }
  }

  // The fixed entries as flat indices t m + i, in order, with their values
  // (in the turned coordinates y at turned positions).
  std::vector<std::pair<Index, double>> fixed_entries() const {
    std::vector<std::pair<Index, double>> out;
    for (const Row& r : rows_)
      for (Index i = 0; i < m_; ++i)
        if (r.fixed[static_cast<size_t>(i)])
          out.push_back({r.t * m_ + i, r.value[static_cast<size_t>(i)]});
    return out;
  }
  const std::vector<Conditions::Equality>& kkt() const { return kkt_; }
  // Whether apply_row eliminates fixed entries (and so changes the
  // right-hand sides of earlier rows); Gaussian terms alone change row t only.
  bool eliminates() const { return !rows_.empty(); }
  // The turned positions and their Q (x_t = Q y_t).
  std::vector<std::pair<Index, RowMatrixXd>> turns() const {
    std::vector<std::pair<Index, RowMatrixXd>> out;
    for (const Row& r : rows_)
      if (r.q.size() > 0) out.push_back({r.t, r.q});
    return out;
  }

  // Block row t (blocks (t, t - d), d = 0..b, at row + d m^2, row-major) and
  // its right-hand side r + t m, with the right-hand sides of rows t - b .. t
  // still unsolved: add the Gaussian terms that touch row t, then eliminate
  // the fixed entries of rows t - b .. t from it.
  void apply_row(Index t, Index b, double* row, double* r) {
    const Index m = m_, mm = m * m;
    // Gaussian terms whose support holds t
    while (soft_first_ < soft_.size() && soft_[soft_first_].hi < t) ++soft_first_;
    for (size_t n = soft_first_; n < soft_.size() && soft_[n].lo <= t; ++n) {
      const Soft& s = soft_[n];
      if (s.hi < t) continue;
      const double wa = w_.coefficient(s.window, t - s.center);
      if (wa == 0.0) continue;
      for (Index d = 0; d <= b && t - d >= s.lo; ++d) {
        const double wc = w_.coefficient(s.window, t - d - s.center);
        if (wc == 0.0) continue;
        double* blk = row + d * mm;
        for (Index i = 0; i < mm; ++i) blk[i] += wa * wc * s.p.data()[i];
      }
      for (Index i = 0; i < m; ++i) r[t * m + i] += wa * s.pv[i];
    }
    // fixed entries of rows t - b .. t
    while (rows_first_ < rows_.size() && rows_[rows_first_].t < t - b) ++rows_first_;
    // the rows of positions t - b .. t, found from rows_first_ (at most b + 1)
    auto near = [&](Index u) -> const Row* {
      for (size_t n = rows_first_; n < rows_.size() && rows_[n].t <= t; ++n)
        if (rows_[n].t == u) return &rows_[n];
      return nullptr;
    };
    const Row* rt = near(t);
    // turned rows: block (t, u) becomes Q_t^T B Q_u, r_t becomes Q_t^T r_t
    // (small row-major products through a scratch buffer, no allocation)
    scratch_.resize(static_cast<size_t>(mm));
    double* tmp = scratch_.data();
    auto right = [&](double* blk, const double* q) {  // blk = blk q
      for (Index i = 0; i < m; ++i)
        for (Index j = 0; j < m; ++j) {
          double v = 0.0;
          for (Index l = 0; l < m; ++l) v += blk[i * m + l] * q[l * m + j];
          tmp[i * m + j] = v;
        }
      std::copy(tmp, tmp + mm, blk);
    };
    auto left_t = [&](double* blk, const double* q, Index cols) {  // blk = q^T blk
      for (Index i = 0; i < m; ++i)
        for (Index j = 0; j < cols; ++j) {
          double v = 0.0;
          for (Index l = 0; l < m; ++l) v += q[l * m + i] * blk[l * cols + j];
          tmp[i * cols + j] = v;
        }
      std::copy(tmp, tmp + m * cols, blk);
    };
    for (size_t n = rows_first_; n < rows_.size() && rows_[n].t <= t; ++n) {
      const Row& ru = rows_[n];
      if (ru.q.size() == 0 || ru.t == t) continue;
      right(row + (t - ru.t) * mm, ru.q.data());
    }
    if (rt != nullptr && rt->curvature.size() > 0) {
      Eigen::Map<RowMatrixXd> diag(row, m, m);
      diag += rt->curvature;
      Eigen::Map<Eigen::VectorXd>(r + t * m, m) += rt->curvature_rhs;
    }
    if (rt != nullptr && rt->q.size() > 0) {
      for (Index d = 0; d <= b && t - d >= 0; ++d) left_t(row + d * mm, rt->q.data(), m);
      right(row, rt->q.data());
      left_t(r + t * m, rt->q.data(), 1);
    }
    for (size_t n = rows_first_; n < rows_.size() && rows_[n].t <= t; ++n) {
      const Row& ru = rows_[n];
      const Index d = t - ru.t;
      double* blk = row + d * mm;
      // free rows of t take the fixed columns of u to the right-hand side
      for (Index j = 0; j < m; ++j) {
        if (!ru.fixed[static_cast<size_t>(j)]) continue;
        const double c = ru.value[static_cast<size_t>(j)];
        for (Index i = 0; i < m; ++i)
          if (!(rt && rt->fixed[static_cast<size_t>(i)])) r[t * m + i] -= blk[i * m + j] * c;
      }
    }
    if (rt != nullptr) {
      // free entries of rows u < t take the fixed entries of row t (blocks
      // (t, u) = (u, t)^T, row i of block (t, u) is column (t, i) of row u)
      for (Index d = 1; d <= b && t - d >= 0; ++d) {
        const double* blk = row + d * mm;
        const Index u = t - d;
        const Row* ru = near(u);
        for (Index i = 0; i < m; ++i) {
          if (!rt->fixed[static_cast<size_t>(i)]) continue;
          const double c = rt->value[static_cast<size_t>(i)];
          for (Index j = 0; j < m; ++j)
            if (!(ru && ru->fixed[static_cast<size_t>(j)])) r[u * m + j] -= blk[i * m + j] * c;
        }
      }
    }
    // zero the fixed rows and columns; the diagonal of a fixed entry is 1
    for (size_t n = rows_first_; n < rows_.size() && rows_[n].t <= t; ++n) {
      const Row& ru = rows_[n];
      double* blk = row + (t - ru.t) * mm;
      for (Index j = 0; j < m; ++j)
        if (ru.fixed[static_cast<size_t>(j)])
          for (Index i = 0; i < m; ++i) blk[i * m + j] = 0.0;
    }
    if (rt != nullptr) {
      for (Index d = 0; d <= b && t - d >= 0; ++d) {
        double* blk = row + d * mm;
        for (Index i = 0; i < m; ++i)
          if (rt->fixed[static_cast<size_t>(i)])
            for (Index j = 0; j < m; ++j) blk[i * m + j] = 0.0;
      }
      for (Index i = 0; i < m; ++i)
        if (rt->fixed[static_cast<size_t>(i)]) {
          row[i * m + i] = 1.0;
          r[t * m + i] = rt->value[static_cast<size_t>(i)];
        }
    }
  }

 private:
  struct Row {
    Index t;
    std::vector<char> fixed;
    std::vector<double> value;
    RowMatrixXd q;  // m x m orthogonal, or empty: the row's entries are y = q^T x
    RowMatrixXd curvature;  // added to block (t, t) before turning, or empty
    Eigen::VectorXd curvature_rhs;  // added to r_t with it
  };
  struct Soft {
    Index lo = 0, hi = 0, center = 0, window = 0;
    RowMatrixXd p;
    Eigen::VectorXd pv;
  };
  const Row* row_at(Index t) const {
    auto it = std::lower_bound(rows_.begin(), rows_.end(), t,
                               [](const Row& r, Index v) { return r.t < v; });
    return it != rows_.end() && it->t == t ? &*it : nullptr;
  }
  const DeltaWindows& w_;
  Index m_;
  std::vector<Row> rows_;
  std::vector<Soft> soft_;
  std::vector<Conditions::Equality> kkt_;
  std::vector<double> scratch_;
  size_t rows_first_ = 0, soft_first_ = 0;
};

// Spans 2L' + 1 up to this size gather through a stack array.
constexpr Index kMaxUnrolledSpan = 8;

// Assemble, factor and forward-solve block row by block row. Row t gathers
// its blocks from the feature frames that touch it,
//   A_t,t-d = sum_{a=d}^{2L'} [frame t-a](a, a-d),   r_t = sum_a [frame t-a] h_a,
// and is factored while in cache: the band is written once, never zeroed or
// scattered into. Per-frame contributions live in a ring of 2L'+1 slots.
template <int M, int B>
void assemble_and_factor_impl(const char* function, const DeltaWindows& w,
                              const detail::GaussianView& g, kernels::RawBand band,
                              RowMatrixXd& x, ConditionPlan* plan) {
  using kernels::Block;
  using kernels::BlockMap;
  using kernels::CBlockMap;
  using kernels::CVecMap;
  using kernels::Layout;
  using kernels::Vec;
  Assembler as(w, g);
  const Index m = M == Eigen::Dynamic ? g.dim : M;
  const Index b = B == Eigen::Dynamic ? as.bandwidth() : B;
  const Index F = g.frames, T = F + b, csize = as.contribution_size();
  x.resize(T, m);

  const bool per_state = g.state_index != nullptr;
  const bool late_forward = plan != nullptr && plan->eliminates();
  std::vector<double> store(static_cast<size_t>((per_state ? g.sources : b + 1) * csize));
  // unchecked per-frame blocks: checked kLanes frames at a time, just before use
  std::vector<double> lanes(
      g.blocks_checked ? 0 : static_cast<size_t>(detail::precision_check_work(g.features)));
  if (per_state)
    for (Index s = 0; s < g.sources; ++s) as.template contribution<M>(s, store.data() + s * csize);
  // per-frame input without conditions (which read whole diagonal blocks):
  // the window products straight from each frame's precision; for m = 2, 3,
  // kLanes frames at a time (Assembler::contribution_lanes) into a ring of
  // two groups (row t reads frames t - b .. t, b < kLanes). The gather reads
  // that ring kLanes doubles apart, one double at a time, which for m = 6
  // (6 m^2 + 3 m reads a row) costs more than the lanes save; for m = 1 the
  // scalar products are as fast.
  const bool frame_products = !per_state && plan == nullptr && as.two_terms();
  constexpr Index kL = detail::kLanes;
  const bool frame_lanes = M != Eigen::Dynamic && M >= 2 && M <= 3 && frame_products && b < kL;
  // frames fetched ahead of their group (prefetch_frame)
  constexpr Index kFetchAhead = 2 * kL;
  std::vector<double> group_mu, group_prec, group_out;
  if (frame_lanes) {
    group_mu.resize(static_cast<size_t>(g.features * kL));
    group_prec.resize(static_cast<size_t>(detail::precision_check_work(g.features)));
    group_out.resize(static_cast<size_t>(2 * csize * kL));
  }
  auto source = [&](Index i) -> const double* {
    if (frame_lanes) return group_out.data() + ((i / kL) % 2) * csize * kL + i % kL;
    return store.data() + (per_state ? g.state_index[i] : i % (b + 1)) * csize;
  };

  // Gather row t from the frames t - a, a in [amin, amax]; `amax` is a
  // std::integral_constant in the steady state (all 2L' + 1 frames present and
  // a compile-time bandwidth), so that the loops unroll.
  const Layout lay{(b + 1) * m * m, m * m};
  // `interleaved`: std::true_type when the sources are in group_out's layout
  // (entries kL apart)
  auto gather = [&](Index t, Index amin, auto amax, auto interleaved) {
    const double* src[kMaxUnrolledSpan];
    const double* const* srcp = src;
    std::vector<const double*> src_dynamic;
    if (Index(amax) < kMaxUnrolledSpan) {
      for (Index a = amin; a <= Index(amax); ++a) src[a] = source(t - a);
    } else {
      src_dynamic.resize(static_cast<size_t>(Index(amax) + 1));
      for (Index a = amin; a <= Index(amax); ++a)
        src_dynamic[static_cast<size_t>(a)] = source(t - a);
      srcp = src_dynamic.data();
    }
    double* row = band.data() + t * lay.row;
    if constexpr (decltype(interleaved)::value && M != Eigen::Dynamic) {
      using SBlockMap = Eigen::Map<const Block<M>, 0, Eigen::Stride<M * kL, kL>>;
      using SVecMap = Eigen::Map<const Vec<M>, 0, Eigen::InnerStride<kL>>;
      for (Index d = 0; d <= Index(amax); ++d) {
        Block<M> acc = Block<M>::Zero();
        for (Index a = std::max(d, amin); a <= Index(amax); ++a)
          acc += SBlockMap(srcp[a] + as.pair_offset(a, a - d) * kL);
        BlockMap<M>(row + d * lay.sq, m, m) = acc;
      }
      Vec<M> r = Vec<M>::Zero();
      for (Index a = amin; a <= Index(amax); ++a) r += SVecMap(srcp[a] + as.rhs_offset(a) * kL);
      Eigen::Map<Vec<M>>(x.data() + t * m, m) = r;
    } else {
      for (Index d = 0; d <= Index(amax); ++d) {
        Block<M> acc = Block<M>::Zero(m, m);
        for (Index a = std::max(d, amin); a <= Index(amax); ++a)
          acc += CBlockMap<M>(as.pair_block(srcp[a], a, a - d), m, m);
        BlockMap<M>(row + d * lay.sq, m, m) = acc;
      }
      Vec<M> r = Vec<M>::Zero(m);
      for (Index a = amin; a <= Index(amax); ++a) r += CVecMap<M>(as.rhs(srcp[a], a), m);
      Eigen::Map<Vec<M>>(x.data() + t * m, m) = r;
    }
  };
  for (Index t = 0; t < T; ++t) {
    if constexpr (M != Eigen::Dynamic) {
      if (frame_lanes && t + kFetchAhead < F) detail::prefetch_frame(g, t + kFetchAhead);
      if (frame_lanes && t < F && t % kL == 0) {
        detail::load_frame_group<3 * M>(function, g, t, F, group_mu.data(), group_prec.data(),
                                        group_prec.data() + g.features * g.features * kL);
        as.template contribution_lanes<M>(group_prec.data(), group_mu.data(),
                                          group_out.data() + ((t / kL) % 2) * csize * kL);
      }
    }
    if (!per_state && t < F && !frame_lanes) {
      if (!g.means_checked && t % detail::kLanes == 0)
        detail::check_mean_rows(function, g, t, std::min(F, t + detail::kLanes));
      if (!g.blocks_checked && t % detail::kLanes == 0)
        detail::check_precision_blocks(function, g, t, std::min(F, t + detail::kLanes),
                                       lanes.data());
      double* slot = store.data() + (t % (b + 1)) * csize;
      if constexpr (M != Eigen::Dynamic) {
        if (frame_products)
          as.template contribution_frame<M>(t, slot);
        else
          as.template contribution<M>(t, slot);
      } else {
        as.template contribution<M>(t, slot);
      }
    }
    const Index amin = std::max<Index>(0, t - F + 1);
    bool steady = false;
    if constexpr (B != Eigen::Dynamic) {
      if (t >= B && amin == 0) {
        if (frame_lanes)
          gather(t, 0, std::integral_constant<Index, B>{}, std::true_type{});
        else
          gather(t, 0, std::integral_constant<Index, B>{}, std::false_type{});
        steady = true;
      }
    }
    if (!steady) {
      if (frame_lanes)
        gather(t, amin, std::min(b, t), std::true_type{});
      else
        gather(t, amin, std::min(b, t), std::false_type{});
    }
    if (plan != nullptr) plan->apply_row(t, b, band.data() + t * lay.row, x.data());
    if (!kernels::factor_row<M, B>(band, t, BlockBandedCholesky::kDefaultTolerance)) {
      // a bad block anywhere is reported before a singular system, as when
      // every block is checked first
      if (!g.blocks_checked) detail::check_precision_blocks(function, g, 0, F, lanes.data());
      detail::throw_singular(function, g, t);
    }
    // fixed entries change the right-hand sides of earlier rows: solve after
    if (!late_forward) kernels::forward_row<M, B>(band, t, x.data());
  }
  if (late_forward)
    for (Index t = 0; t < T; ++t) kernels::forward_row<M, B>(band, t, x.data());
}

struct AssembleAndFactor {
  const char* function;
  const DeltaWindows& w;
  const detail::GaussianView& g;
  kernels::RawBand band;
  RowMatrixXd& x;
  ConditionPlan* plan;
  template <int M, int B>
  int run() const {
    assemble_and_factor_impl<M, B>(function, w, g, band, x, plan);
    return 0;
  }
};

// x = L^-T D^-1 z in place (the second half of a solve) on a raw band.
struct BackSubstitute {
  kernels::RawBand band;
  double* y;
  template <int M, int B>
  int run() const {
    kernels::backward<M, B, false>(band, y);
    return 0;
  }
};

// A uniform variate in (0, 1) from the top 53 bits.
double uniform_open(std::mt19937_64& gen) {
  return (static_cast<double>(gen() >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

}  // namespace

namespace {

// Counts the work arrays of the assembly (see Assembler) and the band once,
// so that no product below can overflow, and returns the band's size in
// doubles: T = F + 2L' block rows of (2L' + 1) m^2 (the checks and message of
// BlockBandedMatrix's constructor).
Index band_doubles(const char* function, const DeltaWindows& windows,
                   const detail::GaussianView& g) {
  const char* arg = g.state_index ? "state_means" : "means";
  const Index span = 2 * windows.max_half_width() + 1, m = g.dim;
  const Index pairs = detail::checked_product(function, arg, {span, span + 1}) / 2;
  // pairs m^2 + span m doubles per contribution, bounded by (pairs + span) m^2.
  const Index csize = detail::checked_product(function, arg, {pairs + span, m, m});
  detail::checked_product(function, arg, {g.state_index ? g.sources : span, csize});
  detail::checked_product(function, arg, {span, m, g.features});
  detail::checked_product(function, arg, {g.frames + span, m});
  const Index size =
      detail::checked_product("BlockBandedMatrix", "blocks", {g.frames + span - 1, span, m, m});
  constexpr Index kMaxDoubles = std::numeric_limits<Index>::max() / Index(sizeof(double));
  RPDHMM_CHECK_ARG(size <= kMaxDoubles, "BlockBandedMatrix", "blocks",
                   "a band of at most " << kMaxDoubles << " doubles", size << " doubles");
  return size;
}

// Assemble and factor eq. 24 and forward-solve its right-hand side: `band`
// (storage of band_doubles() doubles) receives the factor, `x` the solution
// of L y = W^T P mu.
void assemble_and_factor(const char* function, const DeltaWindows& windows,
                         const detail::GaussianView& g, double* band, RowMatrixXd& x,
                         ConditionPlan* plan = nullptr) {
  const Index b = 2 * windows.max_half_width();
  const kernels::RawBand raw{band, g.frames + b, g.dim, b};
  kernels::dispatch(g.dim, b, AssembleAndFactor{function, windows, g, raw, x, plan});
}

// The band of the last one-shot solve on this thread (mlpg, mlpg_states),
// kept for the next one: a fresh band of a long trajectory costs as much in
// the kernel's page clearing as its whole solve. Its contents never matter
// (every slot a solve reads it has written), so results do not depend on
// what ran before on the thread. Large bands are handed back to the kernel's
// reclaim (MADV_FREE) while parked, and bands over kMaxKept bytes are freed.
class BandWorkspace {
 public:
  static constexpr Index kMaxKept = Index(1) << 30;
  BandWorkspace() = default;
  BandWorkspace(const BandWorkspace&) = delete;
  BandWorkspace& operator=(const BandWorkspace&) = delete;
  ~BandWorkspace() { kernels::free_storage(p_); }

  double* acquire(Index count) {
    if (count > capacity_) {
      kernels::free_storage(p_);
      p_ = nullptr;
      capacity_ = 0;
      p_ = kernels::allocate_storage(count);
      capacity_ = count;
    }
    return p_;
  }
  void park() noexcept {
    const Index bytes = capacity_ * Index(sizeof(double));
    if (bytes > kMaxKept) {
      kernels::free_storage(p_);
      p_ = nullptr;
      capacity_ = 0;
      return;
    }
#if defined(__linux__) && defined(MADV_FREE)
    // whole pages inside the buffer only (small buffers: none)
    constexpr std::uintptr_t kPage = 4096;
    const auto lo = (reinterpret_cast<std::uintptr_t>(p_) + kPage - 1) / kPage * kPage;
    const auto hi = (reinterpret_cast<std::uintptr_t>(p_) + std::uintptr_t(bytes)) / kPage * kPage;
    if (hi > lo + 256 * kPage) madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_FREE);
#endif
  }

 private:
  double* p_ = nullptr;
  Index capacity_ = 0;
};

// The calling thread's workspace while a solve holds it (parked on exit,
// also when the solve throws).
class WorkspaceLease {
 public:
  explicit WorkspaceLease(Index count) : band_(workspace().acquire(count)) {}
  ~WorkspaceLease() { workspace().park(); }
  WorkspaceLease(const WorkspaceLease&) = delete;
  WorkspaceLease& operator=(const WorkspaceLease&) = delete;
  double* band() const { return band_; }

 private:
  static BandWorkspace& workspace() {
    thread_local BandWorkspace w;
    return w;
  }
  double* band_;
};

// x_hat of eq. 24; the factor is released on return.
RowMatrixXd solve_system(const char* function, const DeltaWindows& windows,
                         const detail::GaussianView& g) {
  RowMatrixXd x;
  try {
    {
      const WorkspaceLease lease(band_doubles(function, windows, g));
      assemble_and_factor(function, windows, g, lease.band(), x);
      const Index b = 2 * windows.max_half_width();
      const kernels::RawBand raw{lease.band(), g.frames + b, g.dim, b};
      kernels::dispatch(g.dim, b, BackSubstitute{raw, x.data()});
    }
    detail::check_solution(function, g, x);
  } catch (...) {
    // means checked in the solve: a non-finite one is reported first, as
    // when they are checked before it
    if (!g.means_checked) detail::check_mean_rows(function, g, 0, g.frames);
    throw;
  }
  return x;
}

}  // namespace

TrajectorySystem::TrajectorySystem(const char* function, const DeltaWindows& windows,
                                   const detail::GaussianView& g, const Conditions* conditions) {
  const Index m = g.dim, T = g.frames + 2 * windows.max_half_width();
  band_doubles(function, windows, g);  // the size checks, before any allocation
  BlockBandedMatrix band;
  if (conditions == nullptr || conditions->empty()) {
    band = BlockBandedMatrix(T, m, 2 * windows.max_half_width(), false);
    assemble_and_factor(function, windows, g, band.data(), mean_);
    chol_ = BlockBandedCholesky::from_factor(std::move(band));
    chol_.back_substitute_in_place(mean_.data());
    detail::check_solution(function, g, mean_);
    return;
  }
  ConditionPlan plan(function, windows, *conditions, T, m);
  band = BlockBandedMatrix(T, m, 2 * windows.max_half_width(), false);
  assemble_and_factor(function, windows, g, band.data(), mean_, &plan);
  chol_ = BlockBandedCholesky::from_factor(std::move(band));
  chol_.back_substitute_in_place(mean_.data());
  const std::vector<std::pair<Index, double>> fixed = plan.fixed_entries();
  fixed_.reserve(fixed.size());
  for (const auto& [f, v] : fixed) {
    fixed_.push_back(f);
    mean_.data()[f] = v;  // exact, not 1 +- eps times
  }
  turns_ = plan.turns();
  to_world(mean_.data());
  // Equalities on windows with several coefficients: the KKT correction. The
  // rows keep their entries at fixed positions: G is zero there.
  const std::vector<Conditions::Equality>& eqs = plan.kkt();
  const Index r = static_cast<Index>(eqs.size());
  if (r > 0) {
    Eigen::VectorXd d(r);
    kkt_rows_.resize(static_cast<size_t>(r));
    kkt_g_ = RowMatrixXd::Zero(T * m, r);
    RowMatrixXd e(T, m);
    for (Index n = 0; n < r; ++n) {
      const Conditions::Equality& q = eqs[static_cast<size_t>(n)];
      const Index L = windows.half_width(q.window);
      for (Index tau = -L; tau <= L; ++tau) {
        const double c = windows.coefficient(q.window, tau);
        if (c != 0.0)
          kkt_rows_[static_cast<size_t>(n)].push_back({(q.position + tau) * m + q.coordinate, c});
      }
      const double v = q.value;
      d[n] = v;
      e.setZero();
      for (const auto& [flat, c] : kkt_rows_[static_cast<size_t>(n)]) e.data()[flat] = c;
      to_turned(e.data());
      for (Index f : fixed_) e.data()[f] = 0.0;
      // L z = e from the row's first position on (e is zero before it)
      const Index first = std::max<Index>(0, q.position - L);
      BlockBandedCholesky::forward_rows(chol_.factor(), first, T, e.data());
      chol_.back_substitute_in_place(e.data());
      for (Index f : fixed_) e.data()[f] = 0.0;
      to_world(e.data());
      for (Index i = 0; i < T * m; ++i) kkt_g_(i, n) = e.data()[i];
    }
    Eigen::MatrixXd M(r, r);
    for (Index a = 0; a < r; ++a)
      for (Index c = 0; c < r; ++c) {
        double v = 0.0;
        for (const auto& [flat, coef] : kkt_rows_[static_cast<size_t>(a)])
          v += coef * kkt_g_(flat, c);
        M(a, c) = v;
      }
    M = 0.5 * (M + M.transpose());
    Eigen::LLT<Eigen::MatrixXd> llt(M);
    bool ok = llt.info() == Eigen::Success;
    const double scale = r > 0 ? M.diagonal().cwiseAbs().maxCoeff() : 0.0;
    if (ok)
      for (Index a = 0; a < r; ++a) {
        const double l = llt.matrixL()(a, a);
        ok = ok && l * l > 1e-10 * scale;
      }
    RPDHMM_CHECK_ARG(ok, function, "conditions",
                     "independent equalities (no equality on a window whose positions the "
                     "others already fix)",
                     r << " equalities on windows other than the static one that are not "
                          "independent of each other and of the fixed positions");
    kkt_l_ = llt.matrixL();
    Eigen::VectorXd resid(r);
    for (Index a = 0; a < r; ++a) {
      double v = 0.0;
      for (const auto& [flat, coef] : kkt_rows_[static_cast<size_t>(a)])
        v += coef * mean_.data()[flat];
      resid[a] = d[a] - v;
    }
    multipliers_ = llt.solve(resid);
    Eigen::Map<Eigen::VectorXd>(mean_.data(), T * m) += kkt_g_ * multipliers_;
  }
  detail::check_solution(function, g, mean_);
}

TrajectorySystem::TrajectorySystem(const DeltaWindows& windows, const MatrixCRef& means,
                                   const MatrixCRef& precisions, PrecisionForm form)
    : TrajectorySystem("mlpg", windows,
                       detail::check_gaussians("mlpg", windows, means, precisions, form, nullptr),
                       nullptr) {}

TrajectorySystem::TrajectorySystem(const DeltaWindows& windows, const MatrixCRef& means,
                                   const MatrixCRef& precisions, PrecisionForm form,
                                   const Conditions& conditions)
    : TrajectorySystem("mlpg", windows,
                       detail::check_gaussians("mlpg", windows, means, precisions, form, nullptr),
                       &conditions) {}

TrajectorySystem::TrajectorySystem(const DeltaWindows& windows, const MatrixCRef& state_means,
                                   const MatrixCRef& state_precisions, PrecisionForm form,
                                   const IndexVectorCRef& state_index)
    : TrajectorySystem("mlpg_states", windows,
                       detail::check_gaussians("mlpg_states", windows, state_means,
                                               state_precisions, form, &state_index),
                       nullptr) {}

TrajectorySystem::TrajectorySystem(const DeltaWindows& windows, const MatrixCRef& state_means,
                                   const MatrixCRef& state_precisions, PrecisionForm form,
                                   const IndexVectorCRef& state_index,
                                   const Conditions& conditions)
    : TrajectorySystem("mlpg_states", windows,
                       detail::check_gaussians("mlpg_states", windows, state_means,
                                               state_precisions, form, &state_index),
                       &conditions) {}

void TrajectorySystem::to_world(double* x) const {
  const Index m = dim();
  for (const auto& [t, q] : turns_) {
    Eigen::Map<Eigen::VectorXd> v(x + t * m, m);
    v = (q * v).eval();
  }
}

void TrajectorySystem::to_turned(double* x) const {
  const Index m = dim();
  for (const auto& [t, q] : turns_) {
    Eigen::Map<Eigen::VectorXd> v(x + t * m, m);
    v = (q.transpose() * v).eval();
  }
}

RowMatrixXd TrajectorySystem::covariance_blocks() const {
  RowMatrixXd blocks = chol_.inverse_diagonal_blocks();
  const Index m = dim();
  for (Index f : fixed_) {  // a fixed entry has no variance and no covariance
    const Index t = f / m, i = f % m;
    blocks.row(t * m + i).setZero();
    blocks.block(t * m, i, m, 1).setZero();
  }
  for (const auto& [t, q] : turns_)  // Cov x_t = Q Cov y_t Q^T
    blocks.middleRows(t * m, m) = q * blocks.middleRows(t * m, m) * q.transpose();
  if (kkt_g_.cols() > 0) {  // minus G_t M^-1 G_t^T
    for (Index t = 0; t < num_positions(); ++t) {
      const Eigen::MatrixXd y =
          kkt_l_.triangularView<Eigen::Lower>().solve(kkt_g_.middleRows(t * m, m).transpose());
      blocks.middleRows(t * m, m) -= y.transpose() * y;
    }
  }
  const Index bad = detail::first_non_finite(blocks);
  RPDHMM_CHECK_ARG(bad < 0, "covariance_blocks", "precisions",
                   "precisions whose inverse (W^T P W)^-1 stays within the range of a double",
                   "a covariance that overflows to inf or NaN at position "
                       << (bad < 0 ? 0 : bad / std::max<Index>(dim(), 1)));
  return blocks;
}

RowMatrixXd TrajectorySystem::sample(Index n, std::uint64_t seed) const {
  RPDHMM_CHECK_ARG(n >= 0, "sample", "n", "a number of draws >= 0", n);
  const Index T = num_positions(), m = dim();
  // n * T * m doubles, and their bytes, must be countable before they are allocated.
  constexpr Index kMaxDoubles = std::numeric_limits<Index>::max() / Index(sizeof(double));
  const Index size = detail::checked_product("sample", "n", {n, T, m});
  RPDHMM_CHECK_ARG(size <= kMaxDoubles, "sample", "n",
                   "at most " << kMaxDoubles << " doubles in all (n T m)",
                   n << " draws of " << T << " x " << m);
  if (T == 0) return RowMatrixXd(0, m);  // an empty system: every draw is empty
  RowMatrixXd out(n * T, m);
  std::mt19937_64 gen(seed);
  double* z = out.data();
  constexpr double kTwoPi = 6.283185307179586476925286766559;
  for (Index i = 0; i < size; i += 2) {
    const double r = std::sqrt(-2.0 * std::log(uniform_open(gen)));
    const double theta = kTwoPi * uniform_open(gen);
    z[i] = r * std::cos(theta);
    if (i + 1 < size) z[i + 1] = r * std::sin(theta);
  }
  for (Index k = 0; k < n; ++k) {
    double* draw = out.data() + k * T * m;
    chol_.color_in_place(draw);
    for (Index f : fixed_) draw[f] = 0.0;
    to_world(draw);
    if (kkt_g_.cols() > 0) {  // condition the draw on C x = C x_hat (Matheron's rule)
      const Index r = kkt_g_.cols();
      Eigen::VectorXd c(r);
      for (Index a = 0; a < r; ++a) {
        double v = 0.0;
        for (const auto& [flat, coef] : kkt_rows_[static_cast<size_t>(a)]) v += coef * draw[flat];
        c[a] = -v;
      }
      const Eigen::VectorXd lambda =
          kkt_l_.transpose().triangularView<Eigen::Upper>().solve(
              kkt_l_.triangularView<Eigen::Lower>().solve(c));
      Eigen::Map<Eigen::VectorXd>(draw, T * m) += kkt_g_ * lambda;
    }
    out.middleRows(k * T, T) += mean_;
  }
  const Index bad = detail::first_non_finite(out);
  RPDHMM_CHECK_ARG(bad < 0, "sample", "precisions",
                   "precisions whose inverse (W^T P W)^-1 keeps the draws within the range of "
                   "a double",
                   "a draw that overflows to inf or NaN in draw " << (bad < 0 ? 0 : bad / T));
  return out;
}

RowMatrixXd mlpg(const DeltaWindows& windows, const MatrixCRef& means, const MatrixCRef& precisions,
                 PrecisionForm form) {
  // the blocks are checked frame by frame in the solve's one pass over them
  return solve_system("mlpg", windows,
                      detail::check_gaussians("mlpg", windows, means, precisions, form, nullptr,
                                              /*defer_blocks=*/true));
}

RowMatrixXd mlpg_states(const DeltaWindows& windows, const MatrixCRef& state_means,
                        const MatrixCRef& state_precisions, PrecisionForm form,
                        const IndexVectorCRef& state_index) {
  return solve_system("mlpg_states", windows,
                      detail::check_gaussians("mlpg_states", windows, state_means, state_precisions,
                                              form, &state_index));
}

}  // namespace rpdhmm
