#include "test_support.hpp"
#include "rpdhmm/hmm.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>

#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <string>

using rpdhmm::CovarianceType;
using rpdhmm::ForwardAlgorithm;
using rpdhmm::HmmParams;
using rpdhmm::Index;
using rpdhmm::IndexVector;
using rpdhmm::RowMatrixXd;
using rpdhmm::VectorXd;

namespace {

using rpdhmm_test::message_of;
using rpdhmm_test::random_matrix;

const double kNegInf = -std::numeric_limits<double>::infinity();

HmmParams random_model(Index N, Index D, CovarianceType type, bool skip, bool end,
                       std::mt19937& gen) {
  std::uniform_real_distribution<double> u(0.2, 0.8);
  HmmParams p;
  p.covariance_type = type;
  p.allow_skip = skip;
  p.end_in_last_state = end;
  p.means = random_matrix(gen, N, D);
  if (type == CovarianceType::kFull) {
    p.covars.resize(N * D, D);
    for (Index i = 0; i < N; ++i) {
      const RowMatrixXd a = random_matrix(gen, D, D, 0.5);
      p.covars.middleRows(i * D, D) = a * a.transpose() + 0.3 * RowMatrixXd::Identity(D, D);
    }
  } else {
    p.covars = (random_matrix(gen, N, D, 0.5).array().square() + 0.3).matrix();
  }
  p.transitions.setZero(N, 3);
  for (Index i = 0; i < N; ++i) {
    if (i == N - 1) {
      p.transitions(i, 0) = 1.0;
    } else if (skip && i + 2 < N) {
      const double a = u(gen), b = u(gen), c = u(gen), s = a + b + c;
      p.transitions.row(i) << a / s, b / s, c / s;
    } else {
      const double a = u(gen);
      p.transitions.row(i) << a, 1.0 - a, 0.0;
    }
  }
  return p;
}

double log_gauss(const HmmParams& p, Index i, const RowMatrixXd& X, Index t) {
  const Index D = p.dim();
  Eigen::MatrixXd S(D, D);
  if (p.covariance_type == CovarianceType::kFull)
    S = p.covars.middleRows(i * D, D);
  else
    S = p.covars.row(i).transpose().asDiagonal();
  const Eigen::VectorXd d = (X.row(t) - p.means.row(i)).transpose();
  const double q = d.dot(S.ldlt().solve(d));
  return -0.5 * (D * std::log(2 * M_PI) + std::log(S.determinant()) + q);
}

double log_trans(const HmmParams& p, Index i, Index j) {
  const Index k = j - i;
  if (k < 0 || k > 2) return kNegInf;
  const double a = p.transitions(i, k);
  return a > 0 ? std::log(a) : kNegInf;
}

// Every state path: log-sum and max of log P(X, q).
void brute_force(const HmmParams& p, const RowMatrixXd& X, double* sum, double* best,
                 std::vector<Index>* best_path) {
  const Index N = p.n_states(), T = X.rows();
  std::vector<Index> q(static_cast<size_t>(T), 0);
  double mx = kNegInf;
  std::vector<double> terms;
  std::function<void(Index, double)> rec = [&](Index t, double lp) {
    if (lp == kNegInf) return;
    if (t == T) {
      if (p.end_in_last_state && q[T - 1] != N - 1) return;
      terms.push_back(lp);
      if (lp > mx) {
        mx = lp;
        *best_path = q;
      }
      return;
    }
    for (Index j = 0; j < N; ++j) {
      if (t == 0 && j != 0) continue;
      const double tr = t == 0 ? 0.0 : log_trans(p, q[t - 1], j);
      q[t] = j;
      rec(t + 1, lp + tr + log_gauss(p, j, X, t));
    }
  };
  rec(0, 0.0);
  *best = mx;
  double s = 0.0;
  for (double v : terms) s += std::exp(v - mx);
  *sum = mx + std::log(s);
}

IndexVector lengths_of(std::initializer_list<Index> l) {
  IndexVector v(static_cast<Index>(l.size()));
  Index k = 0;
  for (Index x : l) v[k++] = x;
  return v;
}

IndexVector lengths_of(const std::vector<Index>& l) {
  IndexVector v(static_cast<Index>(l.size()));
  for (size_t i = 0; i < l.size(); ++i) v[static_cast<Index>(i)] = l[i];
  return v;
}

// Sequences of the given lengths, concatenated: frame t of a sequence of T
// frames is f(t / T, row), which fills the row of D features.
template <class F>
RowMatrixXd curves(const std::vector<Index>& lens, Index D, F f) {
  Index total = 0;
  for (Index l : lens) total += l;
  RowMatrixXd X(total, D);
  for (Index row = 0, k = 0; k < static_cast<Index>(lens.size()); ++k)
    for (Index t = 0; t < lens[k]; ++t, ++row) {
      Eigen::RowVectorXd x(D);
      f(static_cast<double>(t) / lens[k], x);
      X.row(row) = x;
    }
  return X;
}

}  // namespace

TEST(Hmm, MinSequenceLength) {
  EXPECT_EQ(rpdhmm::min_sequence_length(5, false, true), 5);
  EXPECT_EQ(rpdhmm::min_sequence_length(5, true, true), 3);  // 1 -> 3 -> 5
  EXPECT_EQ(rpdhmm::min_sequence_length(4, true, true), 3);  // 1 -> 3 -> 4
  EXPECT_EQ(rpdhmm::min_sequence_length(5, false, false), 1);
  EXPECT_EQ(rpdhmm::min_sequence_length(1, false, true), 1);
}

TEST(Hmm, ForwardAndViterbiEqualBruteForce) {
  std::mt19937 gen(11);
  int cases = 0;
  for (const auto type : {CovarianceType::kFull, CovarianceType::kDiagonal})
    for (const bool skip : {false, true})
      for (const bool end : {true, false})
        for (Index N = 1; N <= 4; ++N)
          for (Index T = rpdhmm::min_sequence_length(N, skip, end); T <= 7; T += 2) {
            const Index D = 2 + (N % 2);
            const HmmParams p = random_model(N, D, type, skip, end, gen);
            const RowMatrixXd X = random_matrix(gen, T, D);
            double sum = 0, best = 0;
            std::vector<Index> path;
            brute_force(p, X, &sum, &best, &path);
            const IndexVector len = lengths_of({T});
            for (const auto alg : {ForwardAlgorithm::kScaled, ForwardAlgorithm::kLog}) {
              const VectorXd ll = rpdhmm::log_likelihoods(p, X, len, 1, alg);
              EXPECT_NEAR(ll[0], sum, 1e-10 * std::abs(sum)) << N << " " << T << " " << skip;
              const auto post = rpdhmm::posteriors(p, X, len, 1, alg);
              EXPECT_NEAR(post.log_likelihoods[0], sum, 1e-10 * std::abs(sum));
              for (Index t = 0; t < T; ++t) EXPECT_NEAR(post.posteriors.row(t).sum(), 1.0, 1e-12);
            }
            const auto al = rpdhmm::viterbi(p, X, len);
            EXPECT_NEAR(al.log_likelihoods[0], best, 1e-10 * std::abs(best));
            for (Index t = 0; t < T; ++t) EXPECT_EQ(al.states[t], path[t]);
            EXPECT_EQ(al.durations.sum(), T);
            ++cases;
          }
  EXPECT_GT(cases, 40);
}

TEST(Hmm, ScaledFallsBackToLogSpaceOnOutliers) {
  std::mt19937 gen(5);
  HmmParams p = random_model(6, 3, CovarianceType::kFull, false, true, gen);
  for (Index i = 0; i < 6; ++i) p.means(i, 0) = 10.0 * i;
  RowMatrixXd X = random_matrix(gen, 60, 3);
  for (Index t = 0; t < 60; ++t) X(t, 0) += 10.0 * (t / 10);
  X(30, 0) = 1e4;  // every state explains this frame with a density far below 1e-250
  X(31, 1) = -3e3;
  const IndexVector len = lengths_of({60});
  const VectorXd a = rpdhmm::log_likelihoods(p, X, len, 1, ForwardAlgorithm::kScaled);
  const VectorXd b = rpdhmm::log_likelihoods(p, X, len, 1, ForwardAlgorithm::kLog);
  EXPECT_NEAR(a[0], b[0], 1e-10 * std::abs(b[0]));
  const auto pa = rpdhmm::posteriors(p, X, len, 1, ForwardAlgorithm::kScaled);
  const auto pb = rpdhmm::posteriors(p, X, len, 1, ForwardAlgorithm::kLog);
  // log P ~ -2.5e7 here: exp(log alpha + log beta - log P) in log space is
  // only good to a few ulps of |log P|.
  EXPECT_LT((pa.posteriors - pb.posteriors).cwiseAbs().maxCoeff(), 1e-14 * std::abs(b[0]));
  // The paths through the outlier frames' weak nodes would dominate in the
  // scaled recursion, so log space decides, with the same few ulps of |log P|.
  for (Index t = 0; t < 60; ++t)
    EXPECT_NEAR(pa.posteriors.row(t).sum(), 1.0, 1e-14 * std::abs(b[0]));
  // Each result says how it was computed.
  const auto in_log = static_cast<Index>(rpdhmm::Recursion::kLog);
  ASSERT_EQ(pa.recursions.size(), 1);
  EXPECT_EQ(pa.recursions[0], in_log);
  EXPECT_EQ(pb.recursions[0], in_log);

  // Frame 0 can only be in state 1, whose density there is ~e^-800 of state
  // 2's: a scaled recursion offset by the largest density of all states
  // would underflow. Its offset is that of the states a path can occupy
  // (state 1 alone), so it stands.
  HmmParams w;
  w.covariance_type = CovarianceType::kDiagonal;
  w.means = RowMatrixXd::Zero(2, 1);
  w.covars.resize(2, 1);
  w.covars << 1.0, 1e4;
  w.transitions.resize(2, 3);
  w.transitions << 0.5, 0.5, 0.0, 1.0, 0.0, 0.0;
  RowMatrixXd y(3, 1);
  y << 40.0, 1.0, 2.0;
  double sum = 0, best = 0;
  std::vector<Index> path;
  brute_force(w, y, &sum, &best, &path);
  const IndexVector ly = lengths_of({3});
  EXPECT_NEAR(rpdhmm::log_likelihoods(w, y, ly)[0], sum, 1e-10 * std::abs(sum));
  const auto py = rpdhmm::posteriors(w, y, ly);
  EXPECT_NEAR(py.log_likelihoods[0], sum, 1e-10 * std::abs(sum));
  EXPECT_NEAR(py.posteriors(0, 0), 1.0, 1e-12);
  EXPECT_TRUE(py.posteriors.allFinite());
  EXPECT_EQ(py.recursions[0], static_cast<Index>(rpdhmm::Recursion::kScaled));
}

// Sequences that follow the model's states, for every N up to past the
// largest whose recursions keep their rows in registers (20) and lengths that
// are and are not multiples of the packets (4 frames) and tiles (64 frames):
// the scaled recursion agrees with log space.
TEST(Hmm, ScaledEqualsLogSpaceForAllStateCounts) {
  std::mt19937 gen(17);
  std::normal_distribution<double> noise(0.0, 0.3);
  for (const auto type : {CovarianceType::kFull, CovarianceType::kDiagonal})
    for (const bool skip : {false, true})
      for (const bool end : {false, true})
        for (const Index N : {1, 3, 4, 5, 8, 9, 12, 13, 16, 17, 20, 21, 24}) {
          const Index D = 3;
          HmmParams p = random_model(N, D, type, skip, end, gen);
          for (Index i = 0; i < N; ++i) p.means.row(i) += RowMatrixXd::Constant(1, D, 3.0 * i);
          std::vector<Index> lens;
          for (const Index T : {N + 1, N + 6, 3 * N + 2, 64 + N, Index{131}})
            lens.push_back(std::max(T, rpdhmm::min_sequence_length(N, skip, end)));
          Index total = 0;
          for (const Index T : lens) total += T;
          RowMatrixXd X(total, D);
          IndexVector len(static_cast<Index>(lens.size()));
          for (Index l = 0, row = 0; l < len.size(); ++l) {
            const Index T = lens[static_cast<size_t>(l)];
            len[l] = T;
            for (Index t = 0; t < T; ++t, ++row) {
              const Index i = std::min(N - 1, t * N / T);
              for (Index d = 0; d < D; ++d) X(row, d) = p.means(i, d) + noise(gen);
            }
          }
          const VectorXd a = rpdhmm::log_likelihoods(p, X, len, 1, ForwardAlgorithm::kScaled);
          const VectorXd b = rpdhmm::log_likelihoods(p, X, len, 1, ForwardAlgorithm::kLog);
          const auto pa = rpdhmm::posteriors(p, X, len, 2, ForwardAlgorithm::kScaled);
          const auto pb = rpdhmm::posteriors(p, X, len, 1, ForwardAlgorithm::kLog);
          Index kept = 0;  // sequences the scaled recursion kept
          for (Index l = 0; l < len.size(); ++l) {
            EXPECT_NEAR(a[l], b[l], 1e-12 * std::abs(b[l])) << N << " " << skip << " " << end;
            EXPECT_NEAR(pa.log_likelihoods[l], b[l], 1e-12 * std::abs(b[l]));
            EXPECT_EQ(pb.recursions[l], static_cast<Index>(rpdhmm::Recursion::kLog));
            if (pa.recursions[l] == static_cast<Index>(rpdhmm::Recursion::kScaled)) {
              ++kept;
            } else {  // the same log-space computation as pb's
              EXPECT_EQ(pa.recursions[l], static_cast<Index>(rpdhmm::Recursion::kLog));
              EXPECT_EQ(pa.log_likelihoods[l], pb.log_likelihoods[l]);
            }
          }
          EXPECT_GT(kept, 0) << N << " " << skip << " " << end;
          EXPECT_LT((pa.posteriors - pb.posteriors).cwiseAbs().maxCoeff(), 1e-9)
              << N << " " << skip << " " << end;
          for (Index t = 0; t < total; ++t)
            EXPECT_NEAR(pa.posteriors.row(t).sum(), 1.0, 1e-12);
        }
}

// Sequences held apart score as their concatenation does, bit for bit, with
// any row stride; a bad one is named.
TEST(Hmm, ScoresOfSequencesHeldApartEqualThoseOfTheirConcatenation) {
  using rpdhmm::SequenceView;
  using Stride = Eigen::OuterStride<>;
  std::mt19937 gen(23);
  for (const bool skip : {false, true}) {
    const HmmParams p = random_model(7, 3, CovarianceType::kFull, skip, true, gen);
    const RowMatrixXd X = random_matrix(gen, 300, 3);
    const IndexVector len = lengths_of({40, 95, 7, 158});
    // Every other row of a wider matrix: the same frames at stride 6, NaN
    // between them (read, they would fail the check or the scores).
    RowMatrixXd wide =
        RowMatrixXd::Constant(600, 3, std::numeric_limits<double>::quiet_NaN());
    for (Index t = 0; t < 300; ++t) wide.row(2 * t) = X.row(t);
    for (const auto alg : {ForwardAlgorithm::kScaled, ForwardAlgorithm::kLog}) {
      const VectorXd whole = rpdhmm::log_likelihoods(p, X, len, 1, alg);
      std::vector<SequenceView> apart, strided;  // grown without reserve: views copy freely
      for (Index l = 0, row = 0; l < len.size(); row += len[l], ++l) {
        apart.emplace_back(X.data() + row * 3, len[l], 3, Stride(3));
        strided.emplace_back(wide.data() + 2 * row * 3, len[l], 3, Stride(6));
      }
      for (const int threads : {1, 3}) {
        const VectorXd a = rpdhmm::log_likelihoods(p, apart, threads, alg);
        ASSERT_EQ(a.size(), whole.size());
        for (Index l = 0; l < a.size(); ++l) EXPECT_EQ(a[l], whole[l]);
      }
      const VectorXd s = rpdhmm::log_likelihoods(p, strided, 2, alg);
      for (Index l = 0; l < s.size(); ++l) EXPECT_EQ(s[l], whole[l]);
    }
    // 3 frames: fewer than a path through 7 states needs (4 with skips, 7 without).
    std::vector<SequenceView> bad{SequenceView(X.data(), 40, 3, Stride(3)),
                                  SequenceView(X.data(), 3, 3, Stride(3))};
    EXPECT_NE(message_of([&] { rpdhmm::log_likelihoods(p, bad); })
                  .find(std::string("expected sequences of at least ") + (skip ? "4" : "7") +
                        " frames (a path through all 7 states"),
              std::string::npos);
    EXPECT_NE(message_of([&] { rpdhmm::log_likelihoods(p, bad); }).find("3 frames in sequence 1"),
              std::string::npos);
    std::vector<SequenceView> narrow{SequenceView(X.data(), 40, 2, Stride(3))};
    EXPECT_NE(message_of([&] { rpdhmm::log_likelihoods(p, narrow); })
                  .find("expected (T, D) arrays of feature frames with D = 3, got shape (40, 2) "
                        "for sequence 0"),
              std::string::npos);
    RowMatrixXd nan = X.topRows(40);
    nan(12, 1) = std::numeric_limits<double>::quiet_NaN();
    std::vector<SequenceView> with_nan{SequenceView(X.data(), 40, 3, Stride(3)),
                                       SequenceView(nan.data(), 40, 3, Stride(3))};
    EXPECT_NE(message_of([&] { rpdhmm::log_likelihoods(p, with_nan); })
                  .find("row 12 of sequence 1"),
              std::string::npos);
    std::vector<SequenceView> empty_one{SequenceView(X.data(), 0, 3, Stride(3))};
    EXPECT_NE(message_of([&] { rpdhmm::log_likelihoods(p, empty_one); })
                  .find("expected sequences of at least one frame, got 0 frames in sequence 0"),
              std::string::npos);
    EXPECT_NE(message_of([&] {
                rpdhmm::log_likelihoods(p, std::vector<SequenceView>{});
              }).find("at least one sequence"),
              std::string::npos);
  }
}

TEST(Hmm, EmNeverDecreasesAndIsThreadIndependent) {
  std::mt19937 gen(3);
  const Index N = 5, D = 3;
  std::vector<Index> lens = {40, 55, 31, 70, 48, 66, 38};
  Index total = 0;
  for (Index l : lens) total += l;
  RowMatrixXd X(total, D);
  Index row = 0;
  std::normal_distribution<double> n(0.0, 0.3);
  for (Index T : lens)
    for (Index t = 0; t < T; ++t, ++row) {
      const double s = static_cast<double>(t) / T;
      X.row(row) << std::sin(3 * s) + n(gen), s * s + n(gen), n(gen);
    }
  IndexVector len(static_cast<Index>(lens.size()));
  for (size_t i = 0; i < lens.size(); ++i) len[static_cast<Index>(i)] = lens[i];
  for (const auto type : {CovarianceType::kFull, CovarianceType::kDiagonal}) {
    const HmmParams init = rpdhmm::uniform_segmentation(X, len, N, type, true, true, 1e-3);
    rpdhmm::EmOptions o;
    o.n_iter = 25;
    o.tol = -std::numeric_limits<double>::infinity();
    const auto r1 = rpdhmm::fit_em(init, X, len, o);
    ASSERT_EQ(r1.log_likelihoods.size(), 26u);
    EXPECT_EQ(r1.n_iter, 25);
    EXPECT_FALSE(r1.converged);
    for (size_t k = 1; k < r1.log_likelihoods.size(); ++k)
      EXPECT_GE(r1.log_likelihoods[k],
                r1.log_likelihoods[k - 1] - 1e-9 * std::abs(r1.log_likelihoods[k - 1]));
    o.n_threads = 3;
    const auto r3 = rpdhmm::fit_em(init, X, len, o);
    for (size_t k = 0; k < r1.log_likelihoods.size(); ++k)
      EXPECT_NEAR(r1.log_likelihoods[k], r3.log_likelihoods[k],
                  1e-12 * std::abs(r1.log_likelihoods[k]));
    EXPECT_LE((r1.params.means - r3.params.means).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LE((r1.params.covars - r3.params.covars).cwiseAbs().maxCoeff(), 1e-12);
    // The last history entry is the likelihood of the returned model.
    const double score = rpdhmm::log_likelihoods(r1.params, X, len).sum();
    EXPECT_NEAR(score, r1.log_likelihoods.back(), 1e-10 * std::abs(score));
    o.tol = 1e-3;
    o.n_iter = 500;
    const auto rc = rpdhmm::fit_em(init, X, len, o);
    EXPECT_TRUE(rc.converged);
    EXPECT_LT(rc.n_iter, 500);
  }
}

TEST(Hmm, EighteenStatesFromTwoSequencesStayPositiveDefinite) {
  std::mt19937 gen(9);
  const Index D = 6;
  const IndexVector len = lengths_of({30, 34});
  const RowMatrixXd X = random_matrix(gen, 64, D);
  const HmmParams init =
      rpdhmm::uniform_segmentation(X, len, 18, CovarianceType::kFull, false, true, 1e-3);
  const auto r = rpdhmm::fit_em(init, X, len);
  for (Index i = 0; i < 18; ++i) {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(r.params.covars.middleRows(i * D, D));
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0) << "state " << i;
  }
}

TEST(Hmm, CovarianceFloorIsRelativeToFeatureVariance) {
  HmmParams p;
  p.means = RowMatrixXd::Zero(1, 2);
  p.covars.resize(2, 2);
  p.covars << 4.0, 4.0, 4.0, 4.0;  // singular
  p.transitions = RowMatrixXd::Zero(1, 3);
  p.transitions(0, 0) = 1.0;
  VectorXd v(2);
  v << 100.0, 1.0;
  rpdhmm::apply_covariance_floor(p, v, 0.01);
  Eigen::MatrixXd S = p.covars;
  const Eigen::MatrixXd C = Eigen::VectorXd(v.cwiseSqrt().cwiseInverse()).asDiagonal() * S *
                            Eigen::VectorXd(v.cwiseSqrt().cwiseInverse()).asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(C);
  EXPECT_NEAR(eig.eigenvalues().minCoeff(), 0.01, 1e-12);
  // A covariance that satisfies the floor is left unchanged.
  HmmParams q = p;
  q.covars << 5.0, 0.1, 0.1, 2.0;
  const RowMatrixXd before = q.covars;
  rpdhmm::apply_covariance_floor(q, v, 0.01);
  EXPECT_EQ(q.covars, before);
  HmmParams d = p;
  d.covariance_type = CovarianceType::kDiagonal;
  d.covars.resize(1, 2);
  d.covars << 0.5, 0.5;
  rpdhmm::apply_covariance_floor(d, v, 0.01);
  EXPECT_DOUBLE_EQ(d.covars(0, 0), 1.0);
  EXPECT_DOUBLE_EQ(d.covars(0, 1), 0.5);
}

TEST(Hmm, EmptyStatesKeepTheirParameters) {
  std::mt19937 gen(1);
  // State 1 has self-loop 1: states 2 and 3 are never reached without an end constraint.
  HmmParams p = random_model(3, 2, CovarianceType::kFull, false, false, gen);
  p.transitions.row(0) << 1.0, 0.0, 0.0;
  const RowMatrixXd X = random_matrix(gen, 20, 2);
  rpdhmm::EmOptions o;
  o.n_iter = 3;
  o.covar_floor = 0.0;
  const auto r = rpdhmm::fit_em(p, X, lengths_of({20}), o);
  EXPECT_EQ(r.params.means.row(2), p.means.row(2));
  EXPECT_EQ(r.params.covars.middleRows(4, 2), p.covars.middleRows(4, 2));
  EXPECT_TRUE(r.params.means.allFinite() && r.params.covars.allFinite());
}

TEST(Hmm, DurationsFromViterbi) {
  // Well separated states: the alignment is the segmentation of the data.
  HmmParams p;
  p.covariance_type = CovarianceType::kDiagonal;
  p.means.resize(3, 1);
  p.means << 0.0, 10.0, 20.0;
  p.covars = RowMatrixXd::Ones(3, 1);
  p.transitions.resize(3, 3);
  p.transitions << 0.8, 0.2, 0, 0.8, 0.2, 0, 1, 0, 0;
  RowMatrixXd X(12, 1);
  X << 0, 0, 0, 10, 10, 20, 0, 0, 10, 10, 10, 20;
  const auto al = rpdhmm::viterbi(p, X, lengths_of({6, 6}));
  EXPECT_EQ(al.durations.row(0), (rpdhmm::RowMatrixXi(1, 3) << 3, 2, 1).finished());
  EXPECT_EQ(al.durations.row(1), (rpdhmm::RowMatrixXi(1, 3) << 2, 3, 1).finished());
#pragma GCC diagnostic push  // average_durations is deprecated, its tests stay until it goes
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
  const VectorXd d = rpdhmm::average_durations(al.durations);
  EXPECT_DOUBLE_EQ(d[0], 2.5);
  EXPECT_DOUBLE_EQ(d[1], 2.5);
  EXPECT_DOUBLE_EQ(d[2], 1.0);
#pragma GCC diagnostic pop
}

TEST(Hmm, LongSequenceHasFiniteLikelihood) {
  std::mt19937 gen(2);
  const HmmParams p = random_model(10, 6, CovarianceType::kFull, false, true, gen);
  const Index T = 200000;
  const RowMatrixXd X = random_matrix(gen, T, 6);
  const VectorXd ll = rpdhmm::log_likelihoods(p, X, lengths_of({T}));
  EXPECT_TRUE(std::isfinite(ll[0]));
  EXPECT_LT(ll[0], 0.0);
}

TEST(Hmm, BadInputIsRejectedWithClearMessages) {
  std::mt19937 gen(4);
  const HmmParams p = random_model(4, 2, CovarianceType::kFull, false, true, gen);
  const RowMatrixXd X = random_matrix(gen, 10, 2);
  auto ll = [&](const HmmParams& q, const RowMatrixXd& x, const IndexVector& len) {
    return message_of([&] { rpdhmm::log_likelihoods(q, x, len); });
  };
  EXPECT_NE(ll(p, X, lengths_of({7, 3})).find("sequences of at least 4 frames"), std::string::npos);
  EXPECT_NE(ll(p, X, lengths_of({7, 3})).find("3 frames in sequence 1"), std::string::npos);
  EXPECT_NE(ll(p, X, lengths_of({5, 4})).find("sum to len(X) = 10"), std::string::npos);
  EXPECT_NE(ll(p, X, lengths_of({})).find("argument 'lengths'"), std::string::npos);
  EXPECT_NE(ll(p, random_matrix(gen, 10, 3), lengths_of({10})).find("D = 2"), std::string::npos);
  RowMatrixXd Xn = X;
  Xn(6, 1) = std::nan("");
  EXPECT_NE(ll(p, Xn, lengths_of({10})).find("row 6"), std::string::npos);
  HmmParams q = p;
  q.covars.middleRows(2, 2) << 1.0, 2.0, 2.0, 1.0;
  EXPECT_NE(ll(q, X, lengths_of({10})).find("not positive definite for state 1"),
            std::string::npos);
  q = p;
  q.transitions(1, 2) = 0.1;
  q.transitions(1, 0) -= 0.1;
  EXPECT_NE(ll(q, X, lengths_of({10})).find("skips not allowed"), std::string::npos);
  q = p;
  q.transitions(0, 0) += 0.5;
  EXPECT_NE(ll(q, X, lengths_of({10})).find("sum to 1"), std::string::npos);
  q = p;
  q.means.resize(0, 2);
  EXPECT_NE(ll(q, X, lengths_of({10})).find("n_states >= 1"), std::string::npos);
  EXPECT_NE(message_of([&] {
              rpdhmm::uniform_segmentation(X, lengths_of({10}), 0, CovarianceType::kFull, false,
                                           true, 1e-3);
            }).find("argument 'n_states'"),
            std::string::npos);
  rpdhmm::EmOptions o;
  o.covar_floor = -1.0;
  EXPECT_NE(message_of([&] { rpdhmm::fit_em(p, X, lengths_of({10}), o); }).find("covar_floor"),
            std::string::npos);
  // Lengths whose int64 sum wraps around to len(X) = 10 are refused, not read
  // past the end of X.
  const Index big = Index{1} << 62;
  const std::string wrap = ll(p, X, lengths_of({big, big, big, big + 10}));
  EXPECT_NE(wrap.find("sum to len(X) = 10"), std::string::npos) << wrap;
  EXPECT_NE(wrap.find("sequence 0 of"), std::string::npos) << wrap;
  // A skip model scores shorter sequences: 1 -> 3 -> 4 in 3 frames.
  q = random_model(4, 2, CovarianceType::kFull, true, true, gen);
  EXPECT_EQ(ll(q, X, lengths_of({7, 3})), "no exception");
}

// Leave-one-out model l is one M-step on the other sequences from the model
// of all of them: exactly fit_em from that model on the others, n_iter + 1
// M-steps, whatever the topology and covariance type.
TEST(Hmm, LeaveOneOutEqualsEmOnTheOthersFromTheFullModel) {
  std::mt19937 gen(21);
  std::normal_distribution<double> n(0.0, 0.2);
  const std::vector<Index> lens = {30, 41, 25, 36};
  const RowMatrixXd X = curves(lens, 3, [&](double s, Eigen::Ref<Eigen::RowVectorXd> x) {
    x << 5.0 * s + n(gen), std::cos(2 * s) + n(gen), 100.0 + n(gen);
  });
  const Index total = X.rows(), D = X.cols();
  const IndexVector len = lengths_of(lens);
  for (const auto type : {CovarianceType::kFull, CovarianceType::kDiagonal})
    for (const bool skip : {false, true})
      for (const int refine : {0, 2}) {
        rpdhmm::EmOptions o;
        o.n_iter = 10;
        const HmmParams full =
            rpdhmm::fit_em(rpdhmm::uniform_segmentation(X, len, 4, type, skip, true, 1e-3), X,
                           len, o)
                .params;
        o.n_iter = refine;
        o.tol = -std::numeric_limits<double>::infinity();
        const auto loo = rpdhmm::leave_one_out(full, X, len, o);
        ASSERT_EQ(loo.size(), lens.size());
        for (Index l = 0; l < len.size(); ++l) {
          RowMatrixXd others(total - len[l], D);
          IndexVector others_len(len.size() - 1);
          for (Index j = 0, row = 0, k = 0, off = 0; j < len.size(); off += len[j], ++j) {
            if (j == l) continue;
            others.middleRows(row, len[j]) = X.middleRows(off, len[j]);
            row += len[j];
            others_len[k++] = len[j];
          }
          rpdhmm::EmOptions e = o;
          e.n_iter = refine + 1;
          const auto direct = rpdhmm::fit_em(full, others, others_len, e);
          const auto& p = loo[static_cast<size_t>(l)];
          EXPECT_EQ(p.n_iter, refine + 1);
          EXPECT_LE((p.params.means - direct.params.means).cwiseAbs().maxCoeff(), 1e-8);
          EXPECT_LE((p.params.covars - direct.params.covars).cwiseAbs().maxCoeff(), 1e-8);
          EXPECT_LE((p.params.transitions - direct.params.transitions).cwiseAbs().maxCoeff(),
                    1e-10);
        }
      }
  // One sequence leaves nothing to train on.
  const auto one = lengths_of({total});
  rpdhmm::EmOptions o;
  const HmmParams p = rpdhmm::uniform_segmentation(X, one, 3, CovarianceType::kFull, false,
                                                   true, 1e-3);
  const std::string msg = message_of([&] { rpdhmm::leave_one_out(p, X, one, o); });
  EXPECT_NE(msg.find("at least 2 sequences"), std::string::npos) << msg;
}

// EmOptions::final_estep = false skips only the forward pass that scores the
// parameters after the last M-step: the same parameters, n_iter M-steps, the
// history without its last entry, and converged false (the last tolerance
// check is that pass's). Runs stopped by tol and n_iter = 0 are unaffected.
TEST(Hmm, WithoutTheFinalEstepOnlyTheLastScoreIsMissing) {
  std::mt19937 gen(31);
  std::normal_distribution<double> n(0.0, 0.25);
  const std::vector<Index> lens = {35, 42, 28, 50};
  const RowMatrixXd X = curves(lens, 2, [&](double s, Eigen::Ref<Eigen::RowVectorXd> x) {
    x << std::sin(4 * s) + n(gen), 2.0 * s + n(gen);
  });
  const IndexVector len = lengths_of(lens);
  auto same_params = [](const HmmParams& a, const HmmParams& b) {
    return a.means == b.means && a.covars == b.covars && a.transitions == b.transitions;
  };
  EXPECT_TRUE(rpdhmm::EmOptions().final_estep);
  for (const auto type : {CovarianceType::kFull, CovarianceType::kDiagonal}) {
    const HmmParams init = rpdhmm::uniform_segmentation(X, len, 4, type, true, true, 1e-3);
    rpdhmm::EmOptions with, without;
    without.final_estep = false;
    with.tol = without.tol = -std::numeric_limits<double>::infinity();
    for (const int n_iter : {1, 4}) {
      with.n_iter = without.n_iter = n_iter;
      const auto a = rpdhmm::fit_em(init, X, len, with);
      const auto b = rpdhmm::fit_em(init, X, len, without);
      EXPECT_TRUE(same_params(a.params, b.params)) << "n_iter " << n_iter;
      EXPECT_EQ(a.n_iter, n_iter);
      EXPECT_EQ(b.n_iter, n_iter);
      EXPECT_FALSE(b.converged);
      ASSERT_EQ(a.log_likelihoods.size(), static_cast<size_t>(n_iter) + 1);
      ASSERT_EQ(b.log_likelihoods.size(), static_cast<size_t>(n_iter));
      for (size_t k = 0; k < b.log_likelihoods.size(); ++k)
        EXPECT_EQ(a.log_likelihoods[k], b.log_likelihoods[k]) << "k " << k;
      // log_likelihoods[0] is still the score of the initial model.
      EXPECT_NEAR(b.log_likelihoods[0], rpdhmm::log_likelihoods(init, X, len).sum(),
                  1e-10 * std::abs(b.log_likelihoods[0]));
    }
    // n_iter = 0: the one pass scores the initial model, skipped or not.
    with.n_iter = without.n_iter = 0;
    const auto a0 = rpdhmm::fit_em(init, X, len, with);
    const auto b0 = rpdhmm::fit_em(init, X, len, without);
    EXPECT_TRUE(same_params(b0.params, init));
    EXPECT_EQ(b0.n_iter, 0);
    ASSERT_EQ(b0.log_likelihoods.size(), 1u);
    EXPECT_EQ(a0.log_likelihoods[0], b0.log_likelihoods[0]);
    // A run stopped by tol ends on a pass that it needs: all the same.
    with.tol = without.tol = 1e-3;
    with.n_iter = without.n_iter = 500;
    const auto ac = rpdhmm::fit_em(init, X, len, with);
    const auto bc = rpdhmm::fit_em(init, X, len, without);
    ASSERT_TRUE(ac.converged);
    ASSERT_LT(ac.n_iter, 500);
    EXPECT_TRUE(bc.converged);
    EXPECT_EQ(bc.n_iter, ac.n_iter);
    EXPECT_EQ(bc.log_likelihoods, ac.log_likelihoods);
    EXPECT_TRUE(same_params(ac.params, bc.params));
    // Capped at the M-step whose score met tol: only the final pass sees it.
    with.n_iter = without.n_iter = ac.n_iter;
    const auto at = rpdhmm::fit_em(init, X, len, with);
    const auto bt = rpdhmm::fit_em(init, X, len, without);
    EXPECT_TRUE(at.converged);
    EXPECT_FALSE(bt.converged);
    EXPECT_EQ(bt.n_iter, ac.n_iter);
    EXPECT_EQ(bt.log_likelihoods.size(), static_cast<size_t>(ac.n_iter));
    EXPECT_TRUE(same_params(at.params, bt.params));
  }
}

// The returned parameters are still checked without the final pass: a
// covariance made singular by the last M-step (covar_floor = 0) is refused.
TEST(Hmm, WithoutTheFinalEstepASingularCovarianceIsStillRefused) {
  std::mt19937 gen(32);
  RowMatrixXd X = random_matrix(gen, 24, 2);
  X.col(1).setConstant(1.0);
  const IndexVector len = lengths_of({12, 12});
  const HmmParams init =
      rpdhmm::uniform_segmentation(X, len, 3, CovarianceType::kDiagonal, false, true, 1e-3);
  for (const bool final_estep : {true, false}) {
    rpdhmm::EmOptions o;
    o.n_iter = 1;
    o.covar_floor = 0.0;
    o.final_estep = final_estep;
    const std::string msg = message_of([&] { rpdhmm::fit_em(init, X, len, o); });
    EXPECT_NE(msg.find("after an M-step"), std::string::npos)
        << "final_estep " << final_estep << ": " << msg;
  }
}
