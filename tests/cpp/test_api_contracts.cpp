// The exported C++ API's argument contracts: every public function of
// cpp/include/rpdhmm/*.hpp, driven with wrong shapes, sizes, indices, enum
// values and counts whose products overflow, must throw std::invalid_argument
// with the library's message "rpdhmm.<function>: argument '<name>': expected
// ..., got ..." (check.hpp) and never read or write out of bounds, abort or
// crash. scripts/sanitize.sh runs this file under ASan and UBSan, where a
// read past an array fails the test even when it happens to return.
//
// One test per header area; each function appears in at least one case, in
// the order of its header.
#include "test_support.hpp"
#include "rpdhmm/banded.hpp"
#include "rpdhmm/check.hpp"
#include "rpdhmm/delta.hpp"
#include "rpdhmm/frames.hpp"
#include "rpdhmm/generator.hpp"
#include "rpdhmm/hmm.hpp"
#include "rpdhmm/rpdhmm.hpp"
#ifdef RPDHMM_TEST_CHOLMOD
#include "rpdhmm/cholmod_generator.hpp"
#endif

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <typeinfo>
#include <vector>

using rpdhmm::Anchoring;
using rpdhmm::BlockBandedCholesky;
using rpdhmm::BlockBandedMatrix;
using rpdhmm::CovarianceType;
using rpdhmm::DeltaWindows;
using rpdhmm::EmOptions;
using rpdhmm::ForwardAlgorithm;
using rpdhmm::Frame;
using rpdhmm::FrameType;
using rpdhmm::HmmParams;
using rpdhmm::Index;
using rpdhmm::IndexVector;
using rpdhmm::PrecisionForm;
using rpdhmm::RowMatrixXd;
using rpdhmm::RowMatrixXi;
using rpdhmm::StartPin;
using rpdhmm::TrajectorySystem;
using rpdhmm::VectorXd;

namespace {

using rpdhmm_test::random_matrix;

constexpr Index kMax = std::numeric_limits<Index>::max();
const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

// Success when `f` throws std::invalid_argument whose message starts with
// "rpdhmm.<function>: argument '<argument>': expected " and says what came.
::testing::AssertionResult Refused(const std::function<void()>& f, const std::string& function,
                                   const std::string& argument) {
  std::string msg;
  try {
    f();
  } catch (const std::invalid_argument& e) {
    msg = e.what();
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure()
           << "threw " << typeid(e).name() << " instead of std::invalid_argument: " << e.what();
  }
  if (msg.empty()) return ::testing::AssertionFailure() << "no exception";
  const std::string head = "rpdhmm." + function + ": argument '" + argument + "': expected ";
  if (msg.rfind(head, 0) != 0 || msg.find(", got ") == std::string::npos)
    return ::testing::AssertionFailure() << "message \"" << msg << "\" does not start with \""
                                         << head << "\" or lacks \", got \"";
  return ::testing::AssertionSuccess() << msg;
}

#define EXPECT_REFUSED(statement, function, argument) \
  EXPECT_TRUE(Refused([&] { (void)(statement); }, function, argument))

VectorXd vec(std::initializer_list<double> v) {
  VectorXd out(static_cast<Index>(v.size()));
  Index i = 0;
  for (double x : v) out(i++) = x;
  return out;
}

const VectorXd kNone;

RowMatrixXd identity_stack(Index count, Index d) {
  RowMatrixXd s(count * d, d);
  for (Index i = 0; i < count; ++i) s.middleRows(i * d, d).setIdentity();
  return s;
}

// A valid left-to-right model: N states of dimension D.
HmmParams model(Index N, Index D, CovarianceType type = CovarianceType::kFull) {
  HmmParams p;
  p.covariance_type = type;
  std::mt19937 gen(7);
  p.means = random_matrix(gen, N, D);
  p.covars = type == CovarianceType::kFull ? identity_stack(N, D) : RowMatrixXd::Ones(N, D);
  p.transitions.setZero(N, 3);
  for (Index i = 0; i + 1 < N; ++i) p.transitions.row(i) << 0.5, 0.5, 0.0;
  p.transitions(N - 1, 0) = 1.0;
  return p;
}

IndexVector lengths(std::initializer_list<Index> v) {
  IndexVector out(static_cast<Index>(v.size()));
  Index i = 0;
  for (Index x : v) out(i++) = x;
  return out;
}

// Per-frame Gaussians for the standard windows: F frames of dimension m.
struct FrameInput {
  RowMatrixXd means, full, diag;
};
FrameInput frame_input(Index F, Index m) {
  std::mt19937 gen(3);
  return {random_matrix(gen, F, 3 * m), identity_stack(F, 3 * m), RowMatrixXd::Ones(F, 3 * m)};
}

}  // namespace

// --- check.hpp and fwd.hpp --------------------------------------------------------

TEST(ApiContracts, CheckHelpers) {
  EXPECT_STREQ(rpdhmm::version(), rpdhmm::version());
  EXPECT_EQ(rpdhmm::detail::checked_product("f", "a", {}), 1);
  EXPECT_EQ(rpdhmm::detail::checked_product("f", "a", {3, 4, 5}), 60);
  EXPECT_EQ(rpdhmm::detail::checked_product("f", "a", {kMax, 0}), 0);
  EXPECT_EQ(rpdhmm::detail::checked_product("f", "a", {kMax, 1}), kMax);
  EXPECT_REFUSED(rpdhmm::detail::checked_product("f", "a", {kMax, 2}), "f", "a");
  EXPECT_REFUSED(rpdhmm::detail::checked_product("f", "a", {Index{1} << 32, Index{1} << 31}),
                 "f", "a");
  EXPECT_REFUSED(rpdhmm::detail::checked_product("f", "a", {3, -1}), "f", "a");
  EXPECT_REFUSED(rpdhmm::detail::throw_invalid_argument("f", "a", "x", "y"), "f", "a");
  EXPECT_EQ(rpdhmm::detail::shape_str(2, 3), "(2, 3)");
  RowMatrixXd a = RowMatrixXd::Zero(3, 2);
  EXPECT_EQ(rpdhmm::detail::first_non_finite(a), -1);
  a(2, 1) = kNaN;
  EXPECT_EQ(rpdhmm::detail::first_non_finite(a), 2);
}

// --- delta.hpp ----------------------------------------------------------------------

TEST(ApiContracts, DeltaWindows) {
  using Windows = std::vector<std::vector<double>>;
  EXPECT_REFUSED(DeltaWindows(Windows{}), "DeltaWindows", "windows");
  EXPECT_REFUSED(DeltaWindows(Windows{{1.0}, {0.5, 0.5}}), "DeltaWindows", "windows");
  EXPECT_REFUSED(DeltaWindows(Windows{{1.0}, {}}), "DeltaWindows", "windows");
  EXPECT_REFUSED(DeltaWindows(Windows{{kInf}}), "DeltaWindows", "windows");
  const DeltaWindows w = DeltaWindows::standard();
  EXPECT_EQ(w.count(), 3);
  EXPECT_EQ(w.max_half_width(), 1);
  for (Index k : {Index{-1}, Index{3}, kMax, -kMax - 1}) {
    EXPECT_REFUSED(w.window(k), "DeltaWindows.window", "k");
    EXPECT_REFUSED(w.half_width(k), "DeltaWindows.window", "k");
    EXPECT_REFUSED(w.coefficient(k, 0), "DeltaWindows.window", "k");
  }
  EXPECT_EQ(w.coefficient(1, kMax), 0.0);
  EXPECT_EQ(w.coefficient(1, -kMax - 1), 0.0);
  EXPECT_EQ(w.num_feature_frames(0), -2);
  EXPECT_EQ(w.num_feature_frames(kMax), kMax - 2);
  EXPECT_REFUSED(w.num_feature_frames(-1), "num_feature_frames", "T");
  EXPECT_REFUSED(w.num_feature_frames(-kMax - 1), "num_feature_frames", "T");

  EXPECT_REFUSED(w.features(RowMatrixXd(10, 0)), "features", "x");
  EXPECT_REFUSED(w.features(RowMatrixXd(0, 2)), "features", "x");
  EXPECT_REFUSED(w.features(RowMatrixXd::Zero(2, 2)), "features", "x");
  RowMatrixXd x = RowMatrixXd::Zero(5, 2);
  x(3, 1) = kNaN;
  EXPECT_REFUSED(w.features(x), "features", "x");

  EXPECT_REFUSED(w.transpose_apply(RowMatrixXd(4, 0)), "transpose_apply", "g");
  EXPECT_REFUSED(w.transpose_apply(RowMatrixXd::Zero(4, 5)), "transpose_apply", "g");
  EXPECT_REFUSED(w.transpose_apply(RowMatrixXd(0, 6)), "transpose_apply", "g");
  RowMatrixXd g = RowMatrixXd::Zero(4, 6);
  g(1, 2) = kInf;
  EXPECT_REFUSED(w.transpose_apply(g), "transpose_apply", "g");
}

// --- banded.hpp ---------------------------------------------------------------------

TEST(ApiContracts, BlockBandedMatrix) {
  const char* fn = "BlockBandedMatrix";
  EXPECT_REFUSED(BlockBandedMatrix(-1, 2, 1), fn, "blocks");
  EXPECT_REFUSED(BlockBandedMatrix(3, 0, 1), fn, "block_size");
  EXPECT_REFUSED(BlockBandedMatrix(3, -2, 1), fn, "block_size");
  EXPECT_REFUSED(BlockBandedMatrix(3, 2, -1), fn, "bandwidth");
  EXPECT_REFUSED(BlockBandedMatrix(3, 2, kMax), fn, "bandwidth");
  // n (b + 1) m^2 overflows, or the band's bytes do.
  EXPECT_REFUSED(BlockBandedMatrix(Index{1} << 40, Index{1} << 12, 2, false), fn, "blocks");
  EXPECT_REFUSED(BlockBandedMatrix(kMax, 1, 0, false), fn, "blocks");
  EXPECT_REFUSED(BlockBandedMatrix(Index{1} << 61, 1, 0, false), fn, "blocks");

  BlockBandedMatrix a(4, 2, 1);
  EXPECT_EQ(a.blocks(), 4);
  EXPECT_EQ(a.block_size(), 2);
  EXPECT_EQ(a.bandwidth(), 1);
  const BlockBandedMatrix& ca = a;
  for (auto [i, d] : std::vector<std::pair<Index, Index>>{{-1, 0}, {4, 0}, {kMax, 0}}) {
    EXPECT_REFUSED(a.block(i, d), "BlockBandedMatrix.block", "i");
    EXPECT_REFUSED(ca.block(i, d), "BlockBandedMatrix.block", "i");
    EXPECT_REFUSED(a.block_view(i, d), "BlockBandedMatrix.block", "i");
    EXPECT_REFUSED(ca.block_view(i, d), "BlockBandedMatrix.block", "i");
  }
  for (Index d : {Index{-1}, Index{2}, kMax}) {
    EXPECT_REFUSED(a.block(3, d), "BlockBandedMatrix.block", "d");
    EXPECT_REFUSED(ca.block_view(0, d), "BlockBandedMatrix.block", "d");
  }
  EXPECT_EQ(a.block(3, 1), a.data() + (3 * 2 + 1) * 4);
  EXPECT_EQ(ca.block_view(2, 0).rows(), 2);

  // Copies of empty and filled matrices.
  const BlockBandedMatrix empty;
  const BlockBandedMatrix empty_copy(empty);
  EXPECT_EQ(empty_copy.blocks(), 0);
  EXPECT_EQ(empty.to_dense().size(), 0);
  BlockBandedMatrix b = a;
  b = empty;
  EXPECT_EQ(b.blocks(), 0);
  // A moved-from matrix is empty: its blocks are refused, not read from freed storage.
  BlockBandedMatrix c = a;
  BlockBandedMatrix d = std::move(c);
  EXPECT_EQ(d.blocks(), 4);
  EXPECT_EQ(c.blocks(), 0);  // NOLINT(bugprone-use-after-move): the documented state
  EXPECT_REFUSED(c.block(0, 0), "BlockBandedMatrix.block", "i");
  c = std::move(d);
  EXPECT_EQ(c.blocks(), 4);
  EXPECT_EQ(d.blocks(), 0);  // NOLINT(bugprone-use-after-move)

  const char* fd = "BlockBandedMatrix.from_dense";
  const RowMatrixXd I = RowMatrixXd::Identity(6, 6);
  EXPECT_REFUSED(BlockBandedMatrix::from_dense(I, 0, 1), fd, "block_size");
  EXPECT_REFUSED(BlockBandedMatrix::from_dense(I, -3, 1), fd, "block_size");
  EXPECT_REFUSED(BlockBandedMatrix::from_dense(I, 2, -1), fd, "bandwidth");
  EXPECT_REFUSED(BlockBandedMatrix::from_dense(I, 4, 1), fd, "a");
  EXPECT_REFUSED(BlockBandedMatrix::from_dense(RowMatrixXd::Zero(6, 2), 2, 1), fd, "a");
  EXPECT_REFUSED(BlockBandedMatrix::from_dense(RowMatrixXd::Zero(2, 6), 2, 1), fd, "a");
  EXPECT_EQ(BlockBandedMatrix::from_dense(I, 2, 5).to_dense(), I);  // b beyond n - 1 is fine
}

TEST(ApiContracts, BlockBandedCholesky) {
  const RowMatrixXd A = 4.0 * RowMatrixXd::Identity(6, 6);
  for (double tol : {kNaN, -1.0, kInf}) {
    EXPECT_REFUSED(BlockBandedCholesky(BlockBandedMatrix::from_dense(A, 2, 1), tol),
                   "BlockBandedCholesky", "tolerance");
    BlockBandedMatrix band = BlockBandedMatrix::from_dense(A, 2, 1);
    EXPECT_REFUSED(BlockBandedCholesky::factor_rows(band, 0, 3, tol),
                   "BlockBandedCholesky.factor_rows", "tolerance");
  }
  BlockBandedMatrix band = BlockBandedMatrix::from_dense(A, 2, 1);
  const char* fr = "BlockBandedCholesky.factor_rows";
  for (auto [begin, end] : std::vector<std::pair<Index, Index>>{
           {-1, 2}, {0, 4}, {2, 1}, {0, kMax}, {kMax, kMax}, {-kMax - 1, 0}})
    EXPECT_REFUSED(BlockBandedCholesky::factor_rows(band, begin, end), fr, "begin");
  EXPECT_EQ(BlockBandedCholesky::factor_rows(band, 0, 0), -1);
  EXPECT_EQ(BlockBandedCholesky::factor_rows(band, 0, 3), -1);

  const char* fw = "BlockBandedCholesky.forward_rows";
  std::vector<double> r(6, 1.0);
  EXPECT_REFUSED(BlockBandedCholesky::forward_rows(band, 0, 4, r.data()), fw, "begin");
  EXPECT_REFUSED(BlockBandedCholesky::forward_rows(band, -1, 3, r.data()), fw, "begin");
  EXPECT_REFUSED(BlockBandedCholesky::forward_rows(band, 0, 3, nullptr), fw, "r");
  BlockBandedCholesky::forward_rows(band, 1, 1, nullptr);  // an empty range reads nothing

  const BlockBandedCholesky chol = BlockBandedCholesky::from_factor(std::move(band));
  EXPECT_EQ(chol.info(), -1);
  EXPECT_EQ(chol.factor().blocks(), 3);
  EXPECT_REFUSED(chol.solve_in_place(nullptr), "BlockBandedCholesky.solve_in_place", "r");
  EXPECT_REFUSED(chol.back_substitute_in_place(nullptr),
                 "BlockBandedCholesky.back_substitute_in_place", "r");
  EXPECT_REFUSED(chol.color_in_place(nullptr), "BlockBandedCholesky.color_in_place", "r");
  chol.solve_in_place(r.data());
  EXPECT_DOUBLE_EQ(r[0], 0.25);

  // A factorisation that failed (row 1 is not positive definite) cannot be used.
  RowMatrixXd B = RowMatrixXd::Identity(3, 3);
  B(1, 1) = -1.0;
  const BlockBandedCholesky failed(BlockBandedMatrix::from_dense(B, 1, 1));
  EXPECT_EQ(failed.info(), 1);
  std::vector<double> z(3, 1.0);
  EXPECT_REFUSED(failed.solve_in_place(z.data()), "BlockBandedCholesky.solve_in_place", "this");
  EXPECT_REFUSED(failed.back_substitute_in_place(z.data()),
                 "BlockBandedCholesky.back_substitute_in_place", "this");
  EXPECT_REFUSED(failed.color_in_place(z.data()), "BlockBandedCholesky.color_in_place", "this");
  EXPECT_REFUSED(failed.inverse_diagonal_blocks(), "BlockBandedCholesky.inverse_diagonal_blocks",
                 "this");
  EXPECT_REFUSED(failed.lower_dense(), "BlockBandedCholesky.lower_dense", "this");
  EXPECT_REFUSED(failed.diagonal_blocks(), "BlockBandedCholesky.diagonal_blocks", "this");

  // The empty factor: every operation is a no-op on a null buffer.
  const BlockBandedCholesky none;
  none.solve_in_place(nullptr);
  none.back_substitute_in_place(nullptr);
  none.color_in_place(nullptr);
  EXPECT_EQ(none.inverse_diagonal_blocks().size(), 0);
  EXPECT_EQ(none.lower_dense().size(), 0);
  EXPECT_EQ(none.diagonal_blocks().size(), 0);
}

// --- generator.hpp ------------------------------------------------------------------

TEST(ApiContracts, GeneratorPerFrame) {
  const DeltaWindows w = DeltaWindows::standard();
  const FrameInput in = frame_input(10, 2);
  const PrecisionForm full = PrecisionForm::kFull, diag = PrecisionForm::kDiagonal;
  using Fn = std::function<void(const RowMatrixXd&, const RowMatrixXd&, PrecisionForm)>;
  const std::vector<std::pair<const char*, Fn>> entries = {
      {"mlpg", [&](const RowMatrixXd& mu, const RowMatrixXd& p,
                   PrecisionForm f) { rpdhmm::mlpg(w, mu, p, f); }},
      {"mlpg", [&](const RowMatrixXd& mu, const RowMatrixXd& p,
                   PrecisionForm f) { (void)TrajectorySystem(w, mu, p, f); }},
#ifdef RPDHMM_TEST_CHOLMOD
      {"cholmod_mlpg", [&](const RowMatrixXd& mu, const RowMatrixXd& p,
                           PrecisionForm f) { rpdhmm::cholmod_mlpg(w, mu, p, f); }},
#endif
  };
  for (const auto& [fn, call] : entries) {
    SCOPED_TRACE(fn);
    call(in.means, in.full, full);
    call(in.means, in.diag, diag);
    // Means: no frames, columns not K m, non-finite.
    EXPECT_REFUSED(call(RowMatrixXd(0, 6), RowMatrixXd(0, 6), full), fn, "means");
    EXPECT_REFUSED(call(in.means.leftCols(5), in.full, full), fn, "means");
    EXPECT_REFUSED(call(in.means.leftCols(2), in.full, full), fn, "means");
    RowMatrixXd bad = in.means;
    bad(4, 4) = kNaN;
    EXPECT_REFUSED(call(bad, in.full, full), fn, "means");
    // Precisions: one block too few or too many (the out-of-bounds read of
    // the issue), blocks of the wrong size, diagonal of the wrong shape.
    EXPECT_REFUSED(call(in.means, in.full.topRows(9 * 6), full), fn, "precisions");
    EXPECT_REFUSED(call(in.means, identity_stack(11, 6), full), fn, "precisions");
    EXPECT_REFUSED(call(in.means, identity_stack(10, 5), full), fn, "precisions");
    EXPECT_REFUSED(call(in.means, in.diag.topRows(9), diag), fn, "precisions");
    EXPECT_REFUSED(call(in.means, in.full, diag), fn, "precisions");
    EXPECT_REFUSED(call(in.means, in.diag, full), fn, "precisions");
    RowMatrixXd p = in.full;
    p(7, 2) = 0.5;  // asymmetric: (1, 2) of block 1
    EXPECT_REFUSED(call(in.means, p, full), fn, "precisions");
    p = in.full;
    p(6, 0) = kInf;
    EXPECT_REFUSED(call(in.means, p, full), fn, "precisions");
    EXPECT_REFUSED(call(in.means, -in.full, full), fn, "precisions");
    EXPECT_REFUSED(call(in.means, -in.diag, diag), fn, "precisions");
    // A PrecisionForm that is neither value.
    EXPECT_REFUSED(call(in.means, in.full, static_cast<PrecisionForm>(7)), fn, "form");
  }
}

TEST(ApiContracts, GeneratorStateIndexed) {
  const DeltaWindows w = DeltaWindows::standard();
  const FrameInput in = frame_input(3, 2);
  const PrecisionForm full = PrecisionForm::kFull;
  IndexVector q(8);
  q << 0, 0, 1, 1, 1, 2, 2, 2;
  using Fn = std::function<void(const RowMatrixXd&, const RowMatrixXd&, PrecisionForm,
                                const IndexVector&)>;
  const std::vector<std::pair<const char*, Fn>> entries = {
      {"mlpg_states", [&](const RowMatrixXd& mu, const RowMatrixXd& p, PrecisionForm f,
                          const IndexVector& s) { rpdhmm::mlpg_states(w, mu, p, f, s); }},
      {"mlpg_states", [&](const RowMatrixXd& mu, const RowMatrixXd& p, PrecisionForm f,
                          const IndexVector& s) { (void)TrajectorySystem(w, mu, p, f, s); }},
#ifdef RPDHMM_TEST_CHOLMOD
      {"cholmod_mlpg_states",
       [&](const RowMatrixXd& mu, const RowMatrixXd& p, PrecisionForm f, const IndexVector& s) {
         rpdhmm::cholmod_mlpg_states(w, mu, p, f, s);
       }},
#endif
  };
  for (const auto& [fn, call] : entries) {
    SCOPED_TRACE(fn);
    call(in.means, in.full, full, q);
    EXPECT_REFUSED(call(in.means, in.full.topRows(12), full, q), fn, "state_precisions");
    EXPECT_REFUSED(call(in.means, identity_stack(4, 6), full, q), fn, "state_precisions");
    EXPECT_REFUSED(call(in.means.topRows(0), in.full.topRows(0), full, q), fn, "state_means");
    EXPECT_REFUSED(call(in.means.leftCols(4), in.full, full, q), fn, "state_means");
    EXPECT_REFUSED(call(in.means, in.full, full, IndexVector(0)), fn, "state_index");
    for (Index bad : {Index{-1}, Index{3}, kMax, -kMax - 1}) {
      IndexVector qb = q;
      qb(5) = bad;
      EXPECT_REFUSED(call(in.means, in.full, full, qb), fn, "state_index");
    }
    EXPECT_REFUSED(call(in.means, in.diag, static_cast<PrecisionForm>(-1), q), fn, "form");
  }
}

TEST(ApiContracts, TrajectorySystemSampleCountsAreChecked) {
  const DeltaWindows w = DeltaWindows::standard();
  const FrameInput in = frame_input(10, 2);
  const TrajectorySystem s(w, in.means, in.full, PrecisionForm::kFull);
  EXPECT_EQ(s.num_positions(), 12);
  EXPECT_EQ(s.dim(), 2);
  EXPECT_EQ(s.mean().rows(), 12);
  EXPECT_EQ(s.covariance_blocks().rows(), 24);
  EXPECT_EQ(s.cholesky().info(), -1);
  EXPECT_EQ(s.sample(0, 1).rows(), 0);
  EXPECT_EQ(s.sample(2, 1).rows(), 24);
  EXPECT_REFUSED(s.sample(-1, 0), "sample", "n");
  EXPECT_REFUSED(s.sample(-kMax - 1, 0), "sample", "n");
  // n * T * m overflows: 2^63 - 1 draws segfaulted before the check.
  EXPECT_REFUSED(s.sample(kMax, 0), "sample", "n");
  EXPECT_REFUSED(s.sample(kMax / 12 + 1, 0), "sample", "n");
  EXPECT_REFUSED(s.sample(Index{1} << 62, 0), "sample", "n");
  // The empty system: any number of draws is empty, at once.
  const TrajectorySystem empty;
  EXPECT_EQ(empty.num_positions(), 0);
  EXPECT_EQ(empty.sample(kMax, 0).size(), 0);
  EXPECT_EQ(empty.covariance_blocks().size(), 0);
}

// Found by tests/cpp/test_fuzz.cpp: a covariance just below the double's
// maximum overflowed to inf in covariance_blocks() and was returned.
TEST(ApiContracts, TrajectoryCovarianceBeyondTheDoubleRangeIsRefused) {
  const DeltaWindows w(std::vector<std::vector<double>>{{1.0}});
  const TrajectorySystem s(w, RowMatrixXd::Zero(1, 1), RowMatrixXd::Constant(1, 1, 6e-309),
                           PrecisionForm::kDiagonal);
  EXPECT_EQ(s.mean()(0, 0), 0.0);
  EXPECT_REFUSED(s.covariance_blocks(), "covariance_blocks", "precisions");
  EXPECT_TRUE(s.sample(3, 1).allFinite());
  const TrajectorySystem fine(w, RowMatrixXd::Zero(1, 1), RowMatrixXd::Constant(1, 1, 1e-300),
                              PrecisionForm::kDiagonal);
  EXPECT_DOUBLE_EQ(fine.covariance_blocks()(0, 0), 1e300);
}

TEST(ApiContracts, GeneratorDetail) {
  const DeltaWindows w = DeltaWindows::standard();
  const FrameInput in = frame_input(4, 2);
  const rpdhmm::detail::GaussianView g = rpdhmm::detail::check_gaussians(
      "f", w, in.means, in.full, PrecisionForm::kFull, nullptr);
  EXPECT_EQ(g.frames, 4);
  EXPECT_EQ(g.source(3), 3);
  EXPECT_EQ(g.mean(1), in.means.data() + 6);
  EXPECT_EQ(g.precision_row(1, 2), in.full.data() + 8 * 6);
  EXPECT_REFUSED(rpdhmm::detail::check_gaussians("f", w, in.means, in.full,
                                                 static_cast<PrecisionForm>(2), nullptr),
                 "f", "form");
  EXPECT_REFUSED(rpdhmm::detail::throw_singular("f", g, 3), "f", "precisions");
  RowMatrixXd x = RowMatrixXd::Zero(6, 2);
  rpdhmm::detail::check_solution("f", g, x);
  x(5, 1) = kInf;
  EXPECT_REFUSED(rpdhmm::detail::check_solution("f", g, x), "f", "means");
}

// --- hmm.hpp ------------------------------------------------------------------------

TEST(ApiContracts, MinSequenceLength) {
  EXPECT_EQ(rpdhmm::min_sequence_length(1, false, true), 1);
  EXPECT_EQ(rpdhmm::min_sequence_length(kMax, false, true), kMax);
  EXPECT_EQ(rpdhmm::min_sequence_length(kMax, true, true), 1 + kMax / 2);
  for (Index n : {Index{0}, Index{-1}, -kMax - 1})
    EXPECT_REFUSED(rpdhmm::min_sequence_length(n, false, true), "min_sequence_length", "n_states");
}

// Every function that takes an HmmParams, with the shapes of the issue: 5
// means against 4 covariances, 4 means against 1, 3 or 5 covariance blocks,
// 0 states, 0 features, wrong transitions, an invalid covariance type.
TEST(ApiContracts, HmmParamsShapesAreCheckedEverywhere) {
  std::mt19937 gen(5);
  const RowMatrixXd X = random_matrix(gen, 20, 6);
  const IndexVector len = lengths({10, 10});
  const VectorXd v = VectorXd::Ones(6);
  EmOptions o;
  o.n_iter = 2;
  using Fn = std::function<void(const HmmParams&)>;
  const std::vector<std::pair<const char*, Fn>> entries = {
      {"check_params", [&](const HmmParams& p) { rpdhmm::check_params(p, "check_params"); }},
      {"log_likelihoods", [&](const HmmParams& p) { rpdhmm::log_likelihoods(p, X, len); }},
      {"log_likelihoods",
       [&](const HmmParams& p) { rpdhmm::log_likelihoods(p, X, len, 2, ForwardAlgorithm::kLog); }},
      {"posteriors", [&](const HmmParams& p) { rpdhmm::posteriors(p, X, len); }},
      {"viterbi", [&](const HmmParams& p) { rpdhmm::viterbi(p, X, len, 2); }},
      {"apply_covariance_floor",
       [&](const HmmParams& p) {
         HmmParams q = p;
         rpdhmm::apply_covariance_floor(q, v, 1e-3);
       }},
      {"fit_em", [&](const HmmParams& p) { rpdhmm::fit_em(p, X, len, o); }},
      {"leave_one_out", [&](const HmmParams& p) { rpdhmm::leave_one_out(p, X, len, o); }},
  };
  for (CovarianceType type : {CovarianceType::kFull, CovarianceType::kDiagonal}) {
    const bool full = type == CovarianceType::kFull;
    for (const auto& [fn, call] : entries) {
      SCOPED_TRACE(std::string(fn) + (full ? " full" : " diag"));
      const HmmParams good = model(4, 6, type);
      call(good);
      HmmParams p = model(5, 6, type);  // 5 means, 4 covariances
      p.covars = good.covars;
      EXPECT_REFUSED(call(p), fn, "covars");
      for (Index n : {1, 3, 5}) {  // 4 means, n covariances
        p = good;
        p.covars = model(n, 6, type).covars;
        EXPECT_REFUSED(call(p), fn, "covars");
      }
      p = good;
      p.covars = full ? identity_stack(4, 5) : RowMatrixXd::Ones(4, 5);
      EXPECT_REFUSED(call(p), fn, "covars");
      p = good;
      p.covars(3, 2) = kNaN;
      EXPECT_REFUSED(call(p), fn, "covars");
      p = good;  // 0 states
      p.means.resize(0, 6);
      p.covars.resize(0, 6);
      p.transitions.resize(0, 3);
      EXPECT_REFUSED(call(p), fn, "means");
      p = good;  // 0 features
      p.means.resize(4, 0);
      p.covars.resize(full ? 0 : 4, 0);
      EXPECT_REFUSED(call(p), fn, "means");
      p = good;
      p.means(2, 2) = kInf;
      EXPECT_REFUSED(call(p), fn, "means");
      p = good;
      p.covariance_type = static_cast<CovarianceType>(5);
      EXPECT_REFUSED(call(p), fn, "covariance_type");
      if (std::string(fn) != "apply_covariance_floor") {  // the floor does not read them
        p = good;
        p.transitions.resize(3, 3);
        EXPECT_REFUSED(call(p), fn, "transitions");
        p = good;
        p.transitions(0, 0) = 0.9;
        EXPECT_REFUSED(call(p), fn, "transitions");
        p = good;
        p.means = good.means.leftCols(5);
        EXPECT_REFUSED(call(p), fn, "covars");
      }
    }
  }
  EXPECT_REFUSED(rpdhmm::check_params(model(4, 6), nullptr), "check_params", "function");
}

TEST(ApiContracts, HmmSequencesAreChecked) {
  std::mt19937 gen(11);
  const HmmParams p = model(3, 2);
  const RowMatrixXd X = random_matrix(gen, 20, 2);
  using Fn = std::function<void(const RowMatrixXd&, const IndexVector&)>;
  EmOptions o;
  o.n_iter = 1;
  const std::vector<std::pair<const char*, Fn>> entries = {
      {"log_likelihoods",
       [&](const RowMatrixXd& x, const IndexVector& l) { rpdhmm::log_likelihoods(p, x, l); }},
      {"posteriors",
       [&](const RowMatrixXd& x, const IndexVector& l) { rpdhmm::posteriors(p, x, l); }},
      {"viterbi", [&](const RowMatrixXd& x, const IndexVector& l) { rpdhmm::viterbi(p, x, l); }},
      {"fit_em", [&](const RowMatrixXd& x, const IndexVector& l) { rpdhmm::fit_em(p, x, l, o); }},
      {"leave_one_out",
       [&](const RowMatrixXd& x, const IndexVector& l) { rpdhmm::leave_one_out(p, x, l, o); }},
      {"uniform_segmentation",
       [&](const RowMatrixXd& x, const IndexVector& l) {
         rpdhmm::uniform_segmentation(x, l, 3, CovarianceType::kFull, false, true, 1e-3);
       }},
  };
  for (const auto& [fn, call] : entries) {
    SCOPED_TRACE(fn);
    call(X, lengths({12, 8}));
    if (std::string(fn) != "uniform_segmentation")  // which takes X of any width
      EXPECT_REFUSED(call(X.leftCols(1), lengths({12, 8})), fn, "X");
    EXPECT_REFUSED(call(X, IndexVector(0)), fn, "lengths");
    EXPECT_REFUSED(call(X, lengths({12, 9})), fn, "lengths");
    EXPECT_REFUSED(call(X, lengths({12, 7})), fn, "lengths");
    EXPECT_REFUSED(call(X, lengths({22, -2})), fn, "lengths");
    EXPECT_REFUSED(call(X, lengths({18, 2})), fn, "lengths");  // shorter than the states
    // Sums that overflow (and would wrap around to len(X) = 20).
    EXPECT_REFUSED(call(X, lengths({Index{1} << 62, Index{1} << 62, Index{1} << 62,
                                    (Index{1} << 62) + 20})),
                   fn, "lengths");
    EXPECT_REFUSED(call(X, lengths({kMax, kMax})), fn, "lengths");
    RowMatrixXd bad = X;
    bad(13, 1) = kNaN;
    EXPECT_REFUSED(call(bad, lengths({12, 8})), fn, "X");
  }
  EXPECT_REFUSED(rpdhmm::leave_one_out(p, X, lengths({20}), o), "leave_one_out", "lengths");
}

TEST(ApiContracts, HmmOptionsAndScalars) {
  std::mt19937 gen(13);
  const HmmParams p = model(3, 2);
  const RowMatrixXd X = random_matrix(gen, 20, 2);
  const IndexVector len = lengths({10, 10});
  for (auto edit : std::vector<std::function<void(EmOptions&)>>{
           [](EmOptions& o) { o.n_iter = -1; },
           [](EmOptions& o) { o.tol = kNaN; },
           [](EmOptions& o) { o.tol = kInf; },
           [](EmOptions& o) { o.covar_floor = -1.0; },
           [](EmOptions& o) { o.covar_floor = kNaN; },
       }) {
    EmOptions o;
    edit(o);
    EXPECT_THROW(rpdhmm::fit_em(p, X, len, o), std::invalid_argument);
    EXPECT_THROW(rpdhmm::leave_one_out(p, X, len, o), std::invalid_argument);
  }
  const char* us = "uniform_segmentation";
  const CovarianceType full = CovarianceType::kFull;
  EXPECT_REFUSED(rpdhmm::uniform_segmentation(X, len, 0, full, false, true, 0.0), us, "n_states");
  EXPECT_REFUSED(rpdhmm::uniform_segmentation(X, len, -kMax - 1, full, false, true, 0.0), us,
                 "n_states");
  EXPECT_REFUSED(rpdhmm::uniform_segmentation(X, len, 11, full, false, true, 0.0), us, "lengths");
  EXPECT_REFUSED(rpdhmm::uniform_segmentation(X, len, kMax, full, false, true, 0.0), us,
                 "lengths");
  EXPECT_REFUSED(rpdhmm::uniform_segmentation(X, len, 3, static_cast<CovarianceType>(3), false,
                                              true, 0.0),
                 us, "covariance_type");
  EXPECT_REFUSED(rpdhmm::uniform_segmentation(X, len, 3, full, false, true, kNaN), us,
                 "covar_floor");
  EXPECT_REFUSED(rpdhmm::uniform_segmentation(X, len, 3, full, false, true, -1.0), us,
                 "covar_floor");
  EXPECT_REFUSED(rpdhmm::uniform_segmentation(RowMatrixXd(20, 0), len, 3, full, false, true, 0.0),
                 us, "X");

#pragma GCC diagnostic push  // average_durations is deprecated, its tests stay until it goes
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
  const char* ad = "average_durations";
  EXPECT_REFUSED(rpdhmm::average_durations(RowMatrixXi(0, 3)), ad, "durations");
  EXPECT_REFUSED(rpdhmm::average_durations(RowMatrixXi(2, 0)), ad, "durations");
  RowMatrixXi d = RowMatrixXi::Constant(2, 3, 4);
  EXPECT_EQ(rpdhmm::average_durations(d)(1), 4.0);
  d(1, 2) = -1;
  EXPECT_REFUSED(rpdhmm::average_durations(d), ad, "durations");
#pragma GCC diagnostic pop

  const char* fv = "feature_variances";
  EXPECT_REFUSED(rpdhmm::feature_variances(RowMatrixXd(0, 3)), fv, "X");
  EXPECT_REFUSED(rpdhmm::feature_variances(RowMatrixXd(3, 0)), fv, "X");
  EXPECT_REFUSED(rpdhmm::feature_variances(RowMatrixXd::Ones(4, 2)), fv, "X");
  RowMatrixXd big = X;
  big.col(1) *= 1e300;  // finite, but the variance overflows
  EXPECT_REFUSED(rpdhmm::feature_variances(big), fv, "X");
  RowMatrixXd nan = X;
  nan(0, 0) = kNaN;
  EXPECT_REFUSED(rpdhmm::feature_variances(nan), fv, "X");
}

TEST(ApiContracts, ApplyCovarianceFloor) {
  const char* fn = "apply_covariance_floor";
  for (CovarianceType type : {CovarianceType::kFull, CovarianceType::kDiagonal}) {
    HmmParams p = model(4, 6, type);
    const HmmParams before = p;
    rpdhmm::apply_covariance_floor(p, VectorXd::Ones(6), 0.0);
    EXPECT_EQ(p.covars, before.covars);
    for (const VectorXd& v :
         {VectorXd(VectorXd::Ones(5)), VectorXd(0), VectorXd(VectorXd::Ones(7))})
      EXPECT_REFUSED(rpdhmm::apply_covariance_floor(p, v, 1e-3), fn, "variances");
    for (double bad : {0.0, -1.0, kNaN, kInf}) {
      VectorXd v = VectorXd::Ones(6);
      v(3) = bad;
      EXPECT_REFUSED(rpdhmm::apply_covariance_floor(p, v, 1e-3), fn, "variances");
    }
    for (double floor : {-1e-3, kNaN, kInf})
      EXPECT_REFUSED(rpdhmm::apply_covariance_floor(p, VectorXd::Ones(6), floor), fn, "floor");
    // The transitions are not read: any shape is accepted.
    p.transitions.resize(0, 0);
    rpdhmm::apply_covariance_floor(p, VectorXd::Ones(6), 1e-3);
  }
}

// Found by tests/cpp/test_fuzz.cpp: finite input whose results overflow the
// double range was returned as inf or NaN.
TEST(ApiContracts, HmmResultsBeyondTheDoubleRangeAreRefused) {
  std::mt19937 gen(17);
  const RowMatrixXd X = random_matrix(gen, 20, 2);
  const IndexVector len = lengths({10, 10});
  // A denormal variance whitens a large mean to inf (Viterbi returned NaN).
  HmmParams p = model(3, 2, CovarianceType::kDiagonal);
  p.means.setConstant(1e150);
  p.covars(1, 0) = 4.9e-324;
  EXPECT_REFUSED(rpdhmm::viterbi(p, X, len), "viterbi", "covars");
  EXPECT_REFUSED(rpdhmm::log_likelihoods(p, X, len), "log_likelihoods", "covars");
  // Frames so large that W (x - mu) overflows: inf - inf in the emission kernel.
  p = model(3, 2, CovarianceType::kDiagonal);
  p.covars.setConstant(1e-4);
  const RowMatrixXd huge = X * 1e306;
  for (const auto& [fn, call] : std::vector<std::pair<const char*, std::function<void()>>>{
           {"log_likelihoods", [&] { rpdhmm::log_likelihoods(p, huge, len); }},
           {"posteriors", [&] { rpdhmm::posteriors(p, huge, len); }},
           {"viterbi", [&] { rpdhmm::viterbi(p, huge, len); }},
           {"leave_one_out", [&] { rpdhmm::leave_one_out(p, huge, len); }}})
    EXPECT_TRUE(Refused(call, fn, "X"));
  // Sums of squares of finite frames overflow in the segment covariances.
  EXPECT_REFUSED(rpdhmm::uniform_segmentation(X * 1e154, len, 3, CovarianceType::kFull, false,
                                              true, 0.0),
                 "uniform_segmentation", "X");
  // The floor of a covariance scaled by a huge variance.
  HmmParams q = model(3, 2, CovarianceType::kDiagonal);
  EXPECT_REFUSED(rpdhmm::apply_covariance_floor(q, VectorXd::Constant(2, 1e308), 10.0),
                 "apply_covariance_floor", "variances");
  EXPECT_EQ(q.covars, model(3, 2, CovarianceType::kDiagonal).covars);  // left unchanged
  // A mean of 1e154 whose squared deviations overflow in the M-step.
  HmmParams r = model(3, 2);
  r.means(0, 0) = 1e154;
  EmOptions o;
  o.n_iter = 1;
  EXPECT_REFUSED(rpdhmm::fit_em(r, X, lengths({8, 6, 6}), o), "fit_em", "X");
}

// --- frames.hpp ---------------------------------------------------------------------

TEST(ApiContracts, FrameEnumsAndNames) {
  const FrameType bad_type = static_cast<FrameType>(9);
  EXPECT_REFUSED(rpdhmm::frame_type_name(bad_type), "frame_type_name", "type");
  EXPECT_REFUSED(rpdhmm::frame_needs_reference(bad_type), "frame_needs_reference", "type");
  EXPECT_REFUSED(rpdhmm::parse_frame_type(""), "make_frame", "type");
  EXPECT_REFUSED(rpdhmm::parse_frame_type("c1"), "make_frame", "type");
  EXPECT_REFUSED(rpdhmm::anchoring_name(static_cast<Anchoring>(4)), "anchoring_name", "anchoring");
  EXPECT_REFUSED(rpdhmm::parse_anchoring("Origin"), "model_to_world", "anchoring");
  EXPECT_REFUSED(rpdhmm::start_pin_name(static_cast<StartPin>(-1)), "start_pin_name", "pin");
  EXPECT_REFUSED(rpdhmm::parse_start_pin(""), "pin_start", "pin");
  EXPECT_STREQ(rpdhmm::anchoring_name(Anchoring::Paper), "paper");
  EXPECT_STREQ(rpdhmm::start_pin_name(StartPin::None), "none");
}

TEST(ApiContracts, MakeFrameAndCandidates) {
  const FrameType bad_type = static_cast<FrameType>(0);
  const VectorXd x1 = vec({1, 2}), ref = vec({4, 6});
  EXPECT_REFUSED(rpdhmm::make_frame(bad_type, x1, ref, kNone), "make_frame", "type");
  EXPECT_REFUSED(rpdhmm::make_frame(FrameType::C3, vec({1}), kNone, kNone), "make_frame",
                 "x_first");
  EXPECT_REFUSED(rpdhmm::make_frame(FrameType::C3, vec({1, 2, 3, 4}), kNone, kNone), "make_frame",
                 "x_first");
  EXPECT_REFUSED(rpdhmm::make_frame(FrameType::C3, VectorXd(0), kNone, kNone), "make_frame",
                 "x_first");
  EXPECT_REFUSED(rpdhmm::make_frame(FrameType::C3, vec({kNaN, 2}), kNone, kNone), "make_frame",
                 "x_first");
  EXPECT_REFUSED(rpdhmm::make_frame(FrameType::C2, x1, vec({1, 2, 3}), kNone), "make_frame",
                 "x_ref");
  EXPECT_REFUSED(rpdhmm::make_frame(FrameType::C1, x1, kNone, kNone), "make_frame", "x_ref");
  EXPECT_REFUSED(rpdhmm::make_frame(FrameType::C2, x1, vec({kInf, 2}), kNone), "make_frame",
                 "x_ref");
  EXPECT_REFUSED(rpdhmm::make_frame(FrameType::C4, x1, kNone, kNone), "make_frame", "center");
  EXPECT_REFUSED(rpdhmm::make_frame(FrameType::C4, x1, kNone, vec({1, 2, 3})), "make_frame",
                 "center");

  const RowMatrixXd cands = RowMatrixXd::Ones(3, 2);
  const char* cf = "candidate_frames";
  EXPECT_REFUSED(rpdhmm::candidate_frames(bad_type, x1, cands, kNone), cf, "type");
  EXPECT_REFUSED(rpdhmm::candidate_frames(FrameType::C2, x1, RowMatrixXd(0, 2), kNone), cf,
                 "candidates");
  EXPECT_REFUSED(rpdhmm::candidate_frames(FrameType::C2, x1, RowMatrixXd::Ones(3, 3), kNone), cf,
                 "candidates");
  EXPECT_REFUSED(rpdhmm::candidate_frames(FrameType::C2, vec({1, 2, 3, 4}),
                                          RowMatrixXd::Ones(3, 4), kNone),
                 cf, "x_first");
  RowMatrixXd nan = cands;
  nan(2, 0) = kNaN;
  EXPECT_REFUSED(rpdhmm::candidate_frames(FrameType::C2, x1, nan, kNone), cf, "candidates");
}

// Item 7 of issue 12: a C2 axis whose length overflows or underflows in
// floating point was normalised to R = 0 (or a non-orthogonal R) and marked valid.
TEST(ApiContracts, C2AxisThatCannotBeNormalisedIsInvalid) {
  struct Case {
    VectorXd x1, ref;
    const char* word;
  };
  const std::vector<Case> cases = {
      {vec({0, 0}), vec({1e200, 0}), "overflows"},
      {vec({-1e300, 0}), vec({1e300, 0}), "overflows"},
      {vec({1e155, 1e155}), vec({0, 0}), "overflows"},
      {vec({0, 0, 0}), vec({1e200, 0, 0}), "overflows"},
      {vec({0, 0, 0}), vec({-1e160, 1e160, 3}), "overflows"},
      {vec({0, 0}), vec({1e-170, 0}), "underflows"},
      {vec({1e-160, 1e-160}), vec({0, 0}), "underflows"},
      {vec({0, 0, 0}), vec({3e-170, 2e-170, 0}), "underflows"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(::testing::Message() << c.x1.transpose() << " / " << c.ref.transpose());
    const Frame f = rpdhmm::make_frame(FrameType::C2, c.x1, c.ref, kNone);
    EXPECT_FALSE(f.valid);
    EXPECT_NE(f.why.find(c.word), std::string::npos) << f.why;
    EXPECT_NE(f.why.find("normalised"), std::string::npos) << f.why;
    EXPECT_TRUE(f.R.isIdentity(0.0));  // nothing is NaN or zero
    EXPECT_TRUE(f.origin.allFinite());
    EXPECT_REFUSED(rpdhmm::to_intrinsic(f, RowMatrixXd::Zero(2, c.x1.size())), "to_intrinsic",
                   "frame");
    RowMatrixXd cand(1, c.ref.size());
    cand.row(0) = c.ref.transpose();
    const auto frames = rpdhmm::candidate_frames(FrameType::C2, c.x1, cand, kNone);
    EXPECT_FALSE(frames[0].valid);
    const auto features = rpdhmm::candidate_features(
        FrameType::C2, RowMatrixXd::Zero(4, 3 * c.x1.size()), c.x1, cand, kNone,
        DeltaWindows::standard());
    EXPECT_FALSE(features.valid[0]);
  }
  // Large and small scenes whose axis normalises are still valid frames.
  for (const auto& [x1, ref] : std::vector<std::pair<VectorXd, VectorXd>>{
           {vec({0, 0}), vec({1e150, 1e150})},
           {vec({1e-150, 0}), vec({0, 1e-150})},
           {vec({5e153, 0, 0}), vec({0, 5e153, 1e153})}}) {
    const Frame f = rpdhmm::make_frame(FrameType::C2, x1, ref, kNone);
    EXPECT_TRUE(f.valid) << f.why;
    const RowMatrixXd e = f.R.transpose() * f.R - RowMatrixXd::Identity(f.dim(), f.dim());
    EXPECT_LT(e.cwiseAbs().maxCoeff(), 1e-15);
  }
}

TEST(ApiContracts, FrameTransforms) {
  const DeltaWindows w = DeltaWindows::standard();
  const Frame good = rpdhmm::make_frame(FrameType::C2, vec({1, 2}), vec({4, 6}), kNone);
  ASSERT_TRUE(good.valid);
  std::vector<std::pair<Frame, const char*>> bad;
  Frame f = good;
  f.R.setZero();  // R = 0 marked valid: what the overflow of item 7 produced
  bad.push_back({f, "R = 0"});
  f = good;
  f.R(0, 0) = kNaN;
  bad.push_back({f, "NaN in R"});
  f = good;
  f.R *= 2.0;
  bad.push_back({f, "R not orthogonal"});
  f = good;
  f.origin(1) = kInf;
  bad.push_back({f, "origin inf"});
  f = good;
  f.origin.resize(3);
  f.origin.setZero();
  bad.push_back({f, "origin of 3"});
  f = good;
  f.R = RowMatrixXd::Identity(4, 4);
  f.origin = VectorXd::Zero(4);
  bad.push_back({f, "4-D"});
  f = good;
  f.R.resize(0, 0);
  f.origin.resize(0);
  bad.push_back({f, "empty"});
  f = good;
  f.valid = false;
  f.why = "test";
  bad.push_back({f, "invalid"});
  f = good;
  f.type = static_cast<FrameType>(17);
  bad.push_back({f, "type"});

  const RowMatrixXd pts = RowMatrixXd::Zero(3, 2), feats = RowMatrixXd::Zero(3, 6);
  const RowMatrixXd means = RowMatrixXd::Zero(2, 6), covars = identity_stack(2, 6);
  IndexVector dur(2);
  dur << 2, 3;
  for (const auto& [frame, what] : bad) {
    SCOPED_TRACE(what);
    const char* arg = frame.type == good.type ? "frame" : "type";
    EXPECT_REFUSED(rpdhmm::to_intrinsic(frame, pts), "to_intrinsic", arg);
    EXPECT_REFUSED(rpdhmm::to_world(frame, pts), "to_world", arg);
    EXPECT_REFUSED(rpdhmm::features_to_intrinsic(frame, feats, w), "features_to_intrinsic", arg);
    EXPECT_REFUSED(rpdhmm::features_to_world(frame, feats, w), "features_to_world", arg);
    EXPECT_REFUSED(rpdhmm::model_to_world(frame, means, covars, w, Anchoring::Origin, kNone),
                   "model_to_world", arg);
    EXPECT_REFUSED(rpdhmm::generation_input(frame, means, covars, dur, vec({1, 2}), w,
                                            Anchoring::Origin, StartPin::Frame, 1e-4),
                   "generation_input", arg);
  }
  EXPECT_REFUSED(rpdhmm::to_intrinsic(good, RowMatrixXd::Zero(3, 3)), "to_intrinsic", "x");
  EXPECT_REFUSED(rpdhmm::to_world(good, RowMatrixXd::Zero(3, 1)), "to_world", "x");
  RowMatrixXd nan = pts;
  nan(1, 1) = kNaN;
  EXPECT_REFUSED(rpdhmm::to_intrinsic(good, nan), "to_intrinsic", "x");
  EXPECT_REFUSED(rpdhmm::to_world(good, nan), "to_world", "x");
  EXPECT_REFUSED(rpdhmm::features_to_intrinsic(good, RowMatrixXd::Zero(3, 4), w),
                 "features_to_intrinsic", "features");
  EXPECT_REFUSED(rpdhmm::features_to_world(good, RowMatrixXd::Zero(3, 9), w),
                 "features_to_world", "features");

  const char* cf = "candidate_features";
  const RowMatrixXd cands = RowMatrixXd::Ones(2, 2);
  EXPECT_REFUSED(rpdhmm::candidate_features(static_cast<FrameType>(7), feats, vec({1, 2}), cands,
                                            kNone, w),
                 cf, "type");
  EXPECT_REFUSED(rpdhmm::candidate_features(FrameType::C2, RowMatrixXd(0, 6), vec({1, 2}), cands,
                                            kNone, w),
                 cf, "features");
  EXPECT_REFUSED(rpdhmm::candidate_features(FrameType::C2, RowMatrixXd::Zero(3, 5), vec({1, 2}),
                                            cands, kNone, w),
                 cf, "features");
  EXPECT_REFUSED(rpdhmm::candidate_features(FrameType::C2, feats, vec({1, 2}),
                                            RowMatrixXd::Ones(2, 3), kNone, w),
                 cf, "candidates");
}

TEST(ApiContracts, ModelToWorldPinStartGenerationInput) {
  const DeltaWindows w = DeltaWindows::standard();
  const Frame frame = rpdhmm::make_frame(FrameType::C2, vec({1, 2}), vec({4, 6}), kNone);
  const RowMatrixXd means = RowMatrixXd::Zero(3, 6), covars = identity_stack(3, 6);
  IndexVector dur(3);
  dur << 2, 3, 4;
  const VectorXd xt = vec({1, 2});
  const Anchoring origin = Anchoring::Origin;
  const StartPin pin = StartPin::Frame;
  rpdhmm::model_to_world(frame, means, covars, w, origin, kNone);
  rpdhmm::generation_input(frame, means, covars, dur, xt, w, origin, pin, 1e-4);

  const char* mw = "model_to_world";
  EXPECT_REFUSED(rpdhmm::model_to_world(frame, means, covars.topRows(12), w, origin, kNone), mw,
                 "covars");
  EXPECT_REFUSED(rpdhmm::model_to_world(frame, means, identity_stack(4, 6), w, origin, kNone), mw,
                 "covars");
  EXPECT_REFUSED(rpdhmm::model_to_world(frame, means.topRows(0), covars.topRows(0), w, origin,
                                        kNone),
                 mw, "means");
  EXPECT_REFUSED(rpdhmm::model_to_world(frame, RowMatrixXd::Zero(3, 9), covars, w, origin, kNone),
                 mw, "means");
  EXPECT_REFUSED(rpdhmm::model_to_world(frame, means, covars, w, static_cast<Anchoring>(2), kNone),
                 mw, "anchoring");
  EXPECT_REFUSED(rpdhmm::model_to_world(frame, means, covars, w, Anchoring::Paper, kNone), mw,
                 "x_traj");

  const char* ps = "pin_start";
  using Fn = std::function<void(const RowMatrixXd&, const RowMatrixXd&, const IndexVector&,
                                const VectorXd&, StartPin, double)>;
  const std::vector<std::pair<const char*, Fn>> entries = {
      {ps, [&](const RowMatrixXd& mu, const RowMatrixXd& s, const IndexVector& d,
               const VectorXd& x, StartPin p, double eps) {
         rpdhmm::pin_start(mu, s, d, x, w, p, eps);
       }},
      {"generation_input",
       [&](const RowMatrixXd& mu, const RowMatrixXd& s, const IndexVector& d, const VectorXd& x,
           StartPin p, double eps) {
         rpdhmm::generation_input(frame, mu, s, d, x, w, origin, p, eps);
       }},
  };
  for (const auto& [fn, call] : entries) {
    SCOPED_TRACE(fn);
    // Errors found after model_to_world are named by pin_start.
    const bool gi = std::string(fn) == "generation_input";
    const char* later = gi ? "model_to_world" : ps;
    call(means, covars, dur, xt, pin, 1e-4);
    EXPECT_REFUSED(call(means, covars.topRows(12), dur, xt, pin, 1e-4), later, "covars");
    EXPECT_REFUSED(call(means, identity_stack(2, 6), dur, xt, pin, 1e-4), later, "covars");
    EXPECT_REFUSED(call(means, covars, dur.head(2), xt, pin, 1e-4), ps, "durations");
    IndexVector d = dur;
    d(1) = 0;
    EXPECT_REFUSED(call(means, covars, d, xt, pin, 1e-4), ps, "durations");
    d = dur;
    d << kMax - 1, 3, 1;  // the sum overflows
    EXPECT_REFUSED(call(means, covars, d, xt, pin, 1e-4), ps, "durations");
    d << (Index{1} << 40), 1, 1;  // too long to generate
    EXPECT_REFUSED(call(means, covars, d, xt, pin, 1e-4), ps, "durations");
    EXPECT_REFUSED(call(means, covars, dur, vec({1, 2, 3, 4}), pin, 1e-4), gi ? fn : ps, "x_traj");
    EXPECT_REFUSED(call(means, covars, dur, vec({kNaN, 2}), pin, 1e-4), gi ? fn : ps, "x_traj");
    for (double eps : {0.0, -1.0, kNaN, kInf})
      EXPECT_REFUSED(call(means, covars, dur, xt, pin, eps), ps, "eps");
    EXPECT_REFUSED(call(means, covars, dur, xt, static_cast<StartPin>(3), 1e-4), fn, "pin");
  }
  EXPECT_REFUSED(rpdhmm::generation_input(frame, means, covars, dur, xt, w,
                                          static_cast<Anchoring>(-3), pin, 1e-4),
                 "generation_input", "anchoring");
  // Found by tests/cpp/test_fuzz.cpp: a covariance whose inverse overflows
  // gave precisions of inf.
  EXPECT_REFUSED(rpdhmm::pin_start(means, 5e-324 * covars, dur, xt, w, StartPin::None, 1.0), ps,
                 "covars");
}
