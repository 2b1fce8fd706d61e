#include "test_support.hpp"
#include "rpdhmm/frames.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <string>

using rpdhmm::Anchoring;
using rpdhmm::DeltaWindows;
using rpdhmm::Frame;
using rpdhmm::FrameType;
using rpdhmm::Index;
using rpdhmm::RowMatrixXd;
using rpdhmm::StartPin;
using rpdhmm::VectorXd;

namespace {

using rpdhmm_test::message_of;
using rpdhmm_test::random_matrix;

VectorXd vec(std::initializer_list<double> v) {
  VectorXd out(static_cast<Index>(v.size()));
  Index i = 0;
  for (double x : v) out(i++) = x;
  return out;
}

const VectorXd kNone;

// A random symmetric positive-definite D x D matrix.
RowMatrixXd random_spd(Index D, std::mt19937& gen) {
  const RowMatrixXd A = random_matrix(gen, D, D);
  return A * A.transpose() + RowMatrixXd::Identity(D, D);
}

}  // namespace

TEST(Frames, TypeNamesRoundTrip) {
  for (FrameType t : {FrameType::C1, FrameType::C2, FrameType::C3, FrameType::C4, FrameType::C5,
                      FrameType::C6})
    EXPECT_EQ(rpdhmm::parse_frame_type(rpdhmm::frame_type_name(t)), t);
  EXPECT_NE(message_of([] { rpdhmm::parse_frame_type("C7"); }).find("argument 'type'"),
            std::string::npos);
  EXPECT_TRUE(rpdhmm::frame_needs_reference(FrameType::C1));
  EXPECT_FALSE(rpdhmm::frame_needs_reference(FrameType::C4));
  EXPECT_TRUE(rpdhmm::frame_needs_reference(FrameType::C5));
  EXPECT_EQ(rpdhmm::frame_reference_count(FrameType::C3), 0);
  EXPECT_EQ(rpdhmm::frame_reference_count(FrameType::C2), 1);
  EXPECT_EQ(rpdhmm::frame_reference_count(FrameType::C5), 2);
  EXPECT_EQ(rpdhmm::frame_reference_count(FrameType::C6), 2);
  EXPECT_EQ(rpdhmm::parse_anchoring("paper"), Anchoring::Paper);
  EXPECT_EQ(rpdhmm::parse_start_pin("state"), StartPin::State);
  EXPECT_THROW(rpdhmm::parse_start_pin("first"), std::invalid_argument);
}

TEST(Frames, C1FlipsOnlyWhenTheStartIsOnTheNegativeSide) {
  const VectorXd x1 = vec({100, 60});
  const Frame flipped = rpdhmm::make_frame(FrameType::C1, x1, vec({200, 50}), kNone);
  ASSERT_TRUE(flipped.valid);
  EXPECT_EQ(flipped.R(0, 0), -1.0);
  EXPECT_EQ(flipped.R(1, 1), 1.0);
  EXPECT_EQ(flipped.origin, vec({200, 50}));
  const RowMatrixXd p = rpdhmm::to_intrinsic(flipped, x1.transpose());
  EXPECT_GT(p(0, 0), 0.0);
  const Frame kept = rpdhmm::make_frame(FrameType::C1, x1, vec({40, 70}), kNone);
  EXPECT_TRUE(kept.R.isIdentity(0.0));
  // A reference at the start itself: no flip, the frame is C3's.
  const Frame same = rpdhmm::make_frame(FrameType::C1, x1, x1, kNone);
  const Frame c3 = rpdhmm::make_frame(FrameType::C3, x1, kNone, kNone);
  EXPECT_TRUE(same.valid);
  EXPECT_EQ(same.R, c3.R);
  EXPECT_EQ(same.origin, c3.origin);
  // 3-D: the first axis flips, the vertical stays.
  const Frame f3 = rpdhmm::make_frame(FrameType::C1, vec({0, 1, 2}), vec({1, 0, 0}), kNone);
  EXPECT_EQ(f3.R(0, 0), -1.0);
  EXPECT_EQ(f3.R(2, 2), 1.0);
}

// Rz(psi) written out by hand for the angles of the heading tests.
RowMatrixXd rz(double cos_psi, double sin_psi) {
  RowMatrixXd R(3, 3);
  R << cos_psi, -sin_psi, 0, sin_psi, cos_psi, 0, 0, 0, 1;
  return R;
}

TEST(Frames, C1WithAHeadingTurnsItsAxesAboutTheVertical) {
  const double pi = std::acos(-1.0), h = std::sqrt(3.0) / 2;
  const VectorXd xr = vec({1, 2, 0.5});
  // psi = 30 degrees: x' = (cos 30, sin 30, 0), y' = (-sin 30, cos 30, 0), z' = z.
  const RowMatrixXd r30 = rz(h, 0.5);
  // The start in front of the object (+x' side, to its left, above it): no flip.
  const VectorXd front = xr + r30 * vec({2, 1, 0.3});
  const Frame f = rpdhmm::make_frame(FrameType::C1, front, xr, kNone, pi / 6);
  ASSERT_TRUE(f.valid);
  EXPECT_LT((f.R - r30).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_EQ(f.origin, xr);
  EXPECT_NEAR(f.R.determinant(), 1.0, 1e-15);
  const RowMatrixXd p = rpdhmm::to_intrinsic(f, front.transpose());
  EXPECT_LT((p - RowMatrixXd(vec({2, 1, 0.3}).transpose())).cwiseAbs().maxCoeff(), 1e-14);
  // Behind it (-x' side): x' flips, R = Rz(30) diag(-1, 1, 1), det -1, and the
  // start lies at +x' again.
  const VectorXd behind = xr + r30 * vec({-2, 1, 0.3});
  const Frame b = rpdhmm::make_frame(FrameType::C1, behind, xr, kNone, pi / 6);
  RowMatrixXd r30_flipped(3, 3);
  r30_flipped << -h, -0.5, 0, -0.5, h, 0, 0, 0, 1;
  EXPECT_LT((b.R - r30_flipped).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_NEAR(b.R.determinant(), -1.0, 1e-15);
  const RowMatrixXd pb = rpdhmm::to_intrinsic(b, behind.transpose());
  EXPECT_LT((pb - RowMatrixXd(vec({2, 1, 0.3}).transpose())).cwiseAbs().maxCoeff(), 1e-14);
  // The flip is decided in the turned axes: this start lies at smaller world x
  // than the object, so the world's C1 flips, but in front of an object that
  // faces +y (psi = 90 degrees), so the turned one does not.
  const VectorXd west = xr + vec({-1, 0.5, 0});
  const Frame w90 = rpdhmm::make_frame(FrameType::C1, west, xr, kNone, pi / 2);
  EXPECT_LT((w90.R - rz(0, 1)).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_EQ(rpdhmm::make_frame(FrameType::C1, west, xr, kNone).R(0, 0), -1.0);
  const VectorXd south = xr + vec({1, -0.5, 0});
  const Frame s90 = rpdhmm::make_frame(FrameType::C1, south, xr, kNone, pi / 2);
  RowMatrixXd r90_flipped(3, 3);
  r90_flipped << 0, -1, 0, -1, 0, 0, 0, 0, 1;
  EXPECT_LT((s90.R - r90_flipped).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_NEAR(s90.R.determinant(), -1.0, 1e-15);
  const RowMatrixXd ps = rpdhmm::to_intrinsic(s90, south.transpose());
  EXPECT_LT((ps - RowMatrixXd(vec({0.5, -1, 0}).transpose())).cwiseAbs().maxCoeff(), 1e-15);
  // A start exactly on the object's y' z' plane is not flipped (strictly negative).
  const Frame on = rpdhmm::make_frame(FrameType::C1, xr + vec({0, 0, 1}), xr, kNone, pi / 6);
  EXPECT_LT((on.R - r30).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(Frames, NoHeadingIsTheWorldFrameBitForBitAndOnlyC1Turns) {
  std::mt19937 gen(17);
  for (Index m : {2, 3}) {
    for (int trial = 0; trial < 10; ++trial) {
      const VectorXd x1 = random_matrix(gen, m, 1, 50.0), xr = random_matrix(gen, m, 1, 50.0),
                     c = random_matrix(gen, m, 1, 50.0);
      for (FrameType t : {FrameType::C1, FrameType::C2, FrameType::C3, FrameType::C4}) {
        const Frame plain = rpdhmm::make_frame(t, x1, xr, c);
        const Frame none = rpdhmm::make_frame(t, x1, xr, c, rpdhmm::kNoHeading);
        EXPECT_EQ(none.R, plain.R);
        EXPECT_EQ(none.origin, plain.origin);
        if (m == 3 && t != FrameType::C1) {
          const Frame ignored = rpdhmm::make_frame(t, x1, xr, c, 0.7);
          EXPECT_EQ(ignored.R, plain.R) << rpdhmm::frame_type_name(t);
          EXPECT_EQ(ignored.origin, plain.origin);
        }
      }
    }
  }
}

TEST(Frames, CandidateHeadingsMatchOneFrameAtATime) {
  std::mt19937 gen(19);
  const auto w = DeltaWindows::standard();
  const RowMatrixXd x = random_matrix(gen, 9, 3, 20.0);
  const RowMatrixXd cands = random_matrix(gen, 4, 3, 20.0);
  const VectorXd headings = vec({0.3, std::numeric_limits<double>::quiet_NaN(), -2.5, 4.0});
  const VectorXd x1 = x.row(0).transpose(), center = vec({0, 0, 0});
  const RowMatrixXd xi = w.features(x);
  const auto frames = rpdhmm::candidate_frames(FrameType::C1, x1, cands, center, headings);
  const auto cf = rpdhmm::candidate_features(FrameType::C1, xi, x1, cands, center, w, headings);
  const auto plain = rpdhmm::candidate_features(FrameType::C1, xi, x1, cands, center, w);
  for (Index c = 0; c < 4; ++c) {
    const Frame f = rpdhmm::make_frame(FrameType::C1, x1, cands.row(c).transpose(), center,
                                       headings(c));
    EXPECT_EQ(frames[static_cast<size_t>(c)].R, f.R);
    const RowMatrixXd one = rpdhmm::features_to_intrinsic(f, xi, w);
    EXPECT_EQ(cf.features.middleRows(c * xi.rows(), xi.rows()), one);
  }
  // The candidate without a heading is the world's C1, bit for bit.
  EXPECT_EQ(cf.features.middleRows(xi.rows(), xi.rows()),
            plain.features.middleRows(xi.rows(), xi.rows()));
  EXPECT_NE(cf.features.topRows(xi.rows()), plain.features.topRows(xi.rows()));
}

TEST(Frames, C1WithAHeadingIn2DTurnsItsAxesInThePlane) {
  // R(psi) written out; the start on the -x side of the turned axes flips x.
  for (const double psi : {0.0, 0.7, -2.1, 3.0}) {
    const double c = std::cos(psi), s = std::sin(psi);
    const VectorXd xr = vec({4, -1});
    for (const double side : {1.0, -1.0}) {
      // A start 3 along the turned x axis and 1 along its y axis, on `side`.
      const VectorXd x1 = xr + vec({side * 3 * c - 1 * s, side * 3 * s + 1 * c});
      const Frame f = rpdhmm::make_frame(FrameType::C1, x1, xr, kNone, psi);
      ASSERT_TRUE(f.valid);
      EXPECT_NEAR(f.R(0, 0), side * c, 1e-15);
      EXPECT_NEAR(f.R(1, 0), side * s, 1e-15);
      EXPECT_NEAR(f.R(0, 1), -s, 1e-15);
      EXPECT_NEAR(f.R(1, 1), c, 1e-15);
      const VectorXd local = f.R.transpose() * (x1 - xr);
      EXPECT_NEAR(local(0), 3.0, 1e-13);
      EXPECT_NEAR(local(1), 1.0, 1e-13);
    }
  }
}

TEST(Frames, BadHeadingsAreRefusedWithTheArgumentsName) {
  const double inf = std::numeric_limits<double>::infinity();
  auto has = [](const std::string& msg, const char* what) {
    return msg.find(what) != std::string::npos;
  };
  const std::string infinite = message_of(
      [&] { rpdhmm::make_frame(FrameType::C1, vec({1, 2, 3}), vec({0, 0, 0}), kNone, inf); });
  EXPECT_TRUE(has(infinite, "argument 'heading'") && has(infinite, "finite")) << infinite;
  const RowMatrixXd cands = RowMatrixXd::Ones(3, 3);
  const std::string count = message_of([&] {
    rpdhmm::candidate_frames(FrameType::C1, vec({1, 2, 3}), cands, kNone, vec({0, 1}));
  });
  EXPECT_TRUE(has(count, "argument 'headings'") && has(count, "2 entries")) << count;
  const std::string which = message_of([&] {
    rpdhmm::candidate_frames(FrameType::C1, vec({1, 2, 3}), cands, kNone, vec({0, inf, 1}));
  });
  EXPECT_TRUE(has(which, "argument 'headings'") && has(which, "candidate 1")) << which;
  const auto w = DeltaWindows::standard();
  const RowMatrixXd x = RowMatrixXd::Ones(5, 2);
  const std::string flat = message_of([&] {
    rpdhmm::candidate_features(FrameType::C2, w.features(x), vec({1, 1}), RowMatrixXd::Zero(1, 2),
                               kNone, w, vec({-inf}));
  });
  EXPECT_TRUE(has(flat, "candidate_features") && has(flat, "argument 'headings'") &&
              has(flat, "candidate 0"))
      << flat;
}

TEST(Frames, C2IsARotationWhoseFirstAxisPointsAtTheStart2D) {
  const VectorXd x1 = vec({100, 60}), xr = vec({200, 50});
  const Frame f = rpdhmm::make_frame(FrameType::C2, x1, xr, kNone);
  ASSERT_TRUE(f.valid) << f.why;
  EXPECT_NEAR(f.R.determinant(), 1.0, 1e-14);
  EXPECT_TRUE((f.R.transpose() * f.R).isIdentity(1e-14));
  const RowMatrixXd p = rpdhmm::to_intrinsic(f, x1.transpose());
  EXPECT_NEAR(p(0, 0), (x1 - xr).norm(), 1e-12);
  EXPECT_NEAR(p(0, 1), 0.0, 1e-12);
}

TEST(Frames, C2In3DUsesTheVerticalAsSecondAxis) {
  std::mt19937 gen(3);
  for (int trial = 0; trial < 20; ++trial) {
    const VectorXd x1 = random_matrix(gen, 3, 1, 5.0), xr = random_matrix(gen, 3, 1, 5.0);
    const Frame f = rpdhmm::make_frame(FrameType::C2, x1, xr, kNone);
    ASSERT_TRUE(f.valid) << f.why;
    EXPECT_NEAR(f.R.determinant(), 1.0, 1e-12);
    EXPECT_TRUE((f.R.transpose() * f.R).isIdentity(1e-12));
    const VectorXd e1 = (x1 - xr).normalized();
    EXPECT_TRUE(f.R.col(0).isApprox(e1, 1e-12));
    // e2 lies in the plane of e1 and z, on the upper side.
    EXPECT_GT(f.R(2, 1), 0.0);
    const Eigen::Vector3d e2 = f.R.col(1), z(0, 0, 1), a = e1;
    EXPECT_NEAR(e2.dot(a.cross(z)), 0.0, 1e-12);
  }
}

TEST(Frames, DegenerateC2CandidatesAreReportedNotThrown) {
  const Frame same = rpdhmm::make_frame(FrameType::C2, vec({3, 4}), vec({3, 4}), kNone);
  EXPECT_FALSE(same.valid);
  EXPECT_NE(same.why.find("coincides"), std::string::npos);
  EXPECT_TRUE(same.R.allFinite());
  const Frame vertical = rpdhmm::make_frame(FrameType::C2, vec({1, 2, 5}), vec({1, 2, -1}), kNone);
  EXPECT_FALSE(vertical.valid);
  EXPECT_NE(vertical.why.find("vertical"), std::string::npos);
  const std::string msg =
      message_of([&] { rpdhmm::to_intrinsic(vertical, RowMatrixXd::Zero(2, 3)); });
  EXPECT_NE(msg.find("argument 'frame'"), std::string::npos) << msg;
  // Close but distinct points still make a frame.
  EXPECT_TRUE(rpdhmm::make_frame(FrameType::C2, vec({3, 4}), vec({3, 4 + 1e-6}), kNone).valid);
}

// C5 (SPEC 11): C1's axes at the midpoint of the pair, whatever its order.
TEST(Frames, C5IsC1AtTheMidpointOfThePair) {
  std::mt19937 gen(5);
  for (Index m : {2, 3}) {
    for (int trial = 0; trial < 20; ++trial) {
      const VectorXd x1 = random_matrix(gen, m, 1, 5.0), a = random_matrix(gen, m, 1, 5.0),
                     b = random_matrix(gen, m, 1, 5.0);
      VectorXd ab(2 * m), ba(2 * m);
      ab << a, b;
      ba << b, a;
      const Frame f = rpdhmm::make_frame(FrameType::C5, x1, ab, kNone);
      const Frame c1 = rpdhmm::make_frame(FrameType::C1, x1, 0.5 * (a + b), kNone);
      const Frame g = rpdhmm::make_frame(FrameType::C5, x1, ba, kNone);
      ASSERT_TRUE(f.valid) << f.why;
      EXPECT_EQ(f.R, c1.R);
      EXPECT_TRUE(f.origin.isApprox(c1.origin, 1e-15));
      EXPECT_EQ(f.R, g.R);
      EXPECT_GE(rpdhmm::to_intrinsic(f, x1.transpose())(0, 0), 0.0);
    }
  }
  // coincident references still have a midpoint: a valid frame
  EXPECT_TRUE(rpdhmm::make_frame(FrameType::C5, vec({0, 0}), vec({1, 1, 1, 1}), kNone).valid);
}

// C6 (SPEC 11): the origin is the midpoint, the pair lies on the first axis,
// the start at non-negative coordinates, and the order of the pair does not matter.
TEST(Frames, C6StandsBetweenTheTwoReferencesAlongThem) {
  std::mt19937 gen(11);
  for (Index m : {2, 3}) {
    for (int trial = 0; trial < 20; ++trial) {
      const VectorXd x1 = random_matrix(gen, m, 1, 5.0), a = random_matrix(gen, m, 1, 5.0),
                     b = random_matrix(gen, m, 1, 5.0);
      VectorXd ab(2 * m), ba(2 * m);
      ab << a, b;
      ba << b, a;
      const Frame f = rpdhmm::make_frame(FrameType::C6, x1, ab, kNone);
      const Frame g = rpdhmm::make_frame(FrameType::C6, x1, ba, kNone);
      ASSERT_TRUE(f.valid) << f.why;
      EXPECT_TRUE((f.R.transpose() * f.R).isIdentity(1e-12));
      EXPECT_NEAR(f.R.determinant(), 1.0, 1e-12);  // a rotation: no mirror
      EXPECT_TRUE(f.origin.isApprox(0.5 * (a + b), 1e-12));
      EXPECT_TRUE(f.R.isApprox(g.R, 1e-12));
      EXPECT_NEAR(std::abs(f.R.col(0).dot((b - a).normalized())), 1.0, 1e-12);
      RowMatrixXd pts(3, m);
      pts.row(0) = x1.transpose();
      pts.row(1) = a.transpose();
      pts.row(2) = b.transpose();
      const RowMatrixXd p = rpdhmm::to_intrinsic(f, pts);
      EXPECT_GE(p(0, m - 1), 0.0);  // the start on the positive side of the line
      for (Index j = 1; j < m; ++j) {
        EXPECT_NEAR(p(1, j), 0.0, 1e-9);
        EXPECT_NEAR(p(2, j), 0.0, 1e-9);
      }
      if (m == 3) EXPECT_GT(f.R(2, 1), 0.0);  // the second axis keeps pointing up
    }
  }
  // a start on the line between them or on its bisector: the same frame either way
  for (const VectorXd& x1 : {vec({150, 100}), vec({150, 40}), vec({130, 100})}) {
    const Frame f = rpdhmm::make_frame(FrameType::C6, x1, vec({100, 100, 200, 100}), kNone);
    const Frame g = rpdhmm::make_frame(FrameType::C6, x1, vec({200, 100, 100, 100}), kNone);
    EXPECT_EQ(f.R, g.R);
    EXPECT_EQ(f.origin, g.origin);
  }
  // the midpoint of huge coordinates does not overflow
  const Frame big = rpdhmm::make_frame(FrameType::C5, vec({0, 0}), vec({1.5e308, 0, 1.7e308, 0}),
                                       kNone);
  EXPECT_TRUE(big.origin.allFinite());
  const Frame same = rpdhmm::make_frame(FrameType::C6, vec({0, 0}), vec({1, 1, 1, 1}), kNone);
  EXPECT_FALSE(same.valid);
  EXPECT_NE(same.why.find("coincide"), std::string::npos);
  const Frame up = rpdhmm::make_frame(FrameType::C6, vec({0, 0, 0}), vec({1, 1, 0, 1, 1, 2}),
                                      kNone);
  EXPECT_FALSE(up.valid);
  EXPECT_NE(up.why.find("vertical"), std::string::npos);
  const std::string msg =
      message_of([] { rpdhmm::make_frame(FrameType::C6, vec({0, 0}), vec({1, 1}), kNone); });
  EXPECT_NE(msg.find("argument 'x_ref'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("4 entries (x_a then x_b)"), std::string::npos) << msg;
  const std::string cands = message_of([] {
    rpdhmm::candidate_frames(FrameType::C6, vec({0, 0}), RowMatrixXd::Ones(3, 2), kNone);
  });
  EXPECT_NE(cands.find("(C, 4) array of reference pairs"), std::string::npos) << cands;
}

TEST(Frames, WorldIntrinsicWorldIsTheIdentity) {
  std::mt19937 gen(11);
  for (Index m : {2, 3}) {
    const VectorXd x1 = random_matrix(gen, m, 1, 50.0), xr = random_matrix(gen, m, 1, 50.0),
                   c = random_matrix(gen, m, 1, 50.0);
    const RowMatrixXd x = random_matrix(gen, 17, m, 30.0);
    for (FrameType t : {FrameType::C1, FrameType::C2, FrameType::C3, FrameType::C4}) {
      const Frame f = rpdhmm::make_frame(t, x1, xr, c);
      ASSERT_TRUE(f.valid);
      const RowMatrixXd back = rpdhmm::to_world(f, rpdhmm::to_intrinsic(f, x));
      EXPECT_LT((back - x).cwiseAbs().maxCoeff(), 1e-12) << rpdhmm::frame_type_name(t);
    }
  }
}

TEST(Frames, FeatureTransformEqualsFeaturesOfTheTransformedTrajectory) {
  std::mt19937 gen(5);
  // Includes a window that does not sum to zero, so translation reaches it too.
  const DeltaWindows w({{1.0}, {-0.5, 0.0, 0.5}, {0.25, -0.5, 0.25}, {0.25, 0.5, 0.25}});
  for (Index m : {2, 3}) {
    const RowMatrixXd x = random_matrix(gen, 12, m, 20.0);
    const VectorXd xr = random_matrix(gen, m, 1, 20.0);
    const Frame f = rpdhmm::make_frame(FrameType::C2, x.row(0).transpose(), xr, kNone);
    const RowMatrixXd expect = w.features(rpdhmm::to_intrinsic(f, x));
    const RowMatrixXd got = rpdhmm::features_to_intrinsic(f, w.features(x), w);
    EXPECT_LT((got - expect).cwiseAbs().maxCoeff(), 1e-11);
    const RowMatrixXd back = rpdhmm::features_to_world(f, got, w);
    EXPECT_LT((back - w.features(x)).cwiseAbs().maxCoeff(), 1e-11);
  }
}

TEST(Frames, CandidateFeaturesMatchOneFrameAtATime) {
  std::mt19937 gen(8);
  const auto w = DeltaWindows::standard();
  const RowMatrixXd x = random_matrix(gen, 9, 2, 20.0);
  RowMatrixXd cands = random_matrix(gen, 4, 2, 20.0);
  cands.row(2) = x.row(0);  // degenerate for C2
  const VectorXd center = vec({160, 120});
  const RowMatrixXd xi = w.features(x);
  for (FrameType t : {FrameType::C1, FrameType::C2, FrameType::C3, FrameType::C4}) {
    const auto cf = rpdhmm::candidate_features(t, xi, x.row(0).transpose(), cands, center, w);
    ASSERT_EQ(cf.features.rows(), 4 * xi.rows());
    for (Index c = 0; c < 4; ++c) {
      const Frame f = rpdhmm::make_frame(t, x.row(0).transpose(), cands.row(c).transpose(), center);
      ASSERT_EQ(cf.valid[static_cast<size_t>(c)], f.valid);
      if (!f.valid) {
        EXPECT_TRUE(cf.features.middleRows(c * xi.rows(), xi.rows()).isZero(0.0));
        continue;
      }
      const RowMatrixXd one = rpdhmm::features_to_intrinsic(f, xi, w);
      EXPECT_LT((cf.features.middleRows(c * xi.rows(), xi.rows()) - one).cwiseAbs().maxCoeff(),
                1e-12);
    }
  }
}

TEST(Frames, ModelToWorldRotatesEveryBlockAndAnchors) {
  std::mt19937 gen(13);
  const auto w = DeltaWindows::standard();
  const Index m = 3, D = 9, N = 4;
  const RowMatrixXd means = random_matrix(gen, N, D, 10.0);
  RowMatrixXd covars(N * D, D);
  for (Index s = 0; s < N; ++s) covars.middleRows(s * D, D) = random_spd(D, gen);
  const VectorXd x1 = vec({1, 2, 3}), xr = vec({4, -1, 2});
  const Frame f = rpdhmm::make_frame(FrameType::C2, x1, xr, kNone);
  RowMatrixXd B = RowMatrixXd::Zero(D, D);
  for (Index k = 0; k < 3; ++k) B.block(k * m, k * m, m, m) = f.R;
  const auto origin = rpdhmm::model_to_world(f, means, covars, w, Anchoring::Origin, kNone);
  const auto paper = rpdhmm::model_to_world(f, means, covars, w, Anchoring::Paper, x1);
  for (Index s = 0; s < N; ++s) {
    VectorXd mu = B * means.row(s).transpose();
    VectorXd mu_origin = mu, mu_paper = mu;
    mu_origin.head(m) += xr;
    mu_paper.head(m) += x1 - f.R * means.row(0).head(m).transpose();
    EXPECT_LT((origin.means.row(s).transpose() - mu_origin).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((paper.means.row(s).transpose() - mu_paper).cwiseAbs().maxCoeff(), 1e-12);
    const RowMatrixXd S = B * covars.middleRows(s * D, D) * B.transpose();
    EXPECT_LT((origin.covars.middleRows(s * D, D) - S).cwiseAbs().maxCoeff(), 1e-12);
  }
  // Paper anchoring puts state 1's position mean at the trajector.
  EXPECT_LT((paper.means.row(0).head(m).transpose() - x1).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(Frames, PinStartFrameAndState) {
  std::mt19937 gen(17);
  const auto w = DeltaWindows::standard();
  const Index D = 6, N = 3;
  const RowMatrixXd means = random_matrix(gen, N, D, 10.0);
  RowMatrixXd covars(N * D, D);
  for (Index s = 0; s < N; ++s) covars.middleRows(s * D, D) = random_spd(D, gen);
  Eigen::Matrix<Index, Eigen::Dynamic, 1> dur(3);
  dur << 2, 3, 1;
  const VectorXd xt = vec({5, 7});
  const double eps = 1e-3;

  const auto fr = rpdhmm::pin_start(means, covars, dur, xt, w, StartPin::Frame, eps);
  ASSERT_EQ(fr.means.rows(), N + 1);
  ASSERT_EQ(fr.state_index.size(), 6);
  EXPECT_EQ(fr.num_positions, 8);
  const Index expect_index[] = {3, 0, 1, 1, 1, 2};
  for (Index i = 0; i < 6; ++i) EXPECT_EQ(fr.state_index(i), expect_index[i]);
  EXPECT_EQ(fr.means.topRows(N), means);  // the learned states are untouched
  EXPECT_EQ(fr.means.row(N).head(2), xt.transpose());
  EXPECT_EQ(fr.means.row(N).tail(4), means.row(0).tail(4));
  const RowMatrixXd S = fr.covars.middleRows(N * D, D);
  EXPECT_TRUE(S.topLeftCorner(2, 2).isApprox(eps * RowMatrixXd::Identity(2, 2)));
  EXPECT_TRUE(S.topRightCorner(2, 4).isZero(0.0));
  EXPECT_TRUE(S.bottomLeftCorner(4, 2).isZero(0.0));
  EXPECT_EQ(S.bottomRightCorner(4, 4), covars.topRows(D).bottomRightCorner(4, 4));
  for (Index s = 0; s <= N; ++s) {
    const RowMatrixXd I = fr.precisions.middleRows(s * D, D) * fr.covars.middleRows(s * D, D);
    EXPECT_TRUE(I.isIdentity(1e-9)) << s;
  }

  const auto st = rpdhmm::pin_start(means, covars, dur, xt, w, StartPin::State, eps);
  ASSERT_EQ(st.means.rows(), N);
  EXPECT_EQ(st.state_index(0), 0);
  EXPECT_EQ(st.state_index(1), 0);
  EXPECT_EQ(st.means.row(0), fr.means.row(N));
  EXPECT_EQ(st.covars.topRows(D), fr.covars.bottomRows(D));
  EXPECT_EQ(st.means.bottomRows(N - 1), means.bottomRows(N - 1));

  const auto none = rpdhmm::pin_start(means, covars, dur, xt, w, StartPin::None, 0.0);
  EXPECT_EQ(none.means, means);
  EXPECT_EQ(none.covars, covars);
}

TEST(Frames, BadInputIsRefusedWithTheArgumentsName) {
  const auto w = DeltaWindows::standard();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto has = [](const std::string& msg, const char* what) {
    return msg.find(what) != std::string::npos;
  };
  EXPECT_TRUE(has(message_of([&] {
                    rpdhmm::make_frame(FrameType::C1, vec({1, nan}), vec({0, 0}), kNone);
                  }),
                  "argument 'x_first'"));
  EXPECT_TRUE(has(message_of([&] {
                    rpdhmm::make_frame(FrameType::C2, vec({1, 2}), kNone, kNone);
                  }),
                  "argument 'x_ref'"));
  EXPECT_TRUE(has(message_of([&] {
                    rpdhmm::make_frame(FrameType::C4, vec({1, 2}), kNone, vec({1}));
                  }),
                  "argument 'center'"));
  EXPECT_TRUE(has(message_of([&] {
                    rpdhmm::make_frame(FrameType::C3, vec({1, 2, 3, 4}), kNone, kNone);
                  }),
                  "2 or 3 coordinates"));
  const Frame f = rpdhmm::make_frame(FrameType::C3, vec({1, 2}), kNone, kNone);
  EXPECT_TRUE(
      has(message_of([&] { rpdhmm::to_intrinsic(f, RowMatrixXd::Zero(3, 3)); }), "argument 'x'"));
  const RowMatrixXd means = RowMatrixXd::Zero(2, 6);
  RowMatrixXd covars(12, 6);
  covars << RowMatrixXd::Identity(6, 6), RowMatrixXd::Identity(6, 6);
  Eigen::Matrix<Index, Eigen::Dynamic, 1> dur(2);
  dur << 2, 0;
  const VectorXd xt = vec({0, 0});
  EXPECT_TRUE(
      has(message_of([&] { rpdhmm::pin_start(means, covars, dur, xt, w, StartPin::Frame, 1e-4); }),
          "argument 'durations'"));
  // Durations whose sum overflows int64 (and would wrap around to a small
  // state sequence written past its end) are refused.
  const Index big = std::numeric_limits<Index>::max() - 1;
  dur << big, 3;
  EXPECT_TRUE(
      has(message_of([&] { rpdhmm::pin_start(means, covars, dur, xt, w, StartPin::Frame, 1e-4); }),
          "a total duration of at most"));
  dur << 2, 2;
  EXPECT_TRUE(
      has(message_of([&] { rpdhmm::pin_start(means, covars, dur, xt, w, StartPin::Frame, 0.0); }),
          "argument 'eps'"));
  EXPECT_TRUE(has(message_of([&] {
                    rpdhmm::pin_start(means, covars.topRows(6), dur, xt, w, StartPin::Frame, 1e-4);
                  }),
                  "argument 'covars'"));
  RowMatrixXd indefinite = covars;
  indefinite(7, 1) = -1.0;  // block 1, diagonal entry (1, 1)
  EXPECT_TRUE(has(
      message_of([&] { rpdhmm::pin_start(means, indefinite, dur, xt, w, StartPin::None, 0.0); }),
      "not positive definite"));
  RowMatrixXd asym = covars;
  asym(0, 1) = 0.5;
  EXPECT_TRUE(
      has(message_of([&] { rpdhmm::model_to_world(f, means, asym, w, Anchoring::Origin, kNone); }),
          "symmetric"));
  EXPECT_TRUE(
      has(message_of([&] { rpdhmm::model_to_world(f, means, covars, w, Anchoring::Paper, kNone); }),
          "argument 'x_traj'"));
}

TEST(Frames, StartFrameMultipliesEveryStateByItsPositionGaussian) {
  // State i of the product: precision Sigma_i^-1 + P^T Sigma'_i^-1 P and mean
  // Lambda^-1 (Sigma_i^-1 mu_i + P^T Sigma'_i^-1 (x_start + mu'_i)), P the
  // position block; checked against a dense computation.
  std::mt19937_64 gen(11);
  const Index N = 3, m = 2, D = 3 * m;
  RowMatrixXd means = random_matrix(gen, N, D), covars(N * D, D);
  rpdhmm::StartFrame start;
  start.means = random_matrix(gen, N, m);
  start.covars.resize(N * m, m);
  for (Index i = 0; i < N; ++i) {
    covars.middleRows(i * D, D) = rpdhmm_test::random_spd(gen, D);
    start.covars.middleRows(i * m, m) = rpdhmm_test::random_spd(gen, m);
  }
  const VectorXd x_start = (VectorXd(2) << 3.0, -1.0).finished();
  const rpdhmm::StateGaussians out = rpdhmm::with_start_frame(means, covars, start, x_start);
  for (Index i = 0; i < N; ++i) {
    RowMatrixXd P = RowMatrixXd::Zero(m, D);
    P.leftCols(m).setIdentity();
    const RowMatrixXd lam_s = RowMatrixXd(start.covars.middleRows(i * m, m)).inverse();
    const RowMatrixXd lam =
        RowMatrixXd(covars.middleRows(i * D, D)).inverse() + P.transpose() * lam_s * P;
    const VectorXd eta =
        RowMatrixXd(covars.middleRows(i * D, D)).inverse() * means.row(i).transpose() +
        P.transpose() * lam_s * (x_start + start.means.row(i).transpose());
    const RowMatrixXd cov = lam.inverse();
    EXPECT_LT(rpdhmm_test::rel_err(out.covars.middleRows(i * D, D), cov), 1e-12) << i;
    EXPECT_LT(rpdhmm_test::rel_err(out.means.row(i), (cov * eta).transpose()), 1e-12) << i;
  }
  // generation_input with the start frame is the product at x_traj's intrinsic
  // position, then generation_input without it.
  const Frame f = rpdhmm::make_frame(FrameType::C2, (VectorXd(2) << 4.0, 1.0).finished(),
                                     (VectorXd(2) << 1.0, 2.0).finished(), VectorXd());
  const VectorXd x_traj = (VectorXd(2) << 4.0, 1.0).finished();
  const DeltaWindows w = DeltaWindows::standard();
  const Eigen::Matrix<Index, Eigen::Dynamic, 1> durations =
      Eigen::Matrix<Index, Eigen::Dynamic, 1>::Constant(N, 2);
  const auto with = rpdhmm::generation_input(f, means, covars, durations, x_traj, w,
                                             Anchoring::Origin, StartPin::Frame, 1e-4, start);
  const VectorXd x0 = rpdhmm::to_intrinsic(f, x_traj.transpose()).row(0).transpose();
  const rpdhmm::StateGaussians product = rpdhmm::with_start_frame(means, covars, start, x0);
  const auto then = rpdhmm::generation_input(f, product.means, product.covars, durations, x_traj, w,
                                             Anchoring::Origin, StartPin::Frame, 1e-4);
  EXPECT_EQ(with.means, then.means);
  EXPECT_EQ(with.precisions, then.precisions);
  EXPECT_EQ(with.state_index, then.state_index);
  // Refusals name the argument.
  rpdhmm::StartFrame short_start = start;
  short_start.means = start.means.topRows(2);
  EXPECT_NE(message_of([&] {
              rpdhmm::with_start_frame(means, covars, short_start, x_start);
            }).find("'start_means'"),
            std::string::npos);
  rpdhmm::StartFrame singular = start;
  singular.covars.topRows(m).setZero();
  EXPECT_NE(message_of([&] {
              rpdhmm::with_start_frame(means, covars, singular, x_start);
            }).find("'start_covars': expected positive definite"),
            std::string::npos);
  EXPECT_NE(message_of([&] {
              rpdhmm::with_start_frame(means, covars, start, VectorXd::Ones(4));
            }).find("'x_start'"),
            std::string::npos);
}

TEST(Frames, PoseModelMovesThePositionAndPassesTheOrientationThrough) {
  // A pose verb's static vector is [x, v] (6): the frame's R acts on x in every
  // delta block, the origin on the static x, and v is left as it is; the pin
  // holds all 6 entries of the first frame. Checked against dense matrices.
  std::mt19937 gen(29);
  const auto w = DeltaWindows::standard();
  const Index m = 3, ms = 6, D = 18, N = 4;
  const RowMatrixXd means = random_matrix(gen, N, D, 10.0);
  RowMatrixXd covars(N * D, D);
  for (Index s = 0; s < N; ++s) covars.middleRows(s * D, D) = random_spd(D, gen);
  const VectorXd x1 = vec({1, 2, 3}), xr = vec({4, -1, 2});
  const VectorXd x_traj = vec({1, 2, 3, 0.1, -0.2, 0.3});
  for (const FrameType type : {FrameType::C1, FrameType::C2, FrameType::C3}) {
    const Frame f = rpdhmm::make_frame(type, x1, xr, kNone);
    RowMatrixXd Rp = RowMatrixXd::Identity(ms, ms);
    Rp.topLeftCorner(m, m) = f.R;
    RowMatrixXd B = RowMatrixXd::Zero(D, D);
    for (Index k = 0; k < 3; ++k) B.block(k * ms, k * ms, ms, ms) = Rp;
    const auto world = rpdhmm::model_to_world(f, means, covars, w, Anchoring::Origin, kNone);
    for (Index s = 0; s < N; ++s) {
      VectorXd mu = B * means.row(s).transpose();
      mu.head(m) += f.origin;
      EXPECT_LT((world.means.row(s).transpose() - mu).cwiseAbs().maxCoeff(), 1e-12);
      const RowMatrixXd S = B * covars.middleRows(s * D, D) * B.transpose();
      EXPECT_LT((world.covars.middleRows(s * D, D) - S).cwiseAbs().maxCoeff(), 1e-12);
      // the orientation's own blocks are untouched
      for (Index k = 0; k < 3; ++k)
        EXPECT_EQ(world.means.row(s).segment(k * ms + m, 3), means.row(s).segment(k * ms + m, 3));
    }
    Eigen::Matrix<Index, Eigen::Dynamic, 1> dur(N);
    dur << 2, 3, 1, 2;
    const auto gi = rpdhmm::generation_input(f, means, covars, dur, x_traj, w, Anchoring::Origin,
                                             StartPin::Frame, 1e-4);
    const auto pinned = rpdhmm::pin_start(world.means, world.covars, dur, x_traj, w,
                                          StartPin::Frame, 1e-4);
    EXPECT_EQ(gi.means, pinned.means);
    EXPECT_EQ(gi.precisions, pinned.precisions);
    ASSERT_EQ(gi.means.rows(), N + 1);
    EXPECT_EQ(gi.means.row(N).head(ms), x_traj.transpose());
    const RowMatrixXd P = gi.covars.middleRows(N * D, D);
    EXPECT_TRUE(P.topLeftCorner(ms, ms).isApprox(1e-4 * RowMatrixXd::Identity(ms, ms)));
    EXPECT_TRUE(P.topRightCorner(ms, D - ms).isZero(0.0));
  }
  // With a start frame the position product acts on x only (a 3-D start frame).
  rpdhmm::StartFrame start;
  start.means = random_matrix(gen, N, m);
  start.covars.resize(N * m, m);
  for (Index i = 0; i < N; ++i) start.covars.middleRows(i * m, m) = random_spd(m, gen);
  const Frame f = rpdhmm::make_frame(FrameType::C2, x1, xr, kNone);
  Eigen::Matrix<Index, Eigen::Dynamic, 1> dur = Eigen::Matrix<Index, Eigen::Dynamic, 1>::Constant(N, 2);
  const auto with = rpdhmm::generation_input(f, means, covars, dur, x_traj, w, Anchoring::Origin,
                                             StartPin::Frame, 1e-4, start);
  const VectorXd x0 = rpdhmm::to_intrinsic(f, x1.transpose()).row(0).transpose();
  const auto product = rpdhmm::with_start_frame(means, covars, start, x0);
  const auto then = rpdhmm::generation_input(f, product.means, product.covars, dur, x_traj, w,
                                             Anchoring::Origin, StartPin::Frame, 1e-4);
  EXPECT_EQ(with.means, then.means);
  // A 5-entry x_traj is neither a position nor a pose.
  EXPECT_NE(message_of([&] {
              rpdhmm::generation_input(f, means, covars, dur, vec({1, 2, 3, 4, 5}), w,
                                       Anchoring::Origin, StartPin::Frame, 1e-4);
            }).find("'x_traj'"),
            std::string::npos);
}
