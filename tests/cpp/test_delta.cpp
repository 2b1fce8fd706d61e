#include "rpdhmm/delta.hpp"

#include <gtest/gtest.h>

#include <random>

using rpdhmm::DeltaWindows;
using rpdhmm::RowMatrixXd;

TEST(Delta, StandardWindowsMatchEquations5And6) {
  const auto w = DeltaWindows::standard();
  ASSERT_EQ(w.count(), 3);
  EXPECT_EQ(w.max_half_width(), 1);
  RowMatrixXd x(4, 1);
  x << 1.0, 4.0, 9.0, 16.0;
  const RowMatrixXd xi = w.features(x);
  ASSERT_EQ(xi.rows(), 2);
  ASSERT_EQ(xi.cols(), 3);
  EXPECT_DOUBLE_EQ(xi(0, 0), 4.0);
  EXPECT_DOUBLE_EQ(xi(0, 1), 0.5 * (9.0 - 1.0));
  EXPECT_DOUBLE_EQ(xi(0, 2), 0.25 * 1.0 - 0.5 * 4.0 + 0.25 * 9.0);
}

TEST(Delta, TransposeApplyIsTheAdjoint) {
  const DeltaWindows w({{1.0}, {-0.5, 0.0, 0.5}, {0.1, -0.2, 0.3, -0.2, 0.1}});
  std::mt19937 gen(7);
  std::normal_distribution<double> n;
  RowMatrixXd x(11, 3), g(11 - 4, 9);
  for (auto i = 0; i < x.size(); ++i) x.data()[i] = n(gen);
  for (auto i = 0; i < g.size(); ++i) g.data()[i] = n(gen);
  const double lhs = (w.features(x).array() * g.array()).sum();
  const double rhs = (x.array() * w.transpose_apply(g).array()).sum();
  EXPECT_NEAR(lhs, rhs, 1e-12 * std::abs(lhs) + 1e-12);
}

TEST(Delta, RejectsBadWindowsAndShortTrajectories) {
  EXPECT_THROW(DeltaWindows({}), std::invalid_argument);
  EXPECT_THROW(DeltaWindows({{1.0}, {0.5, 0.5}}), std::invalid_argument);
  const auto w = DeltaWindows::standard();
  EXPECT_THROW(w.features(RowMatrixXd::Zero(2, 2)), std::invalid_argument);
  RowMatrixXd x = RowMatrixXd::Zero(5, 2);
  x(3, 1) = std::numeric_limits<double>::quiet_NaN();
  try {
    w.features(x);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("argument 'x'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("row 3"), std::string::npos) << e.what();
  }
}
