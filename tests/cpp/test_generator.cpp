#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>
#include <string>

#include "test_support.hpp"
#include "rpdhmm/generator.hpp"

using rpdhmm::DeltaWindows;
using rpdhmm::Index;
using rpdhmm::PrecisionForm;
using rpdhmm::RowMatrixXd;
using rpdhmm::TrajectorySystem;
using IndexVector = Eigen::Matrix<Index, Eigen::Dynamic, 1>;

namespace {

using rpdhmm_test::message_of;
using rpdhmm_test::random_matrix;
using rpdhmm_test::random_spd;
using rpdhmm_test::rel_err;

// The dense W of eq. 22, (F K m) x (T m), built column by column from features().
RowMatrixXd dense_w(const DeltaWindows& w, Index T, Index m) {
  const Index F = w.num_feature_frames(T), Km = w.count() * m;
  RowMatrixXd W(F * Km, T * m);
  for (Index p = 0; p < T; ++p)
    for (Index r = 0; r < m; ++r) {
      RowMatrixXd e = RowMatrixXd::Zero(T, m);
      e(p, r) = 1.0;
      const RowMatrixXd xi = w.features(e);
      W.col(p * m + r) = Eigen::Map<const Eigen::VectorXd>(xi.data(), xi.size());
    }
  return W;
}

struct Problem {
  RowMatrixXd means, precisions, dense_p;  // dense_p: the (F K m)^2 block diagonal P
};

Problem random_problem(std::mt19937_64& gen, Index F, Index Km, PrecisionForm form) {
  Problem p;
  p.means = random_matrix(gen, F, Km);
  p.dense_p = RowMatrixXd::Zero(F * Km, F * Km);
  if (form == PrecisionForm::kFull) {
    p.precisions.resize(F * Km, Km);
    for (Index i = 0; i < F; ++i) {
      p.precisions.middleRows(i * Km, Km) = random_spd(gen, Km);
      p.dense_p.block(i * Km, i * Km, Km, Km) = p.precisions.middleRows(i * Km, Km);
    }
  } else {
    p.precisions = (random_matrix(gen, F, Km).array().abs() + 0.2).matrix();
    for (Index i = 0; i < F; ++i)
      p.dense_p.block(i * Km, i * Km, Km, Km) = p.precisions.row(i).transpose().asDiagonal();
  }
  return p;
}

RowMatrixXd dense_solution(const DeltaWindows& w, const Problem& p, Index T, Index m) {
  const RowMatrixXd W = dense_w(w, T, m);
  const RowMatrixXd A = W.transpose() * p.dense_p * W;
  const Eigen::VectorXd mu = Eigen::Map<const Eigen::VectorXd>(p.means.data(), p.means.size());
  const Eigen::VectorXd x = A.llt().solve(W.transpose() * p.dense_p * mu);
  return Eigen::Map<const RowMatrixXd>(x.data(), T, m);
}

}  // namespace

class GeneratorVsDense : public ::testing::TestWithParam<std::tuple<int, int, bool, bool>> {};

TEST_P(GeneratorVsDense, SolutionAndCovarianceEqualTheDenseOnes) {
  const auto [m, T, full, per_state] = GetParam();
  const DeltaWindows w = DeltaWindows::standard();
  const Index Km = 3 * m, F = w.num_feature_frames(T);
  const PrecisionForm form = full ? PrecisionForm::kFull : PrecisionForm::kDiagonal;
  std::mt19937_64 gen(100 + 7 * m + T + full + 2 * per_state);
  Problem frame_problem;
  TrajectorySystem sys;
  if (per_state) {
    const Index N = 4;
    const Problem states = random_problem(gen, N, Km, form);
    IndexVector q(F);
    for (Index i = 0; i < F; ++i) q[i] = (i * N) / F;
    // The same input written out per frame, for the dense reference.
    frame_problem.means.resize(F, Km);
    frame_problem.dense_p = RowMatrixXd::Zero(F * Km, F * Km);
    for (Index i = 0; i < F; ++i) {
      frame_problem.means.row(i) = states.means.row(q[i]);
      frame_problem.dense_p.block(i * Km, i * Km, Km, Km) =
          states.dense_p.block(q[i] * Km, q[i] * Km, Km, Km);
    }
    sys = TrajectorySystem(w, states.means, states.precisions, form, q);
  } else {
    frame_problem = random_problem(gen, F, Km, form);
    sys = TrajectorySystem(w, frame_problem.means, frame_problem.precisions, form);
  }
  const RowMatrixXd ref = dense_solution(w, frame_problem, T, m);
  ASSERT_EQ(sys.mean().rows(), T);
  ASSERT_EQ(sys.mean().cols(), m);
  EXPECT_LT(rel_err(sys.mean(), ref), 1e-10);

  const RowMatrixXd W = dense_w(w, T, m);
  const RowMatrixXd cov = (W.transpose() * frame_problem.dense_p * W).inverse();
  const RowMatrixXd blocks = sys.covariance_blocks();
  for (Index t = 0; t < T; ++t)
    EXPECT_LT(rel_err(blocks.middleRows(t * m, m), cov.block(t * m, t * m, m, m)), 1e-10)
        << "position " << t;
}

INSTANTIATE_TEST_SUITE_P(Sizes, GeneratorVsDense,
                         ::testing::Combine(::testing::Values(1, 2, 3),
                                            ::testing::Values(3, 4, 9, 40), ::testing::Bool(),
                                            ::testing::Bool()));

TEST(Generator, LongWindowsMatchTheDenseSolution) {
  const DeltaWindows w(
      {{1.0}, {-0.2, -0.1, 0.0, 0.1, 0.2}, {0.1, 0.0, -0.2, 0.0, 0.1}, {1.0, -2.0, 1.0}});
  std::mt19937_64 gen(3);
  for (Index m : {1, 2, 3, 5}) {
    const Index T = 31, F = w.num_feature_frames(T), Km = w.count() * m;
    const Problem p = random_problem(gen, F, Km, PrecisionForm::kFull);
    const TrajectorySystem sys(w, p.means, p.precisions, PrecisionForm::kFull);
    EXPECT_LT(rel_err(sys.mean(), dense_solution(w, p, T, m)), 1e-10) << "m=" << m;
  }
}

TEST(Generator, StaticWindowOnlyGivesBackTheMeans) {
  const DeltaWindows w(std::vector<std::vector<double>>{{1.0}});
  std::mt19937_64 gen(4);
  const Problem p = random_problem(gen, 25, 3, PrecisionForm::kFull);
  const RowMatrixXd x = rpdhmm::mlpg(w, p.means, p.precisions, PrecisionForm::kFull);
  EXPECT_LT(rel_err(x, p.means), 1e-13);
}

TEST(Generator, SamplesAreDeterministicPerSeedAndCentred) {
  const DeltaWindows w = DeltaWindows::standard();
  std::mt19937_64 gen(5);
  const Problem p = random_problem(gen, 20, 6, PrecisionForm::kFull);
  const TrajectorySystem sys(w, p.means, p.precisions, PrecisionForm::kFull);
  const RowMatrixXd a = sys.sample(3, 42), b = sys.sample(3, 42), c = sys.sample(3, 43);
  ASSERT_EQ(a.rows(), 3 * 22);
  EXPECT_EQ(a, b);
  EXPECT_GT((a - c).norm(), 1e-3);
  EXPECT_EQ(sys.sample(0, 1).rows(), 0);
  // The mean of many draws approaches x_hat within a few standard errors.
  const Index n = 4000;
  const RowMatrixXd many = sys.sample(n, 7);
  RowMatrixXd avg = RowMatrixXd::Zero(22, 2);
  for (Index k = 0; k < n; ++k) avg += many.middleRows(k * 22, 22);
  avg /= static_cast<double>(n);
  const RowMatrixXd blocks = sys.covariance_blocks();
  for (Index t = 0; t < 22; ++t)
    for (Index j = 0; j < 2; ++j)
      EXPECT_LT(std::abs(avg(t, j) - sys.mean()(t, j)),
                5.0 * std::sqrt(blocks(t * 2 + j, j) / static_cast<double>(n)));
}

TEST(Generator, SingularSystemIsReported) {
  const DeltaWindows w({{-0.5, 0.0, 0.5}, {0.25, -0.5, 0.25}});  // no static window
  std::mt19937_64 gen(6);
  for (Index T : {5, 200, 20000}) {
    const RowMatrixXd means = random_matrix(gen, T - 2, 4);
    const RowMatrixXd prec = (random_matrix(gen, T - 2, 4).array().abs() + 0.2).matrix();
    const std::string msg =
        message_of([&] { rpdhmm::mlpg(w, means, prec, PrecisionForm::kDiagonal); });
    EXPECT_NE(msg.find("rpdhmm.mlpg: argument 'precisions'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("singular"), std::string::npos) << msg;
  }
}

TEST(Generator, OverflowToInfOrNanIsReportedNotReturned) {
  // Finite input whose products P mu leave the double range: the solution
  // would be inf/NaN. Both the function and the system refuse it.
  const auto w = DeltaWindows::standard();
  const RowMatrixXd means = RowMatrixXd::Constant(30, 6, 1.5e308);
  const RowMatrixXd prec = RowMatrixXd::Constant(30, 6, 4.0);
  const auto diag = PrecisionForm::kDiagonal;
  const std::string msg = message_of([&] { rpdhmm::mlpg(w, means, prec, diag); });
  EXPECT_NE(msg.find("rpdhmm.mlpg: argument 'means'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("overflow"), std::string::npos) << msg;
  EXPECT_NE(message_of([&] { (void)TrajectorySystem(w, means, prec, diag); }).find("overflow"),
            std::string::npos);
  const RowMatrixXd big_prec = RowMatrixXd::Constant(30, 6, 1e10);
  EXPECT_NE(message_of([&] { rpdhmm::mlpg(w, means / 1.5e8, big_prec, diag); }).find("overflow"),
            std::string::npos);
  // Large but representable input is solved: the generator is linear in the means.
  const RowMatrixXd x = rpdhmm::mlpg(w, means / 1.5e8, prec, diag);
  const RowMatrixXd x1 = rpdhmm::mlpg(w, RowMatrixXd::Constant(30, 6, 1.0), prec, diag);
  EXPECT_TRUE(x.allFinite());
  EXPECT_TRUE((x / 1e300).isApprox(x1, 1e-12));
}

// Per-frame full input (checked and multiplied out eight frames at a time
// for m = 2, 3) gives the state-indexed answer bit for bit, also from
// strided block columns (a view into a wider array) and at every length
// modulo the group of eight.
TEST(Generator, PerFrameInputGivesTheStateIndexedAnswerBitForBit) {
  const DeltaWindows w = DeltaWindows::standard();
  std::mt19937_64 gen(21);
  for (Index m : {1, 2, 3, 6}) {
    const Index N = 4, Km = 3 * m;
    const RowMatrixXd sm = random_matrix(gen, N, Km);
    RowMatrixXd sp(N * Km, Km);
    for (Index s = 0; s < N; ++s) sp.middleRows(s * Km, Km) = random_spd(gen, Km);
    for (Index F : {1, 7, 8, 9, 17, 40}) {
      Eigen::Matrix<Index, Eigen::Dynamic, 1> q(F);
      for (Index i = 0; i < F; ++i) q[i] = Index(gen() % N);
      RowMatrixXd fm(F, Km), fp(F * Km, Km), wide = RowMatrixXd::Zero(F * Km, Km + 3);
      for (Index i = 0; i < F; ++i) {
        fm.row(i) = sm.row(q[i]);
        fp.middleRows(i * Km, Km) = sp.middleRows(q[i] * Km, Km);
      }
      wide.leftCols(Km) = fp;
      const RowMatrixXd xs = rpdhmm::mlpg_states(w, sm, sp, PrecisionForm::kFull, q);
      const RowMatrixXd xf = rpdhmm::mlpg(w, fm, fp, PrecisionForm::kFull);
      const RowMatrixXd xw = rpdhmm::mlpg(w, fm, wide.leftCols(Km), PrecisionForm::kFull);
      EXPECT_TRUE(xf == xs) << "m = " << m << ", F = " << F << ": " << rel_err(xf, xs);
      EXPECT_TRUE(xw == xs) << "m = " << m << ", F = " << F << " (strided): " << rel_err(xw, xs);
    }
  }
}

TEST(Generator, BadInputNamesTheArgument) {
  const DeltaWindows w = DeltaWindows::standard();
  std::mt19937_64 gen(8);
  const Problem p = random_problem(gen, 10, 6, PrecisionForm::kFull);
  const auto full = PrecisionForm::kFull, diag = PrecisionForm::kDiagonal;
  auto expect = [](const std::string& msg, const std::string& arg, const std::string& words) {
    EXPECT_NE(msg.find("argument '" + arg + "'"), std::string::npos) << msg;
    EXPECT_NE(msg.find(words), std::string::npos) << msg;
  };
  expect(message_of([&] { rpdhmm::mlpg(w, RowMatrixXd(10, 5), p.precisions, full); }), "means",
         "K = 3 windows");
  expect(message_of([&] { rpdhmm::mlpg(w, RowMatrixXd(0, 6), RowMatrixXd(0, 6), full); }), "means",
         "F >= 1");
  expect(message_of([&] { rpdhmm::mlpg(w, p.means, p.precisions.topRows(54), full); }),
         "precisions", "10 blocks of 6 x 6");
  expect(message_of([&] { rpdhmm::mlpg(w, p.means, RowMatrixXd::Ones(9, 6), diag); }), "precisions",
         "10 x 6");
  RowMatrixXd bad = p.means;
  bad(4, 2) = std::numeric_limits<double>::infinity();
  expect(message_of([&] { rpdhmm::mlpg(w, bad, p.precisions, full); }), "means", "row 4");
  RowMatrixXd np = p.precisions;
  np.block(18, 0, 6, 6) = -RowMatrixXd::Identity(6, 6);
  expect(message_of([&] { rpdhmm::mlpg(w, p.means, np, full); }), "precisions",
         "block 3, which is not positive definite");
  RowMatrixXd asym = p.precisions;
  asym(1, 0) += 0.5;
  expect(message_of([&] { rpdhmm::mlpg(w, p.means, asym, full); }), "precisions", "symmetric");
  RowMatrixXd nanp = p.precisions;
  nanp(7, 1) = std::numeric_limits<double>::quiet_NaN();
  expect(message_of([&] { rpdhmm::mlpg(w, p.means, nanp, full); }), "precisions", "block 1");
  RowMatrixXd zd = RowMatrixXd::Ones(10, 6);
  zd(2, 3) = 0.0;
  expect(message_of([&] { rpdhmm::mlpg(w, p.means, zd, diag); }), "precisions", "> 0");

  const RowMatrixXd sm = p.means.topRows(3), sp = p.precisions.topRows(18);
  IndexVector q(5);
  q << 0, 1, 2, 3, 1;
  expect(message_of([&] { rpdhmm::mlpg_states(w, sm, sp, full, q); }), "state_index", "[0, 3)");
  q[3] = -1;
  expect(message_of([&] { rpdhmm::mlpg_states(w, sm, sp, full, q); }), "state_index",
         "-1 at frame 3");
  expect(message_of([&] { rpdhmm::mlpg_states(w, sm, sp, full, IndexVector(0)); }), "state_index",
         "at least one");
  expect(message_of([&] { rpdhmm::mlpg_states(w, sm, sp.topRows(12), full, q); }),
         "state_precisions", "3 blocks");
  const TrajectorySystem sys(w, p.means, p.precisions, full);
  expect(message_of([&] { sys.sample(-1, 0); }), "n", ">= 0");
}

// Conditions (docs/constraints.md) against the dense KKT solve
// [[A + soft, C^T], [C, 0]] [x; lambda] = [b + soft; d] and the conditioned
// covariance S - S C^T (C S C^T)^-1 C S, S = (A + soft)^-1.
TEST(Generator, ConditionsMatchTheDenseKktSolve) {
  std::mt19937_64 gen(7);
  const DeltaWindows w = DeltaWindows::standard();
  for (Index m : {1, 2, 3, 6}) {
    const Index T = 20, F = T - 2, Km = 3 * m;
    const Problem p = random_problem(gen, F, Km, PrecisionForm::kFull);
    rpdhmm::Conditions c;
    c.equalities.push_back({0, 0, 0, 0.5});       // a position coordinate
    c.equalities.push_back({9, 0, m - 1, -1.0});  // another
    c.equalities.push_back({14, 1, 0, 0.25});     // a velocity: the KKT correction
    rpdhmm::Conditions::Gaussian g;
    g.position = 5;
    g.window = 1;
    g.mean = Eigen::VectorXd::Constant(m, 0.3);
    g.precision = Eigen::MatrixXd::Identity(m, m) * 2.0;
    g.precision(0, 0) = 0.0;  // semi-definite: coordinate 0 is left free
    c.gaussians.push_back(g);
    const TrajectorySystem sys(w, p.means, p.precisions, PrecisionForm::kFull, c);

    const RowMatrixXd W = dense_w(w, T, m);
    RowMatrixXd A = W.transpose() * p.dense_p * W;
    const Eigen::VectorXd mu = Eigen::Map<const Eigen::VectorXd>(p.means.data(), p.means.size());
    Eigen::VectorXd b = W.transpose() * p.dense_p * mu;
    auto row = [&](Index t, Index k, Index i) {
      Eigen::RowVectorXd r = Eigen::RowVectorXd::Zero(T * m);
      for (Index tau = -1; tau <= 1; ++tau)
        if (w.coefficient(k, tau) != 0.0) r[(t + tau) * m + i] = w.coefficient(k, tau);
      return r;
    };
    RowMatrixXd H(m, T * m);
    for (Index i = 0; i < m; ++i) H.row(i) = row(5, 1, i);
    A += H.transpose() * g.precision * H;
    b += H.transpose() * g.precision * g.mean;
    RowMatrixXd C(3, T * m);
    C.row(0) = row(0, 0, 0);
    C.row(1) = row(9, 0, m - 1);
    C.row(2) = row(14, 1, 0);
    const Eigen::Vector3d d(0.5, -1.0, 0.25);
    const RowMatrixXd S = A.inverse();
    const RowMatrixXd G = S * C.transpose();
    const RowMatrixXd M = C * G;
    Eigen::VectorXd x = S * b;
    x += G * M.ldlt().solve(d - C * x);
    const RowMatrixXd Sc = S - G * M.ldlt().solve(G.transpose());

    const Eigen::Map<const Eigen::VectorXd> got(sys.mean().data(), T * m);
    EXPECT_LT((got - x).cwiseAbs().maxCoeff(), 1e-9 * x.cwiseAbs().maxCoeff()) << "m = " << m;
    EXPECT_EQ(sys.mean()(0, 0), 0.5);
    EXPECT_EQ(sys.mean()(9, m - 1), -1.0);
    const RowMatrixXd blocks = sys.covariance_blocks();
    double err = 0.0;
    for (Index t = 0; t < T; ++t)
      err = std::max(err, (blocks.middleRows(t * m, m) - Sc.block(t * m, t * m, m, m))
                              .cwiseAbs()
                              .maxCoeff());
    EXPECT_LT(err, 1e-10 * Sc.cwiseAbs().maxCoeff()) << "m = " << m;
    const RowMatrixXd draws = sys.sample(3, 1);
    for (Index k = 0; k < 3; ++k) {
      EXPECT_EQ(draws(k * T + 0, 0), 0.5);
      EXPECT_NEAR((draws(k * T + 15, 0) - draws(k * T + 13, 0)) / 2, 0.25, 1e-12);
    }
  }
}

TEST(Generator, ConditionsAreChecked) {
  std::mt19937_64 gen(8);
  const DeltaWindows w = DeltaWindows::standard();
  const Index T = 12, m = 2, F = T - 2, Km = 3 * m;
  const Problem p = random_problem(gen, F, Km, PrecisionForm::kFull);
  auto error = [&](const rpdhmm::Conditions& c) {
    return message_of([&] { TrajectorySystem(w, p.means, p.precisions, PrecisionForm::kFull, c); });
  };
  rpdhmm::Conditions c;
  c.equalities.push_back({12, 0, 0, 1.0});
  EXPECT_NE(error(c).find("at a position in [0, 12)"), std::string::npos) << error(c);
  c.equalities = {{0, 1, 0, 1.0}};
  EXPECT_NE(error(c).find("at a position in [1, 11)"), std::string::npos) << error(c);
  c.equalities = {{3, 0, 2, 1.0}};
  EXPECT_NE(error(c).find("on a coordinate in [0, 2)"), std::string::npos) << error(c);
  c.equalities = {{3, 0, 0, 1.0}, {3, 0, 0, 2.0}};
  EXPECT_NE(error(c).find("fix each entry to one value"), std::string::npos) << error(c);
  c.equalities = {{4, 0, 0, 1.0}, {6, 0, 0, 2.0}, {5, 1, 0, 0.5}};
  EXPECT_NE(error(c).find("independent equalities"), std::string::npos) << error(c);
  c.equalities.clear();
  rpdhmm::Conditions::Gaussian g;
  g.position = 3;
  g.mean = Eigen::VectorXd::Zero(m);
  g.precision = Eigen::MatrixXd::Identity(m, m);
  g.precision(1, 1) = -1.0;
  c.gaussians = {g};
  EXPECT_NE(error(c).find("positive semi-definite"), std::string::npos) << error(c);
}

// Re-planning: conditioned on its own executed prefix (and on a position and
// velocity of its own mean), the mean does not move; conditioned on another
// prefix, the prefix is exact.
TEST(Generator, ReplanningFromAnExecutedPrefix) {
  std::mt19937_64 gen(9);
  const DeltaWindows w = DeltaWindows::standard();
  const Index T = 100, m = 2, F = T - 2, Km = 3 * m;
  const Problem p = random_problem(gen, F, Km, PrecisionForm::kFull);
  const TrajectorySystem plain(w, p.means, p.precisions, PrecisionForm::kFull);
  rpdhmm::Conditions prefix;
  for (Index t = 0; t < 40; ++t)
    for (Index i = 0; i < m; ++i) prefix.equalities.push_back({t, 0, i, plain.mean()(t, i)});
  const TrajectorySystem same(w, p.means, p.precisions, PrecisionForm::kFull, prefix);
  EXPECT_LT((same.mean() - plain.mean()).cwiseAbs().maxCoeff(),
            1e-9 * plain.mean().cwiseAbs().maxCoeff());
  rpdhmm::Conditions state;  // position and velocity at frame 40
  for (Index i = 0; i < m; ++i) {
    state.equalities.push_back({40, 0, i, plain.mean()(40, i)});
    state.equalities.push_back(
        {40, 1, i, 0.5 * (plain.mean()(41, i) - plain.mean()(39, i))});
  }
  const TrajectorySystem now(w, p.means, p.precisions, PrecisionForm::kFull, state);
  EXPECT_LT((now.mean() - plain.mean()).cwiseAbs().maxCoeff(),
            1e-9 * plain.mean().cwiseAbs().maxCoeff());
  for (auto& e : prefix.equalities) e.value += 1.0;  // the arm is elsewhere
  const TrajectorySystem moved(w, p.means, p.precisions, PrecisionForm::kFull, prefix);
  for (Index t = 0; t < 40; ++t)
    for (Index i = 0; i < m; ++i) EXPECT_EQ(moved.mean()(t, i), plain.mean()(t, i) + 1.0);
}

// Clearance (TrajectorySystem::keep_clear) against the first-order optimality
// conditions of the problem, checked densely: every free position keeps each
// radius, every held one is on its ball, and A x - b (dense, eq. 24) is
// sum lambda_j n_j with lambda_j >= 0 at the held positions and zero at every
// other free one.
TEST(Generator, ClearanceMeetsTheOptimalityConditions) {
  const DeltaWindows w = DeltaWindows::standard();
  for (const PrecisionForm form : {PrecisionForm::kFull, PrecisionForm::kDiagonal}) {
    for (std::uint64_t seed : {3u, 4u, 5u}) {
      std::mt19937_64 gen(seed);
      const Index T = 60, m = 2, F = T - 2, Km = 3 * m;
      const Problem p = random_problem(gen, F, Km, form);
      rpdhmm::Conditions start;
      const TrajectorySystem plain(w, p.means, p.precisions, form);
      for (Index i = 0; i < m; ++i) start.equalities.push_back({0, 0, i, plain.mean()(0, i)});
      const TrajectorySystem free(w, p.means, p.precisions, form, start);
      const double size = free.mean().cwiseAbs().maxCoeff();
      std::vector<rpdhmm::Obstacle> obs(2);
      obs[0].center = free.mean().row(20).transpose() + 0.05 * size * Eigen::VectorXd::Ones(m);
      obs[0].radius = 0.2 * size;
      obs[1].center = free.mean().row(40).transpose();
      obs[1].center[0] -= 0.03 * size;
      obs[1].radius = 0.1 * size;
      rpdhmm::ClearanceReport rep;
      const TrajectorySystem sys = TrajectorySystem::keep_clear(w, p.means, p.precisions, form,
                                                                start, obs, &rep);
      ASSERT_FALSE(rep.held.empty()) << "seed " << seed;
      EXPECT_GE(rep.rounds, 1);
      const RowMatrixXd& x = sys.mean();
      for (Index i = 0; i < m; ++i) EXPECT_EQ(x(0, i), plain.mean()(0, i));
      std::vector<char> held(static_cast<size_t>(T), 0);
      for (const auto& [j, t] : rep.held) {
        held[static_cast<size_t>(t)] = 1;
        const rpdhmm::Obstacle& ob = obs[static_cast<size_t>(j)];
        EXPECT_NEAR((x.row(t).transpose() - ob.center).norm(), ob.radius, 1e-9 * size);
      }
      for (const rpdhmm::Obstacle& ob : obs)
        for (Index t = 1; t < T; ++t)
          EXPECT_GE((x.row(t).transpose() - ob.center).norm(), ob.radius * (1 - 1e-9));
      const RowMatrixXd W = dense_w(w, T, m);
      const Eigen::Map<const Eigen::VectorXd> mu(p.means.data(), F * Km);
      const Eigen::Map<const Eigen::VectorXd> xv(x.data(), T * m);
      const Eigen::VectorXd g = W.transpose() * p.dense_p * (W * xv - mu);
      const double gscale = g.cwiseAbs().maxCoeff();
      for (Index t = 1; t < T; ++t) {
        const Eigen::VectorXd gt = g.segment(t * m, m);
        if (!held[static_cast<size_t>(t)]) {
          EXPECT_LT(gt.cwiseAbs().maxCoeff(), 1e-7 * gscale) << "free position " << t;
          continue;
        }
        Eigen::MatrixXd N(m, 0);
        for (const auto& [j, u] : rep.held)
          if (u == t) {
            N.conservativeResize(m, N.cols() + 1);
            const rpdhmm::Obstacle& ob = obs[static_cast<size_t>(j)];
            N.col(N.cols() - 1) = (x.row(t).transpose() - ob.center).normalized();
          }
        const Eigen::VectorXd lam = N.colPivHouseholderQr().solve(gt);
        EXPECT_LT((N * lam - gt).cwiseAbs().maxCoeff(), 1e-7 * gscale) << "held " << t;
        EXPECT_GE(lam.minCoeff(), -1e-7 * gscale) << "held " << t;
      }
    }
  }
}

TEST(Generator, ClearanceChangesNothingWhenNothingIsInTheWayAndIsChecked) {
  std::mt19937_64 gen(12);
  const DeltaWindows w = DeltaWindows::standard();
  const Index T = 50, m = 2, F = T - 2, Km = 3 * m;
  const Problem p = random_problem(gen, F, Km, PrecisionForm::kFull);
  const PrecisionForm full = PrecisionForm::kFull;
  const TrajectorySystem plain(w, p.means, p.precisions, full);
  std::vector<rpdhmm::Obstacle> far(1);
  far[0].center = plain.mean().colwise().maxCoeff().transpose().array() + 100.0;
  far[0].radius = 1.0;
  rpdhmm::ClearanceReport rep;
  const TrajectorySystem same =
      TrajectorySystem::keep_clear(w, p.means, p.precisions, full, {}, far, &rep);
  EXPECT_EQ(rep.rounds, 0);
  EXPECT_TRUE(rep.held.empty());
  EXPECT_EQ((same.mean() - plain.mean()).cwiseAbs().maxCoeff(), 0.0);

  auto bad = [&](std::vector<rpdhmm::Obstacle> obs, const rpdhmm::Conditions& c) {
    return message_of([&] { TrajectorySystem::keep_clear(w, p.means, p.precisions, full, c, obs); });
  };
  rpdhmm::Obstacle wide{Eigen::VectorXd::Zero(3), 1.0};
  EXPECT_NE(bad({wide}, {}).find("obstacle centres of 1 to 2 coordinates, got 3 in obstacle 0"),
            std::string::npos);
  rpdhmm::Obstacle flat{Eigen::VectorXd::Zero(2), 0.0};
  EXPECT_NE(bad({flat}, {}).find("a finite radius > 0, got 0 in obstacle 0"), std::string::npos);
  rpdhmm::Obstacle nan{Eigen::VectorXd::Constant(2, std::nan("")), 1.0};
  EXPECT_NE(bad({nan}, {}).find("finite obstacle centres"), std::string::npos);
  rpdhmm::Conditions start;  // the start fixed inside an obstacle
  for (Index i = 0; i < m; ++i) start.equalities.push_back({0, 0, i, plain.mean()(0, i)});
  rpdhmm::Obstacle on_start{plain.mean().row(0).transpose(), 0.5};
  EXPECT_NE(bad({on_start}, start).find("obstacles clear of the fixed frames"), std::string::npos);
  rpdhmm::ClearanceOptions opt;
  opt.max_rounds = 0;
  EXPECT_NE(message_of([&] {
              TrajectorySystem::keep_clear(w, p.means, p.precisions, full, {}, far, nullptr, opt);
            }).find("argument 'max_rounds': expected an integer >= 1"),
            std::string::npos);
}
