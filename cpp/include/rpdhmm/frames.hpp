// rpdhmm/frames.hpp - intrinsic coordinate systems C1-C4 (paper Sec. III-B)
// and the transformation of a trained model to the world (Sec. IV, eq. 12-15).
//
// A frame maps a world point p to intrinsic coordinates p' = R^T (p - o) for an
// origin o and an orthogonal m x m matrix R whose columns are the intrinsic
// axes written in world coordinates (m = 2 or 3). Velocities, accelerations
// and every other delta parameter use R alone. The four types of the paper,
// built from the trajector's first position x_1 (x(0) in training, the current
// position x_traj in generation), a reference point x_r and the workspace
// centre x_center:
//
//   C1  o = x_r; camera axes, except that the first (x) axis is inverted when
//       the first coordinate of x_1 - x_r is negative, so that every sample
//       starts on the +x side. R = diag(-1, 1[, 1]) or I (det -1 or +1).
//       With a heading psi (the yaw of the reference object's x axis about
//       the vertical z in 3-D, its angle in the image plane in 2-D, radians;
//       SPEC 9): the axes are Rz(psi) (in 2-D the plane rotation R(psi))
//       instead of the world's, and the flip applies in them:
//       R = Rz(psi) diag(-1, 1[, 1]) when the first coordinate of
//       Rz(psi)^T (x_1 - x_r) is negative, else Rz(psi). No heading (NaN, the
//       default) is the world's axes above, bit for bit.
//   C2  o = x_r; first axis e1 = (x_1 - x_r) / |x_1 - x_r|.
//       m = 2: e2 = e1 turned by +90 degrees, (-e1_y, e1_x); det R = +1.
//       m = 3: the world vertical is the third axis z (x, y horizontal, as
//       for a table seen from above with z up); e2 is z made orthogonal to
//       e1, e2 = (z - (z.e1) e1) / |...|, and e3 = e1 x e2 so det R = +1.
//       Degenerate when x_r = x_1, in 3-D also when x_1 - x_r is vertical
//       (e2 undefined), and when |x_1 - x_r|^2 overflows or underflows the
//       double range, so that e1 cannot be normalised (|x_1 - x_r| beyond
//       about 1.3e154 or, for points that differ, below about 1.5e-154).
//   C3  o = x_1; camera axes (R = I).
//   C4  o = x_center; camera axes (R = I).
//   C5  two references x_a, x_b (x_ref holds 2m entries, x_a then x_b; a
//       verb that refers to a pair, "place it between A and B"):
//       o = (x_a + x_b) / 2 and C1's axes at it: camera axes, the first
//       inverted when the first coordinate of x_1 - o is negative (strictly).
//   C6  the same pair, axes along it: o = (x_a + x_b) / 2,
//       e1 = (x_b - x_a) / |x_b - x_a| for the pair in lexicographic order of
//       its coordinates. m = 2: e2 = e1 turned by +90 degrees; m = 3: e2 the
//       world vertical z made orthogonal to e1, e3 = e1 x e2. When the first
//       position lies strictly on the negative side of the last axis (e2 for
//       m = 2, e3 for m = 3), the frame is turned by 180 degrees about its
//       normal (m = 2) or its vertical (m = 3): e1 and that axis negated, so
//       det R = +1 and the start's last coordinate is >= 0. Degenerate when
//       x_a = x_b, in 3-D also when x_b - x_a is vertical, and when the
//       distance leaves the double range.
//   C5 and C6 are the same for (a, b) and (b, a).
//
// C2 to C6 ignore a heading. A heading must be NaN (none) or finite.
//
// A degenerate candidate is not an error: make_frame returns a Frame with
// valid = false and the reason in `why` (R = I and o = x_r, so nothing is NaN);
// transforms refuse an invalid frame, and one whose R is not finite and
// orthogonal or whose origin is not finite (a frame put together by hand or
// from a pickle), with std::invalid_argument. A point counts as coinciding
// when the distance is at most kDegenerateTolerance times the larger
// coordinate magnitude of the two points. Every function checks its
// arguments, enum values included, and throws std::invalid_argument.
//
// Feature vectors xi_t = [Delta^(0) x_t, ..., Delta^(K-1) x_t] (K blocks of m,
// see delta.hpp) transform as xi'^(k) = R^T (xi^(k) - c_k o) with
// c_k = sum_tau w^(k)(tau): translation reaches only windows that do not sum
// to zero. For the paper's windows c = (1, 0, 0): o is subtracted from the
// static block only and the transform is (I_K (x) R^T) on what remains.
// Because every R is orthogonal the transforms preserve volume, so
// log-likelihoods in different frames are comparable (Sec. III-B).
//
// Pose verbs (SPEC 9): in 3-D a model's static vector may be [x, v] (6
// entries), x the position and v the orientation's tangent coordinates
// relative to the frame (kOrientationDims = 3; see rpdhmm.orientation). The
// frame acts on the position of every delta block (R, and the origin on the
// static block) and v passes through unchanged: model_to_world and
// generation_input recognise such a model by its K * 6 columns and such an
// x_traj by its 6 entries, and pin_start pins all 6 (x_traj and the start's v).
#pragma once

#include <limits>
#include <string>
#include <vector>

#include "rpdhmm/delta.hpp"
#include "rpdhmm/fwd.hpp"

namespace rpdhmm {

/// The paper's intrinsic coordinate system types (Sec. III-B).
/// C5 and C6 extend them to verbs with two references (SPEC 11).
enum class FrameType { C1 = 1, C2 = 2, C3 = 3, C4 = 4, C5 = 5, C6 = 6 };

/// "C1" .. "C6".
const char* frame_type_name(FrameType type);
/// The type named "C1" .. "C6"; throws std::invalid_argument otherwise.
FrameType parse_frame_type(const std::string& name);
/// Whether the type has estimated references (C1, C2: one; C5, C6: two); C3 and
/// C4 do not (their origins are x_1 and x_center).
bool frame_needs_reference(FrameType type);
/// How many estimated references the type has: 0 (C3, C4), 1 (C1, C2), 2 (C5, C6).
int frame_reference_count(FrameType type);

/// Tangent coordinates of an orientation beside a 3-D position in a pose
/// verb's static vector [x, v].
constexpr Index kOrientationDims = 3;

/// Relative distance below which two points coincide for make_frame.
constexpr double kDegenerateTolerance = 1e-9;

/// A reference without a heading (make_frame's default): C1 keeps the world's axes.
constexpr double kNoHeading = std::numeric_limits<double>::quiet_NaN();

/// One intrinsic coordinate system: p' = R^T (p - origin).
struct Frame {
  FrameType type = FrameType::C3;
  /// m x m orthogonal; column j is intrinsic axis j in world coordinates.
  RowMatrixXd R;
  /// The origin o in world coordinates (m entries).
  VectorXd origin;
  /// False for a degenerate candidate (see `why`).
  bool valid = true;
  /// Empty when valid; otherwise why the candidate defines no frame.
  std::string why;

  Index dim() const { return R.rows(); }
};

/// The frame of `type` for the trajector's first position `x_first`, the
/// reference point `x_ref` (C1, C2; 2m entries, the pair, for C5 and C6; ignored by
/// C3 and C4) and the workspace
/// centre `center` (C4; ignored by the others). An argument that is not needed
/// may be empty (size 0). m = x_first.size() must be 2 or 3; throws
/// std::invalid_argument for a wrong size or a non-finite entry. A degenerate
/// C2 candidate gives valid = false, never an exception. `heading`: the
/// reference object's heading for C1 (see above), kNoHeading for none.
Frame make_frame(FrameType type, const VectorCRef& x_first, const VectorCRef& x_ref,
                 const VectorCRef& center, double heading = kNoHeading);

/// The frames of `type` for every row of `candidates` (C x m; C x 2m, the
/// pairs, for C5 and C6), as make_frame.
/// `headings`: empty (no candidate has one) or C entries, the heading of each
/// candidate, NaN where it has none.
std::vector<Frame> candidate_frames(FrameType type, const VectorCRef& x_first,
                                    const MatrixCRef& candidates, const VectorCRef& center,
                                    const VectorCRef& headings = VectorXd());

/// Positions (T x m) from world to intrinsic coordinates: rows p^T -> (p - o)^T R.
RowMatrixXd to_intrinsic(const Frame& frame, const MatrixCRef& points);
/// Positions (T x m) from intrinsic to world coordinates: rows p'^T -> p'^T R^T + o^T.
RowMatrixXd to_world(const Frame& frame, const MatrixCRef& points);

/// Feature vectors (F x K*m, blocks as in DeltaWindows::features) from world to
/// intrinsic coordinates: xi'^(k) = R^T (xi^(k) - c_k o). Equal to the features
/// of the intrinsic trajectory.
RowMatrixXd features_to_intrinsic(const Frame& frame, const MatrixCRef& features,
                                  const DeltaWindows& windows);
/// The inverse of features_to_intrinsic: xi^(k) = R xi'^(k) + c_k o.
RowMatrixXd features_to_world(const Frame& frame, const MatrixCRef& features,
                              const DeltaWindows& windows);

/// Intrinsic features of one trajectory in many candidate frames, from its
/// world features (F x K*m) computed once: the frames of `type` for every row
/// of `candidates` (C x m). Result (C*F) x K*m, rows [c*F, (c+1)*F) for
/// candidate c; rows of an invalid candidate are zero and valid[c] is false.
/// For C3 and C4 every block is the same frame's features. This is the learner's
/// inner loop (eq. 8 scores each demonstration in every candidate frame).
/// `headings` as for candidate_frames.
struct CandidateFeatures {
  RowMatrixXd features;
  std::vector<bool> valid;
  std::vector<std::string> why;
};
CandidateFeatures candidate_features(FrameType type, const MatrixCRef& world_features,
                                     const VectorCRef& x_first, const MatrixCRef& candidates,
                                     const VectorCRef& center, const DeltaWindows& windows,
                                     const VectorCRef& headings = VectorXd());

/// Where the translation of a model goes when it is moved to the world
/// (SPEC 6.2).
enum class Anchoring {
  /// Position means R mu^(0)(s) + o, with o the frame's origin (x_r for C1/C2,
  /// x_traj for C3, x_center for C4): the model keeps its learned placement
  /// relative to the reference. The default.
  Origin,
  /// The paper's eq. 12: R (mu^(0)(s) - mu^(0)(1)) + x_traj, state 1 placed at
  /// the trajector. Equal to Origin for C3 when mu^(0)(1) = 0.
  Paper,
};
/// "origin" / "paper"; parse throws std::invalid_argument on another name.
const char* anchoring_name(Anchoring a);
Anchoring parse_anchoring(const std::string& name);

/// Which feature frames the start constraint (eq. 15) holds at x_traj.
enum class StartPin {
  /// Only feature frame 0: an extra pinned state (index N) is used for that
  /// frame; the rest of state 1 keeps its learned parameters. The default.
  Frame,
  /// The paper's eq. 15: every frame of state 1 (state 1 itself is pinned).
  State,
  /// No start constraint.
  None,
};
/// "frame" / "state" / "none"; parse throws std::invalid_argument on another name.
const char* start_pin_name(StartPin p);
StartPin parse_start_pin(const std::string& name);

/// State means and full covariances of a model in world coordinates.
struct WorldModel {
  RowMatrixXd means;   ///< N x K*m
  RowMatrixXd covars;  ///< (N*K*m) x K*m block column
};

/// Move a model trained in `frame` to the world (eq. 12-14): delta means
/// R mu^(k)(s) (eq. 13), each full K*m x K*m covariance as
/// (I_K (x) R) Sigma(s) (I_K (x) R)^T (eq. 14, including the cross-covariances
/// between delta orders), and the position means as `anchoring` says; `x_traj`
/// is used by Anchoring::Paper only (may be empty otherwise). In general the
/// translation t = o (Origin) or t = x_traj - R mu^(0)(1) (Paper) enters block
/// k as c_k t. Paper anchoring needs window 0 to be the static window (1).
WorldModel model_to_world(const Frame& frame, const MatrixCRef& means, const MatrixCRef& covars,
                          const DeltaWindows& windows, Anchoring anchoring,
                          const VectorCRef& x_traj);

/// Per state, the positions relative to the trajector's first position in
/// the intrinsic frame, learned from the training demonstrations: the start
/// frame of a model. Empty (no rows) when the model has none.
struct StartFrame {
  RowMatrixXd means;   ///< N x m
  RowMatrixXd covars;  ///< (N*m) x m block column of symmetric positive definite blocks
  bool empty() const { return means.size() == 0 && covars.size() == 0; }
};

/// State means and full covariances of a model (N x D, (N*D) x D block column).
struct StateGaussians {
  RowMatrixXd means;
  RowMatrixXd covars;
};

/// Each state's Gaussian times its position Gaussian relative to the start:
/// state i becomes N(mu_i, Sigma_i) * N_pos(x_start + mu'_i, Sigma'_i), with
/// precisions adding on the position block, Lambda = Sigma_i^-1 + P^T Sigma'_i^-1 P,
/// mu = Lambda^-1 (Sigma_i^-1 mu_i + P^T Sigma'_i^-1 (x_start + mu'_i)). `means`
/// (N x D) and `covars` ((N*D) x D) are the model in the intrinsic frame,
/// `start` its start frame (N x m, (N*m) x m) and `x_start` (m) the trajector's
/// position in that frame; m must divide D. Where the demonstrations agree
/// relative to the landmark the first factor decides, where they agree
/// relative to their start the second, as a task-parameterised GMM weighs its
/// frames. Throws std::invalid_argument naming `function` on inconsistent
/// shapes, non-finite values or a singular covariance.
StateGaussians with_start_frame(const MatrixCRef& means, const MatrixCRef& covars,
                                const StartFrame& start, const VectorCRef& x_start,
                                const char* function = "with_start_frame");

/// What the trajectory generator takes (eq. 9, 24): state parameters, state
/// precisions and, for every feature frame, the state it is drawn from.
struct GenerationInput {
  RowMatrixXd means;       ///< N' x K*m state means
  RowMatrixXd covars;      ///< (N'*K*m) x K*m state covariances
  RowMatrixXd precisions;  ///< (N'*K*m) x K*m, the inverses of covars
  /// F = sum_s d_s entries: feature frame i uses state state_index[i].
  Eigen::Matrix<Index, Eigen::Dynamic, 1> state_index;
  /// T = F + 2L', the number of positions of the generated trajectory.
  Index num_positions = 0;
};

/// The state sequence of eq. 9 (state s repeated durations[s] times) with the
/// start pin of eq. 15 applied to world state parameters: position mean x_traj,
/// position covariance eps*I, position/delta cross-covariances 0, the delta
/// blocks of state 1 kept. StartPin::Frame appends the pinned state as state N
/// and uses it for feature frame 0 only (N' = N + 1); StartPin::State replaces
/// state 1 (N' = N); StartPin::None leaves the model as it is. Window 0 must
/// be the static window (1) unless the pin is None. Every covariance must be
/// symmetric positive definite; precisions are computed here.
GenerationInput pin_start(const MatrixCRef& means, const MatrixCRef& covars,
                          const IndexVectorCRef& durations, const VectorCRef& x_traj,
                          const DeltaWindows& windows, StartPin pin, double eps);

/// The generator's input for a model trained in intrinsic coordinates, in the
/// scene of `frame` (built with make_frame from x_first = x_traj): with a
/// non-empty `start_frame`, with_start_frame at x_traj's intrinsic position,
/// then model_to_world and pin_start. For a pose verb (3-D frame, means of
/// K * 6 columns) x_traj is [x, v] (6 entries): the frame is built from x; a
/// start frame of 3 columns acts on x only, one of 6 on [x, v] at
/// [x_traj's intrinsic position, v] (its orientation part in the model's
/// tangent coordinates, as the caller maps it for this start).
GenerationInput generation_input(const Frame& frame, const MatrixCRef& means,
                                 const MatrixCRef& covars, const IndexVectorCRef& durations,
                                 const VectorCRef& x_traj, const DeltaWindows& windows,
                                 Anchoring anchoring, StartPin pin, double eps,
                                 const StartFrame& start_frame = StartFrame());

}  // namespace rpdhmm
