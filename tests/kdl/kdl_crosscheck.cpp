// Orocos KDL cross-check of the PA-10 URDF shipped with rpdhmm (SPEC §8).
//
// Usage: rpdhmm_kdl_crosscheck <pa10.urdf> <pa10_fk_fixture.csv> [gtest flags]
//
// The fixture (tests/kdl/make_fixture.py) holds joint configurations and the
// tool0 pose Pinocchio computes for each. This program parses the same URDF
// with kdl_parser, and
//   1. checks the chain base_link -> tool0 (7 revolute joints, fixture order),
//   2. compares KDL's forward kinematics with every fixture pose
//      (position to 1e-9 m, rotation to 1e-9 rad),
//   3. runs KDL's Levenberg-Marquardt IK (ChainIkSolverPos_LMA) on every
//      fixture pose from a perturbed start and checks, with KDL's own FK,
//      that the solution reaches the pose (1e-6 m, 1e-5 rad).
// It is not linked with Pinocchio: the two are compared through the fixture.

#include <gtest/gtest.h>

#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainiksolverpos_lma.hpp>
#include <kdl/frames.hpp>
#include <kdl/jntarray.hpp>
#include <kdl/tree.hpp>
#include <kdl_parser/kdl_parser.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace {

std::string g_urdf_path;
std::string g_fixture_path;

constexpr double kFkPositionTol = 1e-9;  // m
constexpr double kFkRotationTol = 1e-9;  // rad
// LMA ends on its own stopping tests (small gradient / small increment,
// codes -100 / -101) with rotation residuals up to ~6e-7 rad on this chain
constexpr double kIkPositionTol = 1e-6;  // m
constexpr double kIkRotationTol = 1e-5;  // rad

struct FixtureRow {
  std::vector<double> q;  // joint positions, fixture column order
  KDL::Frame pose;        // tool0 in base_link, from Pinocchio
};

struct Fixture {
  std::vector<std::string> joint_names;
  std::vector<FixtureRow> rows;
};

std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  return out;
}

// Header: <joint names...>, x, y, z, r00 .. r22; lines starting with '#' are
// comments.
Fixture read_fixture(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open fixture " + path);
  Fixture fx;
  std::string line;
  std::vector<std::string> header;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (header.empty()) {
      header = split_csv(line);
      if (header.size() < 13 || header[header.size() - 12] != "x")
        throw std::runtime_error("fixture header: expected '<joints>,x,y,z,r00..r22', got " + line);
      fx.joint_names.assign(header.begin(), header.end() - 12);
      continue;
    }
    const auto cells = split_csv(line);
    if (cells.size() != header.size())
      throw std::runtime_error("fixture row: expected " + std::to_string(header.size()) +
                               " columns, got " + std::to_string(cells.size()) + ": " + line);
    std::vector<double> v;
    v.reserve(cells.size());
    for (const auto& c : cells) v.push_back(std::stod(c));
    const std::size_t n = fx.joint_names.size();
    FixtureRow row;
    row.q.assign(v.begin(), v.begin() + static_cast<long>(n));
    const double* p = &v[n];
    const double* r = &v[n + 3];
    row.pose = KDL::Frame(KDL::Rotation(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8]),
                          KDL::Vector(p[0], p[1], p[2]));
    fx.rows.push_back(row);
  }
  if (fx.rows.empty()) throw std::runtime_error("fixture " + path + " has no rows");
  return fx;
}

// Rotation angle between two rotations, accurate near zero:
// ||Ra - Rb||_F = 2 sqrt(2) sin(theta / 2).
double rotation_distance(const KDL::Rotation& a, const KDL::Rotation& b) {
  double s = 0.0;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const double d = a(i, j) - b(i, j);
      s += d * d;
    }
  const double x = std::min(1.0, std::sqrt(s) / (2.0 * std::sqrt(2.0)));
  return 2.0 * std::asin(x);
}

double position_distance(const KDL::Frame& a, const KDL::Frame& b) {
  return (a.p - b.p).Norm();
}

class Pa10Kdl : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    tree_ = new KDL::Tree();
    chain_ = new KDL::Chain();
    fixture_ = new Fixture(read_fixture(g_fixture_path));
    // read the file here: treeFromFile of Debian 12's kdl_parser 1.14.2
    // segfaults on a missing file
    std::ifstream in(g_urdf_path);
    if (!in) return;
    std::stringstream xml;
    xml << in.rdbuf();
    parsed_ = kdl_parser::treeFromString(xml.str(), *tree_) &&
              tree_->getChain("base_link", "tool0", *chain_);
  }
  static void TearDownTestSuite() {
    delete tree_;
    delete chain_;
    delete fixture_;
  }

  // Fixture row -> KDL joint array in chain order (matched by name).
  KDL::JntArray to_chain_order(const std::vector<double>& q) const {
    KDL::JntArray out(chain_->getNrOfJoints());
    unsigned k = 0;
    for (const auto& seg : chain_->segments) {
      if (seg.getJoint().getType() == KDL::Joint::Fixed) continue;
      const auto& names = fixture_->joint_names;
      const auto it = std::find(names.begin(), names.end(), seg.getJoint().getName());
      out(k++) = q.at(static_cast<std::size_t>(it - names.begin()));
    }
    return out;
  }

  static KDL::Tree* tree_;
  static KDL::Chain* chain_;
  static Fixture* fixture_;
  static bool parsed_;
};

KDL::Tree* Pa10Kdl::tree_ = nullptr;
KDL::Chain* Pa10Kdl::chain_ = nullptr;
Fixture* Pa10Kdl::fixture_ = nullptr;
bool Pa10Kdl::parsed_ = false;

TEST_F(Pa10Kdl, ChainMatchesFixtureJoints) {
  ASSERT_TRUE(parsed_) << "kdl_parser could not build base_link -> tool0 from " << g_urdf_path;
  ASSERT_EQ(chain_->getNrOfJoints(), 7u);
  ASSERT_EQ(fixture_->joint_names.size(), 7u);
  std::vector<std::string> chain_names;
  for (const auto& seg : chain_->segments)
    if (seg.getJoint().getType() != KDL::Joint::Fixed) chain_names.push_back(seg.getJoint().getName());
  EXPECT_EQ(chain_names, fixture_->joint_names);
  EXPECT_GE(fixture_->rows.size(), 50u);
}

TEST_F(Pa10Kdl, ForwardKinematicsMatchesPinocchio) {
  ASSERT_TRUE(parsed_);
  KDL::ChainFkSolverPos_recursive fk(*chain_);
  double worst_p = 0.0, worst_r = 0.0;
  for (std::size_t i = 0; i < fixture_->rows.size(); ++i) {
    const auto& row = fixture_->rows[i];
    KDL::Frame f;
    ASSERT_GE(fk.JntToCart(to_chain_order(row.q), f), 0) << "row " << i;
    const double dp = position_distance(f, row.pose);
    const double dr = rotation_distance(f.M, row.pose.M);
    worst_p = std::max(worst_p, dp);
    worst_r = std::max(worst_r, dr);
    EXPECT_LE(dp, kFkPositionTol) << "row " << i << ": position differs by " << dp << " m";
    EXPECT_LE(dr, kFkRotationTol) << "row " << i << ": rotation differs by " << dr << " rad";
  }
  std::printf("FK over %zu poses: max |dp| = %.3g m, max angle = %.3g rad\n",
              fixture_->rows.size(), worst_p, worst_r);
}

TEST_F(Pa10Kdl, LmaIkReachesFixturePoses) {
  ASSERT_TRUE(parsed_);
  KDL::ChainFkSolverPos_recursive fk(*chain_);
  Eigen::Matrix<double, 6, 1> weights;
  weights << 1.0, 1.0, 1.0, 1.0, 1.0, 1.0;
  // eps bounds the weighted squared task error
  KDL::ChainIkSolverPos_LMA ik(*chain_, weights, 1e-20, 1000, 1e-15);
  const unsigned n = chain_->getNrOfJoints();
  std::size_t reached = 0;
  double worst_p = 0.0, worst_r = 0.0;
  for (std::size_t i = 0; i < fixture_->rows.size(); ++i) {
    const auto& row = fixture_->rows[i];
    const KDL::JntArray q_true = to_chain_order(row.q);
    KDL::JntArray q_init(n), q_sol(n);
    for (unsigned j = 0; j < n; ++j)  // deterministic perturbation of 0.1 - 0.3 rad
      q_init(j) = q_true(j) + 0.2 * std::sin(1.7 * (i + 1) + 2.3 * j) + 0.1;
    const int rc = ik.CartToJnt(q_init, row.pose, q_sol);
    KDL::Frame f;
    ASSERT_GE(fk.JntToCart(q_sol, f), 0);
    const double dp = position_distance(f, row.pose);
    const double dr = rotation_distance(f.M, row.pose.M);
    worst_p = std::max(worst_p, dp);
    worst_r = std::max(worst_r, dr);
    const bool ok = dp <= kIkPositionTol && dr <= kIkRotationTol;
    reached += ok;
    EXPECT_TRUE(ok) << "row " << i << ": LMA returned " << rc << ", residual " << dp
                    << " m, " << dr << " rad";
  }
  std::printf("LMA IK reached %zu/%zu poses: max residual %.3g m, %.3g rad\n", reached,
              fixture_->rows.size(), worst_p, worst_r);
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (argc != 3) {
    std::fprintf(stderr, "usage: %s <pa10.urdf> <pa10_fk_fixture.csv> [gtest flags]\n", argv[0]);
    return 2;
  }
  g_urdf_path = argv[1];
  g_fixture_path = argv[2];
  return RUN_ALL_TESTS();
}
