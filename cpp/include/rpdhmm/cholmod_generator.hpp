// rpdhmm/cholmod_generator.hpp - eq. 24 by a general sparse Cholesky (CHOLMOD).
//
// The same problem as generator.hpp, solved independently: W (eq. 22) and the
// block-diagonal P are built as sparse matrices, W^T P W and W^T P mu by sparse
// products, and the system by CHOLMOD's analyze / factorize / solve with a
// fill-reducing ordering. It places no assumption on the structure of W, so
// it takes windows of any length and cross-checks the banded generator. Part
// of the optional target rpdhmm::cholmod (built when SuiteSparse is found).
//
// Input conventions and argument checks are those of TrajectorySystem. A
// system that is not positive definite, or whose reciprocal condition
// estimate (cholmod_rcond) is below `kCholmodRcondTolerance`, throws
// std::invalid_argument naming the precisions; a CHOLMOD failure (e.g. out of
// memory) throws std::runtime_error with CHOLMOD's message. Nothing aborts.
#pragma once

#include "rpdhmm/delta.hpp"
#include "rpdhmm/fwd.hpp"
#include "rpdhmm/generator.hpp"

namespace rpdhmm {

/// Systems whose CHOLMOD reciprocal condition estimate is below this are
/// reported as singular.
constexpr double kCholmodRcondTolerance = 1e-14;

/// x_hat of eq. 24 (T x m) from per-frame means (F x K m) and precisions
/// ((F K m) x (K m) block column, or F x (K m) diagonal), by CHOLMOD.
RowMatrixXd cholmod_mlpg(const DeltaWindows& windows, const MatrixCRef& means,
                         const MatrixCRef& precisions, PrecisionForm form);

/// x_hat of eq. 24 (T x m) from N state means and precisions and the state of
/// every feature frame (length F, values in [0, N)), by CHOLMOD.
RowMatrixXd cholmod_mlpg_states(const DeltaWindows& windows, const MatrixCRef& state_means,
                                const MatrixCRef& state_precisions, PrecisionForm form,
                                const IndexVectorCRef& state_index);

}  // namespace rpdhmm
