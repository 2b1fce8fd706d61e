// rpdhmm/fwd.hpp - the array types every kernel takes and returns.
//
// Trajectories and feature sequences are row-major (one frame per row), so
// C-ordered NumPy arrays cross the Python boundary without a copy. Stacks of
// square matrices (per-frame precisions, per-state covariances) travel as a
// row-major (K*d) x d block column: rows [k*d, (k+1)*d) hold matrix k.
#pragma once

#include <Eigen/Core>

namespace rpdhmm {

using Index = Eigen::Index;

using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using VectorXd = Eigen::VectorXd;
/// Deprecated, removed in the next release (no function takes it).
using VectorXi [[deprecated("use Eigen::VectorXi")]] = Eigen::Matrix<int, Eigen::Dynamic, 1>;

/// Read-only view of a row-major matrix (a T x m trajectory, a stack of blocks).
using MatrixCRef = Eigen::Ref<const RowMatrixXd>;
/// Writable view of a row-major matrix. Deprecated, removed in the next
/// release (no function takes it).
using MatrixRef [[deprecated("use Eigen::Ref<RowMatrixXd>")]] = Eigen::Ref<RowMatrixXd>;
/// Read-only view of a vector.
using VectorCRef = Eigen::Ref<const VectorXd>;
/// Read-only view of an int vector (state indices, sequence lengths).
using IndexVectorCRef = Eigen::Ref<const Eigen::Matrix<Eigen::Index, Eigen::Dynamic, 1>>;

/// Version of the library, e.g. "0.1.0".
const char* version();

}  // namespace rpdhmm
