#include "rpdhmm/frames.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "rpdhmm/check.hpp"
#include "spd.hpp"

namespace rpdhmm {
namespace {

// Upper bound on the generation state sequence (2^40 frames, 8 TiB of state
// indices): far beyond any memory, and it keeps F + 2L' from overflowing.
constexpr Index kMaxFeatureFrames = Index{1} << 40;

// The names of an enum's values, in the order parse_name tries them.
template <class E, size_t N>
using NameTable = std::array<std::pair<E, const char*>, N>;

constexpr NameTable<FrameType, 6> kFrameTypeNames{{{FrameType::C1, "C1"},
                                                   {FrameType::C2, "C2"},
                                                   {FrameType::C3, "C3"},
                                                   {FrameType::C4, "C4"},
                                                   {FrameType::C5, "C5"},
                                                   {FrameType::C6, "C6"}}};
constexpr NameTable<StartPin, 3> kStartPinNames{
    {{StartPin::Frame, "frame"}, {StartPin::State, "state"}, {StartPin::None, "none"}}};

// The name of `value`; for a value outside the enum, check(value, function)
// throws std::invalid_argument.
template <class E, size_t N>
const char* name_or_refuse(const NameTable<E, N>& table, E value,
                           void (*check)(E, const char*), const char* function) {
  for (const auto& entry : table)
    if (entry.first == value) return entry.second;
  check(value, function);
  return "unknown";
}

// The value called `name`; std::invalid_argument (naming function and
// argument, `expected`) for another name.
template <class E, size_t N>
E parse_name(const NameTable<E, N>& table, const std::string& name, const char* function,
             const char* argument, const char* expected) {
  for (const auto& entry : table)
    if (name == entry.second) return entry.first;
  RPDHMM_CHECK_ARG(false, function, argument, expected, "'" << name << "'");
  return table[0].first;
}

// Window sums c_k = sum_tau w^(k)(tau): how much of a translation reaches block k.
VectorXd window_sums(const DeltaWindows& windows) {
  VectorXd c(windows.count());
  for (Index k = 0; k < windows.count(); ++k) {
    double s = 0.0;
    for (double w : windows.window(k)) s += w;
    c(k) = s;
  }
  return c;
}

bool is_static_window(const DeltaWindows& windows, Index k) {
  const auto& w = windows.window(k);
  return w.size() == 1 && w[0] == 1.0;
}

void check_point(const VectorCRef& p, Index m, const char* function, const char* argument) {
  RPDHMM_CHECK_ARG(p.size() == m, function, argument, "a point with " << m << " coordinates",
                   p.size() << " coordinates");
  for (Index i = 0; i < m; ++i)
    RPDHMM_CHECK_ARG(std::isfinite(p(i)), function, argument, "finite coordinates",
                     "a NaN or infinite value at index " << i);
}

bool is_frame_type(FrameType type) {
  return type == FrameType::C1 || type == FrameType::C2 || type == FrameType::C3 ||
         type == FrameType::C4 || type == FrameType::C5 || type == FrameType::C6;
}

// The types whose reference is a pair (C5, C6).
bool is_pair_type(FrameType type) { return type == FrameType::C5 || type == FrameType::C6; }

void check_type(FrameType type, const char* function) {
  RPDHMM_CHECK_ARG(is_frame_type(type), function, "type", "FrameType C1 .. C6",
                   "the value " << static_cast<int>(type));
}

// Largest |R^T R - I| entry accepted for the R of a frame: a rotation or
// reflection built in double precision is orthogonal to about 1e-15.
constexpr double kOrthogonalityTolerance = 1e-9;

// Whether R is finite and orthogonal to kOrthogonalityTolerance.
bool is_orthogonal(const RowMatrixXd& R) {
  if (!R.allFinite()) return false;
  const RowMatrixXd e = R.transpose() * R - RowMatrixXd::Identity(R.cols(), R.cols());
  return e.cwiseAbs().maxCoeff() <= kOrthogonalityTolerance;
}

void check_frame(const Frame& frame, const char* function) {
  check_type(frame.type, function);
  const Index m = frame.R.rows();
  RPDHMM_CHECK_ARG((m == 2 || m == 3) && frame.R.cols() == m && frame.origin.size() == m, function,
                   "frame", "a frame with a 2x2 or 3x3 R and a matching origin",
                   "R of shape " << detail::shape_str(frame.R.rows(), frame.R.cols())
                                 << " and an origin of " << frame.origin.size() << " entries");
  RPDHMM_CHECK_ARG(
      frame.valid, function, "frame", "a valid frame",
      "a degenerate " << frame_type_name(frame.type) << " candidate (" << frame.why << ")");
  RPDHMM_CHECK_ARG(frame.origin.allFinite(), function, "frame", "a frame with a finite origin",
                   "an origin with a NaN or infinite coordinate");
  RPDHMM_CHECK_ARG(is_orthogonal(frame.R), function, "frame",
                   "a frame whose R is finite and orthogonal (|R^T R - I| <= "
                       << kOrthogonalityTolerance << ")",
                   "R = [" << frame.R.format(Eigen::IOFormat(Eigen::StreamPrecision,
                                                             Eigen::DontAlignCols, ", ", "; "))
                           << "]");
}

// Number of delta orders K of a (rows x K*m) feature matrix, checked.
Index feature_orders(const MatrixCRef& a, Index m, const DeltaWindows& windows,
                     const char* function, const char* argument) {
  const Index K = windows.count();
  RPDHMM_CHECK_ARG(a.cols() == K * m, function, argument,
                   K * m << " columns (K = " << K << " windows x m = " << m << ")",
                   a.cols() << " columns");
  RPDHMM_CHECK_FINITE(a, function, argument);
  return K;
}

// Every m-block of every row: out^(k) = (in^(k) - c_k pre) A + c_k post, as row
// vectors. Fixed-size for m = 2, 3 (the inner loop of the learner's scoring).
template <int M>
void affine_blocks(const MatrixCRef& in, const RowMatrixXd& A, const VectorXd& pre,
                   const VectorXd& post, const VectorXd& c, double* out) {
  using Row = Eigen::Matrix<double, 1, M>;
  const Eigen::Matrix<double, M, M> a = A;
  const Row p = pre.transpose(), q = post.transpose();
  const Index K = c.size(), F = in.rows();
  for (Index i = 0; i < F; ++i) {
    const double* src = in.data() + i * in.outerStride();
    double* dst = out + i * K * M;
    for (Index k = 0; k < K; ++k) {
      const Eigen::Map<const Row> x(src + k * M);
      Eigen::Map<Row> y(dst + k * M);
      if (c(k) == 0.0)
        y.noalias() = x * a;
      else
        y.noalias() = (x - c(k) * p) * a + c(k) * q;
    }
  }
}

// The affine map above for a frame of dimension 2 or 3, into a new matrix.
RowMatrixXd affine_features(const MatrixCRef& in, const RowMatrixXd& A, const VectorXd& pre,
                            const VectorXd& post, const VectorXd& c) {
  RowMatrixXd out(in.rows(), in.cols());
  if (A.rows() == 2)
    affine_blocks<2>(in, A, pre, post, c, out.data());
  else
    affine_blocks<3>(in, A, pre, post, c, out.data());
  return out;
}

// out^(k) = R^T (in^(k) - c_k o) for every frame, written into `out` (F x K*m).
void apply_to_intrinsic(const Frame& frame, const MatrixCRef& in, const VectorXd& c, double* out) {
  const VectorXd zero = VectorXd::Zero(frame.dim());
  if (frame.dim() == 2)
    affine_blocks<2>(in, frame.R, frame.origin, zero, c, out);
  else
    affine_blocks<3>(in, frame.R, frame.origin, zero, c, out);
}

// A heading is NaN (none) or finite. `argument` names it in the error
// ("heading", or "headings" with the candidate's index).
void check_heading(double heading, const char* function, const char* argument,
                   Index candidate = -1) {
  if (std::isnan(heading)) return;
  const std::string which = candidate >= 0 ? " for candidate " + std::to_string(candidate) : "";
  RPDHMM_CHECK_ARG(std::isfinite(heading), function, argument,
                   "a finite yaw angle in radians, or NaN for none", heading << which);
}

void check_type_arguments(FrameType type, const VectorCRef& x_first, const VectorCRef& x_ref,
                          const VectorCRef& center, const char* function) {
  check_type(type, function);
  const Index m = x_first.size();
  RPDHMM_CHECK_ARG(m == 2 || m == 3, function, "x_first", "a point with 2 or 3 coordinates",
                   m << " coordinates");
  check_point(x_first, m, function, "x_first");
  if (is_pair_type(type)) {
    RPDHMM_CHECK_ARG(x_ref.size() == 2 * m, function, "x_ref",
                     "the two references of a " << frame_type_name(type) << " frame, " << 2 * m
                                                << " entries (x_a then x_b)",
                     x_ref.size() << " entries");
    RPDHMM_CHECK_FINITE(x_ref, function, "x_ref");
  } else if (frame_needs_reference(type)) {
    check_point(x_ref, m, function, "x_ref");
  }
  if (type == FrameType::C4) check_point(center, m, function, "center");
}

// C1's axes turned by a heading psi about z (in 2-D, in the plane: R(psi)), x
// flipped when the start lies at negative x in those axes: Rz(psi) or
// Rz(psi) diag(-1, 1[, 1]).
void turn_c1(Frame& f, const VectorCRef& x_first, const VectorCRef& x_ref, double heading) {
  const double c = std::cos(heading), s = std::sin(heading);
  f.R(0, 0) = c;
  f.R(0, 1) = -s;
  f.R(1, 0) = s;
  f.R(1, 1) = c;
  // The first coordinate of Rz(psi)^T (x_first - x_ref); strictly negative flips.
  const double along = c * (x_first(0) - x_ref(0)) + s * (x_first(1) - x_ref(1));
  if (along < 0.0) f.R.col(0) = -f.R.col(0);
}

// R's columns from its unit first axis e1, as C2 and C6 make them: m = 2: e2 is e1
// turned by +90 degrees; m = 3: e2 = e1 x (z x e1) / |.| = (z - (z.e1) e1) / |.|
// (z x e1 = (-e1_y, e1_x, 0) is exact) and e3 = e1 x e2. det R = +1. In 3-D e1
// must not be vertical (the callers check).
void set_axes_from_first(Frame& f, const VectorXd& e1) {
  if (e1.size() == 2) {
    f.R(0, 0) = e1(0);
    f.R(1, 0) = e1(1);
    f.R(0, 1) = -e1(1);
    f.R(1, 1) = e1(0);
    return;
  }
  const Eigen::Vector3d a = e1;
  const Eigen::Vector3d zxe1(-a(1), a(0), 0.0);
  const Eigen::Vector3d e2 = a.cross(zxe1).normalized();
  const Eigen::Vector3d e3 = a.cross(e2);
  for (Index i = 0; i < 3; ++i) {
    f.R(i, 0) = a(i);
    f.R(i, 1) = e2(i);
    f.R(i, 2) = e3(i);
  }
}

// C6: o = (x_a + x_b) / 2, e1 along x_b - x_a (the pair in lexicographic
// order), e2 perpendicular (2-D: e1 turned by +90 degrees; 3-D: the world
// vertical z made orthogonal to e1, and e3 = e1 x e2); turned by 180 degrees
// (e1 and the last axis negated) when the start lies on the negative side of
// the last axis, so that R is a rotation and the same for (a, b) and (b, a).
void build_pair_frame(Frame& f, const VectorCRef& x_first, const VectorCRef& first,
                      const VectorCRef& second) {
  const Index m = x_first.size();
  // The pair in a canonical order (lexicographic in the coordinates): the frame is
  // then the same for (a, b) and (b, a) even for a start on the line between them.
  const bool swap = std::lexicographical_compare(second.data(), second.data() + m, first.data(),
                                                 first.data() + m);
  const VectorXd a = swap ? second : first, b = swap ? first : second;
  f.origin = 0.5 * a + 0.5 * b;  // (a + b) / 2 could overflow
  const VectorXd d = b - a;
  const double scale = std::max(a.cwiseAbs().maxCoeff(), b.cwiseAbs().maxCoeff());
  const double tol = kDegenerateTolerance * scale;
  const double dist = d.norm();
  if (!std::isfinite(dist) ||
      (d.squaredNorm() < std::numeric_limits<double>::min() && d.cwiseAbs().maxCoeff() > tol)) {
    f.valid = false;
    f.why = "the distance between the two references overflows or underflows the double "
            "range, so the first axis cannot be normalised";
    f.origin = a;
    return;
  }
  if (!(dist > tol)) {
    f.valid = false;
    f.why = "the two references coincide";
    f.origin = a;
    return;
  }
  if (m == 3 && !(std::hypot(d(0), d(1)) > tol)) {
    f.valid = false;
    f.why = "the two references lie on one vertical (z) line";
    f.origin = a;
    return;
  }
  set_axes_from_first(f, d / dist);
  // The start on the positive side of the line: else turn the frame by 180 degrees
  // about its normal (2-D) or its vertical (3-D), so R stays a rotation (det +1).
  const Index side = m == 2 ? 1 : 2;
  if (f.R.col(side).dot(x_first - f.origin) < 0.0) {
    f.R.col(0) = -f.R.col(0);
    f.R.col(side) = -f.R.col(side);
  }
  if (!is_orthogonal(f.R)) {
    f.valid = false;
    f.why = "the axes between the two references cannot be normalised in floating point "
            "(R is not orthogonal)";
    f.R = RowMatrixXd::Identity(m, m);
    f.origin = a;
  }
}

// The frame of a checked candidate.
Frame build_frame(FrameType type, const VectorCRef& x_first, const VectorCRef& x_ref,
                  const VectorCRef& center, double heading) {
  const Index m = x_first.size();
  Frame f;
  f.type = type;
  f.R = RowMatrixXd::Identity(m, m);
  switch (type) {
    case FrameType::C1: {
      f.origin = x_ref;
      if (!std::isnan(heading)) {
        turn_c1(f, x_first, x_ref, heading);
        break;
      }
      // Strictly negative: a start exactly above the reference is not flipped.
      if (x_first(0) - x_ref(0) < 0.0) f.R(0, 0) = -1.0;
      break;
    }
    case FrameType::C2: {
      f.origin = x_ref;
      const VectorXd d = x_first - x_ref;
      const double scale = std::max(x_first.cwiseAbs().maxCoeff(), x_ref.cwiseAbs().maxCoeff());
      const double tol = kDegenerateTolerance * scale;
      const double dist = d.norm();
      // The first axis is d / |d|: |d|^2 must neither overflow (|d| = inf and
      // R = 0) nor underflow (|d| imprecise or 0 although the points differ).
      if (!std::isfinite(dist)) {
        f.valid = false;
        f.why = "the distance from the reference to the trajector's first position overflows "
                "the double range (|x_first - x_ref|^2 > 1.8e308), so the first axis cannot be "
                "normalised";
        break;
      }
      if (d.squaredNorm() < std::numeric_limits<double>::min() && d.cwiseAbs().maxCoeff() > tol) {
        f.valid = false;
        f.why = "the distance from the reference to the trajector's first position underflows "
                "the double range (|x_first - x_ref|^2 < 2.2e-308), so the first axis cannot be "
                "normalised";
        break;
      }
      if (!(dist > tol)) {
        f.valid = false;
        f.why = "the reference coincides with the trajector's first position";
        break;
      }
      // In 3-D the horizontal distance decides degeneracy without cancellation (the
      // second axis comes from z x e1 = (-e1_y, e1_x, 0), set_axes_from_first).
      if (m == 3 && !(std::hypot(d(0), d(1)) > tol)) {
        f.valid = false;
        f.why =
            "the reference lies on the vertical (z) line through the trajector's first "
            "position";
        break;
      }
      set_axes_from_first(f, d / dist);
      // Whatever the rounding did, a valid frame has an orthogonal R.
      if (!is_orthogonal(f.R)) {
        f.valid = false;
        f.why = "the axes from the reference to the trajector's first position cannot be "
                "normalised in floating point (R is not orthogonal)";
        f.R = RowMatrixXd::Identity(m, m);
      }
      break;
    }
    case FrameType::C3:
      f.origin = x_first;
      break;
    case FrameType::C4:
      f.origin = center;
      break;
    case FrameType::C5:
      // the midpoint with C1's axes: the first inverted when the start lies on its
      // negative side (strictly), the others the world's
      f.origin = 0.5 * x_ref.head(m) + 0.5 * x_ref.tail(m);  // the sum could overflow
      if (x_first(0) - f.origin(0) < 0.0) f.R(0, 0) = -1.0;
      break;
    case FrameType::C6:
      build_pair_frame(f, x_first, x_ref.head(m), x_ref.tail(m));
      break;
  }
  return f;
}

// Positive-definite check and inverse of one (symmetric) covariance block.
RowMatrixXd spd_inverse(const RowMatrixXd& S, Index s, const char* function, const char* argument) {
  const Eigen::LLT<RowMatrixXd> llt(S);
  RPDHMM_CHECK_ARG(detail::positive_definite(llt, S), function, argument,
                   "positive-definite covariances", "block " << s << " not positive definite");
  const RowMatrixXd inv = llt.solve(RowMatrixXd::Identity(S.rows(), S.cols()));
  RowMatrixXd P = 0.5 * (inv + inv.transpose());
  RPDHMM_CHECK_ARG(P.allFinite(), function, argument,
                   "covariances whose inverses (the precisions) stay within the range of a double",
                   "block " << s << ", whose inverse overflows to inf or NaN");
  return P;
}

void check_model(const MatrixCRef& means, const MatrixCRef& covars, Index m,
                 const DeltaWindows& windows, const char* function) {
  feature_orders(means, m, windows, function, "means");
  const Index N = means.rows(), D = means.cols();
  RPDHMM_CHECK_ARG(N >= 1, function, "means", "at least one state", "0 rows");
  detail::checked_product(function, "covars", {N + 1, D, D});  // N + 1 with a pinned state
  RPDHMM_CHECK_ARG(covars.cols() == D && covars.rows() == N * D, function, "covars",
                   N << " blocks of " << D << "x" << D << " (one per state of 'means')",
                   "a block column of shape " << detail::shape_str(covars.rows(), covars.cols()));
  RPDHMM_CHECK_FINITE(covars, function, "covars");
  for (Index s = 0; s < N; ++s) {
    const auto S = covars.middleRows(s * D, D);
    const double scale = S.cwiseAbs().maxCoeff();
    const double asym = (S - S.transpose()).cwiseAbs().maxCoeff();
    RPDHMM_CHECK_ARG(asym <= 1e-10 * scale, function, "covars", "symmetric covariances",
                     "block " << s << " with max |S - S^T| = " << asym);
  }
}

}  // namespace

const char* frame_type_name(FrameType type) {
  return name_or_refuse(kFrameTypeNames, type, &check_type, "frame_type_name");
}

FrameType parse_frame_type(const std::string& name) {
  return parse_name(kFrameTypeNames, name, "make_frame", "type",
                    "one of 'C1', 'C2', 'C3', 'C4', 'C5', 'C6'");
}

bool frame_needs_reference(FrameType type) {
  check_type(type, "frame_needs_reference");
  return type == FrameType::C1 || type == FrameType::C2 || is_pair_type(type);
}

int frame_reference_count(FrameType type) {
  check_type(type, "frame_reference_count");
  return is_pair_type(type) ? 2 : frame_needs_reference(type) ? 1 : 0;
}

Frame make_frame(FrameType type, const VectorCRef& x_first, const VectorCRef& x_ref,
                 const VectorCRef& center, double heading) {
  check_type_arguments(type, x_first, x_ref, center, "make_frame");
  check_heading(heading, "make_frame", "heading");
  return build_frame(type, x_first, x_ref, center, heading);
}

namespace {

// candidate_frames, its errors naming `function`.
std::vector<Frame> frames_of(FrameType type, const VectorCRef& x_first,
                             const MatrixCRef& candidates, const VectorCRef& center,
                             const VectorCRef& headings, const char* function) {
  check_type(type, function);
  const Index m = x_first.size();
  const Index width = is_pair_type(type) ? 2 * m : m;
  RPDHMM_CHECK_ARG(candidates.cols() == width && candidates.rows() >= 1, function, "candidates",
                   "a (C, " << width << ") array of reference "
                            << (is_pair_type(type) ? "pairs (x_a then x_b)" : "points")
                            << " with C >= 1",
                   "shape " << detail::shape_str(candidates.rows(), candidates.cols()));
  RPDHMM_CHECK_FINITE(candidates, function, "candidates");
  const Index C = candidates.rows();
  RPDHMM_CHECK_ARG(headings.size() == 0 || headings.size() == C, function, "headings",
                   "no headings or " << C << " (one per candidate, NaN for none)",
                   headings.size() << " entries");
  std::vector<Frame> frames;
  frames.reserve(static_cast<size_t>(C));
  for (Index c = 0; c < C; ++c) {
    const VectorXd ref = candidates.row(c).transpose();
    check_type_arguments(type, x_first, ref, center, function);
    const double heading = headings.size() ? headings(c) : kNoHeading;
    check_heading(heading, function, "headings", c);
    frames.push_back(build_frame(type, x_first, ref, center, heading));
  }
  return frames;
}

}  // namespace

std::vector<Frame> candidate_frames(FrameType type, const VectorCRef& x_first,
                                    const MatrixCRef& candidates, const VectorCRef& center,
                                    const VectorCRef& headings) {
  return frames_of(type, x_first, candidates, center, headings, "candidate_frames");
}

namespace {

// A usable frame and (T, m) finite positions `x` for it.
void check_points(const Frame& frame, const MatrixCRef& points, const char* function) {
  check_frame(frame, function);
  const Index m = frame.dim();
  RPDHMM_CHECK_ARG(points.cols() == m, function, "x", "a (T, " << m << ") array",
                   "shape " << detail::shape_str(points.rows(), points.cols()));
  RPDHMM_CHECK_FINITE(points, function, "x");
}

}  // namespace

RowMatrixXd to_intrinsic(const Frame& frame, const MatrixCRef& points) {
  check_points(frame, points, "to_intrinsic");
  return affine_features(points, frame.R, frame.origin, VectorXd::Zero(frame.dim()),
                         VectorXd::Ones(1));
}

RowMatrixXd to_world(const Frame& frame, const MatrixCRef& points) {
  check_points(frame, points, "to_world");
  return affine_features(points, frame.R.transpose(), VectorXd::Zero(frame.dim()), frame.origin,
                         VectorXd::Ones(1));
}

RowMatrixXd features_to_intrinsic(const Frame& frame, const MatrixCRef& features,
                                  const DeltaWindows& windows) {
  check_frame(frame, "features_to_intrinsic");
  feature_orders(features, frame.dim(), windows, "features_to_intrinsic", "features");
  RowMatrixXd out(features.rows(), features.cols());
  apply_to_intrinsic(frame, features, window_sums(windows), out.data());
  return out;
}

RowMatrixXd features_to_world(const Frame& frame, const MatrixCRef& features,
                              const DeltaWindows& windows) {
  check_frame(frame, "features_to_world");
  const Index m = frame.dim();
  feature_orders(features, m, windows, "features_to_world", "features");
  return affine_features(features, frame.R.transpose(), VectorXd::Zero(m), frame.origin,
                         window_sums(windows));
}

CandidateFeatures candidate_features(FrameType type, const MatrixCRef& world_features,
                                     const VectorCRef& x_first, const MatrixCRef& candidates,
                                     const VectorCRef& center, const DeltaWindows& windows,
                                     const VectorCRef& headings) {
  const std::vector<Frame> frames =
      frames_of(type, x_first, candidates, center, headings, "candidate_features");
  const Index m = x_first.size();
  feature_orders(world_features, m, windows, "candidate_features", "features");
  const Index F = world_features.rows(), D = world_features.cols();
  RPDHMM_CHECK_ARG(F >= 1, "candidate_features", "features", "at least one feature frame",
                   "0 rows");
  const VectorXd c = window_sums(windows);
  CandidateFeatures out;
  const Index C = static_cast<Index>(frames.size());
  detail::checked_product("candidate_features", "candidates", {C, F, D});
  out.features.resize(C * F, D);
  out.valid.resize(static_cast<size_t>(C));
  out.why.resize(static_cast<size_t>(C));
  for (Index j = 0; j < C; ++j) {
    const Frame& f = frames[static_cast<size_t>(j)];
    out.valid[static_cast<size_t>(j)] = f.valid;
    out.why[static_cast<size_t>(j)] = f.why;
    if (f.valid)
      apply_to_intrinsic(f, world_features, c, out.features.data() + j * F * D);
    else
      out.features.middleRows(j * F, F).setZero();
  }
  return out;
}

namespace {

void check_anchoring(Anchoring a, const char* function) {
  RPDHMM_CHECK_ARG(a == Anchoring::Origin || a == Anchoring::Paper, function, "anchoring",
                   "Anchoring::Origin or Anchoring::Paper", "the value " << static_cast<int>(a));
}

void check_start_pin(StartPin p, const char* function) {
  RPDHMM_CHECK_ARG(p == StartPin::Frame || p == StartPin::State || p == StartPin::None, function,
                   "pin", "StartPin::Frame, State or None", "the value " << static_cast<int>(p));
}

}  // namespace

const char* anchoring_name(Anchoring a) {
  check_anchoring(a, "anchoring_name");
  return a == Anchoring::Origin ? "origin" : "paper";
}

Anchoring parse_anchoring(const std::string& name) {
  if (name == "origin") return Anchoring::Origin;
  RPDHMM_CHECK_ARG(name == "paper", "model_to_world", "anchoring", "'origin' or 'paper'",
                   "'" << name << "'");
  return Anchoring::Paper;
}

const char* start_pin_name(StartPin p) {
  return name_or_refuse(kStartPinNames, p, &check_start_pin, "start_pin_name");
}

StartPin parse_start_pin(const std::string& name) {
  return parse_name(kStartPinNames, name, "pin_start", "pin", "'frame', 'state' or 'none'");
}

namespace {

// The static dimension of a model in `frame`: m, or m + kOrientationDims for
// a 3-D frame whose model has K * (3 + 3) columns (a pose verb).
Index static_dim(const Frame& frame, Index columns, const DeltaWindows& windows) {
  const Index m = frame.dim(), K = windows.count();
  if (m == 3 && columns == K * (m + kOrientationDims)) return m + kOrientationDims;
  return m;
}

// The frame acting on [x, v]: R on the position, the identity on the
// orientation's tangent coordinates (already relative to the frame), the
// origin on the position only.
Frame pose_frame(const Frame& frame) {
  const Index m = frame.dim(), d = m + kOrientationDims;
  Frame f = frame;
  f.R = RowMatrixXd::Identity(d, d);
  f.R.topLeftCorner(m, m) = frame.R;
  f.origin = VectorXd::Zero(d);
  f.origin.head(m) = frame.origin;
  return f;
}

// model_to_world of a checked frame of any dimension (pose_frame included).
WorldModel move_to_world(const Frame& frame, const MatrixCRef& means, const MatrixCRef& covars,
                         const DeltaWindows& windows, Anchoring anchoring,
                         const VectorCRef& x_traj) {
  const Index m = frame.dim();
  check_model(means, covars, m, windows, "model_to_world");
  const Index N = means.rows(), K = windows.count(), D = K * m;
  VectorXd t = frame.origin;
  if (anchoring == Anchoring::Paper) {
    RPDHMM_CHECK_ARG(is_static_window(windows, 0), "model_to_world", "windows",
                     "window 0 to be the static window (1) for anchoring='paper'",
                     "a window of length " << windows.window(0).size());
    check_point(x_traj, m, "model_to_world", "x_traj");
    t = x_traj - frame.R * means.row(0).head(m).transpose();
  }
  const VectorXd c = window_sums(windows);
  WorldModel out;
  out.means.resize(N, D);
  out.covars.resize(N * D, D);
  RowMatrixXd B = RowMatrixXd::Zero(D, D);  // I_K (x) R
  for (Index k = 0; k < K; ++k) B.block(k * m, k * m, m, m) = frame.R;
  for (Index s = 0; s < N; ++s) {
    for (Index k = 0; k < K; ++k) {
      out.means.row(s).segment(k * m, m).noalias() =
          means.row(s).segment(k * m, m) * frame.R.transpose();
      if (c(k) != 0.0) out.means.row(s).segment(k * m, m) += c(k) * t.transpose();
    }
    const RowMatrixXd S = B * covars.middleRows(s * D, D) * B.transpose();
    out.covars.middleRows(s * D, D) = 0.5 * (S + S.transpose());
  }
  return out;
}

}  // namespace

WorldModel model_to_world(const Frame& frame, const MatrixCRef& means, const MatrixCRef& covars,
                          const DeltaWindows& windows, Anchoring anchoring,
                          const VectorCRef& x_traj) {
  check_frame(frame, "model_to_world");
  check_anchoring(anchoring, "model_to_world");
  if (static_dim(frame, means.cols(), windows) != frame.dim())
    return move_to_world(pose_frame(frame), means, covars, windows, anchoring, x_traj);
  return move_to_world(frame, means, covars, windows, anchoring, x_traj);
}

GenerationInput pin_start(const MatrixCRef& means, const MatrixCRef& covars,
                          const IndexVectorCRef& durations, const VectorCRef& x_traj,
                          const DeltaWindows& windows, StartPin pin, double eps) {
  check_start_pin(pin, "pin_start");
  const Index m = x_traj.size();
  RPDHMM_CHECK_ARG(m == 2 || m == 3 || m == 3 + kOrientationDims, "pin_start", "x_traj",
                   "a point with 2 or 3 coordinates (or 6: a 3-D position and an orientation's "
                   "tangent coordinates)",
                   m << " coordinates");
  check_point(x_traj, m, "pin_start", "x_traj");
  check_model(means, covars, m, windows, "pin_start");
  const Index N = means.rows(), D = means.cols();
  RPDHMM_CHECK_ARG(durations.size() == N, "pin_start", "durations",
                   N << " state durations (one per state)", durations.size() << " entries");
  Index F = 0;
  for (Index s = 0; s < N; ++s) {
    RPDHMM_CHECK_ARG(durations(s) >= 1, "pin_start", "durations",
                     "durations >= 1 (every state visited, eq. 9)",
                     durations(s) << " for state " << s);
    // Checked before adding: an overflowing sum would wrap around and the
    // state sequence below would be written past its end.
    RPDHMM_CHECK_ARG(durations(s) <= kMaxFeatureFrames - F, "pin_start", "durations",
                     "a total duration of at most " << kMaxFeatureFrames << " frames",
                     durations(s) << " for state " << s << " after " << F << " frames");
    F += durations(s);
  }
  if (pin != StartPin::None) {
    RPDHMM_CHECK_ARG(std::isfinite(eps) && eps > 0.0, "pin_start", "eps",
                     "a finite position variance eps > 0", eps);
    RPDHMM_CHECK_ARG(is_static_window(windows, 0), "pin_start", "windows",
                     "window 0 to be the static window (1) to pin the start position",
                     "a window of length " << windows.window(0).size());
  }

  GenerationInput out;
  const Index Np = pin == StartPin::Frame ? N + 1 : N;
  out.means.resize(Np, D);
  out.covars.resize(Np * D, D);
  out.precisions.resize(Np * D, D);
  out.means.topRows(N) = means;
  out.covars.topRows(N * D) = covars;
  if (pin != StartPin::None) {
    const Index target = pin == StartPin::Frame ? N : 0;
    out.means.row(target) = means.row(0);
    out.means.row(target).head(m) = x_traj.transpose();
    auto S = out.covars.middleRows(target * D, D);
    S = covars.topRows(D);
    S.topRows(m).setZero();
    S.leftCols(m).setZero();
    S.topLeftCorner(m, m).diagonal().setConstant(eps);
  }
  for (Index s = 0; s < Np; ++s)
    out.precisions.middleRows(s * D, D) =
        spd_inverse(out.covars.middleRows(s * D, D), s, "pin_start", "covars");

  out.state_index.resize(F);
  Index i = 0;
  for (Index s = 0; s < N; ++s)
    for (Index r = 0; r < durations(s); ++r) out.state_index(i++) = s;
  if (pin == StartPin::Frame) out.state_index(0) = N;
  out.num_positions = F + 2 * windows.max_half_width();
  return out;
}

StateGaussians with_start_frame(const MatrixCRef& means, const MatrixCRef& covars,
                                const StartFrame& start, const VectorCRef& x_start,
                                const char* function) {
  const Index N = means.rows(), D = means.cols(), m = x_start.size();
  RPDHMM_CHECK_ARG(N >= 1 && D >= 1, function, "means", "(N, D) state means with N, D >= 1",
                   "shape " << detail::shape_str(N, D));
  RPDHMM_CHECK_FINITE(means, function, "means");
  RPDHMM_CHECK_ARG(covars.rows() == N * D && covars.cols() == D, function, "covars",
                   "shape (" << N << ", " << D << ", " << D << ")",
                   "a block column of shape " << detail::shape_str(covars.rows(), covars.cols()));
  RPDHMM_CHECK_FINITE(covars, function, "covars");
  RPDHMM_CHECK_ARG(m >= 1 && m <= D && D % m == 0, function, "x_start",
                   "a position whose dimension divides " << D, m << " coordinates");
  check_point(x_start, m, function, "x_start");
  RPDHMM_CHECK_ARG(start.means.rows() == N && start.means.cols() == m &&
                       start.covars.rows() == N * m && start.covars.cols() == m,
                   function, "start_means",
                   "shapes (" << N << ", " << m << ") and (" << N << ", " << m << ", " << m
                              << ") (start_covars)",
                   detail::shape_str(start.means.rows(), start.means.cols())
                       << " and a block column of "
                       << detail::shape_str(start.covars.rows(), start.covars.cols()));
  RPDHMM_CHECK_FINITE(start.means, function, "start_means");
  RPDHMM_CHECK_FINITE(start.covars, function, "start_covars");
  StateGaussians out;
  out.means.resize(N, D);
  out.covars.resize(N * D, D);
  Eigen::LLT<RowMatrixXd> llt(D), llt_s(m);
  for (Index i = 0; i < N; ++i) {
    const auto S = covars.middleRows(i * D, D);
    const auto S_s = start.covars.middleRows(i * m, m);
    RPDHMM_CHECK_ARG(detail::positive_definite(llt.compute(S), S), function, "covars",
                     "positive definite covariances", "a singular one in state " << i);
    RPDHMM_CHECK_ARG(detail::positive_definite(llt_s.compute(S_s), S_s), function,
                     "start_covars", "positive definite covariances",
                     "a singular one in state " << i);
    RowMatrixXd lam = Eigen::PartialPivLU<RowMatrixXd>(S).inverse();
    const RowMatrixXd lam_s = Eigen::PartialPivLU<RowMatrixXd>(S_s).inverse();
    VectorXd eta = lam * means.row(i).transpose();
    lam.topLeftCorner(m, m) += lam_s;
    eta.head(m) += lam_s * (x_start + start.means.row(i).transpose());
    lam = (0.5 * (lam + lam.transpose())).eval();
    RowMatrixXd cv = Eigen::PartialPivLU<RowMatrixXd>(lam).inverse();
    cv = (0.5 * (cv + cv.transpose())).eval();
    out.means.row(i) = (cv * eta).transpose();
    out.covars.middleRows(i * D, D) = cv;
  }
  RPDHMM_CHECK_ARG(out.means.allFinite() && out.covars.allFinite(), function, "covars",
                   "covariances whose product with the start frame stays within the range of a "
                   "double",
                   "a product that overflows to inf or NaN");
  return out;
}

GenerationInput generation_input(const Frame& frame, const MatrixCRef& means,
                                 const MatrixCRef& covars, const IndexVectorCRef& durations,
                                 const VectorCRef& x_traj, const DeltaWindows& windows,
                                 Anchoring anchoring, StartPin pin, double eps,
                                 const StartFrame& start_frame) {
  check_frame(frame, "generation_input");
  check_anchoring(anchoring, "generation_input");
  check_start_pin(pin, "generation_input");
  const Index m = frame.dim();
  const Index ms = x_traj.size() == m + kOrientationDims && m == 3 ? x_traj.size() : m;
  check_point(x_traj, ms, "generation_input", "x_traj");
  if (start_frame.empty()) {
    const WorldModel w = model_to_world(frame, means, covars, windows, anchoring, x_traj);
    return pin_start(w.means, w.covars, durations, x_traj, windows, pin, eps);
  }
  VectorXd x_start = to_intrinsic(frame, x_traj.head(m).transpose()).row(0).transpose();
  if (ms != m && start_frame.means.cols() == ms) {
    // a pose verb's start frame of [x, v]: the start's v passes through as in the model
    x_start.conservativeResize(ms);
    x_start.tail(ms - m) = x_traj.tail(ms - m);
  }
  const StateGaussians s =
      with_start_frame(means, covars, start_frame, x_start, "generation_input");
  const WorldModel w = model_to_world(frame, s.means, s.covars, windows, anchoring, x_traj);
  return pin_start(w.means, w.covars, durations, x_traj, windows, pin, eps);
}

}  // namespace rpdhmm
