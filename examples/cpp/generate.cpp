// A place-on-like motion from a two-state model trained in a C1 frame:
// move the model to a new scene (eq. 12-14), pin the start (eq. 15) and
// generate the maximum-likelihood trajectory with its uncertainty (eq. 24).
//
// Build against an installed rpdhmm with examples/cpp/CMakeLists.txt:
//   cmake -S examples/cpp -B build/example -DCMAKE_PREFIX_PATH=/usr/local
//   cmake --build build/example && build/example/generate
#include <rpdhmm/rpdhmm.hpp>

#include <cmath>
#include <iostream>

int main() {
  using rpdhmm::RowMatrixXd;
  const auto windows = rpdhmm::DeltaWindows::standard();
  const rpdhmm::Index m = 2, D = 3 * m, N = 2;

  // Intrinsic model (C1: origin at the landmark): state 1 above and to the
  // right of the landmark, state 2 resting on top of it (24 px up).
  RowMatrixXd means = RowMatrixXd::Zero(N, D);
  means.row(0) << 60.0, 50.0, -2.0, 0.0, 0.0, 0.0;
  means.row(1) << 0.0, 24.0, 0.0, 0.0, 0.0, 0.0;
  RowMatrixXd covars = RowMatrixXd::Zero(N * D, D);
  const double var[2][6] = {{400, 400, 4, 4, 1, 1}, {4, 4, 1, 1, 0.5, 0.5}};
  for (rpdhmm::Index s = 0; s < N; ++s)
    for (rpdhmm::Index d = 0; d < D; ++d) covars(s * D + d, d) = var[s][d];
  rpdhmm::IndexVector durations(N);
  durations << 25, 20;

  // The new scene: the trajector at (250, 60), the landmark at (110, 75).
  rpdhmm::VectorXd x_traj(m), x_ref(m), center(m);
  x_traj << 250.0, 60.0;
  x_ref << 110.0, 75.0;
  center << 160.0, 120.0;
  const auto frame = rpdhmm::make_frame(rpdhmm::FrameType::C1, x_traj, x_ref, center);
  const auto input =
      rpdhmm::generation_input(frame, means, covars, durations, x_traj, windows,
                               rpdhmm::Anchoring::Origin, rpdhmm::StartPin::Frame, 1e-4);

  const rpdhmm::TrajectorySystem system(windows, input.means, input.precisions,
                                        rpdhmm::PrecisionForm::kFull, input.state_index);
  const RowMatrixXd& x = system.mean();
  const RowMatrixXd cov = system.covariance_blocks();
  const rpdhmm::Index T = x.rows();
  std::cout << "rpdhmm " << rpdhmm::version() << ": " << T << " positions from (" << x(1, 0)
            << ", " << x(1, 1) << ") to (" << x(T - 1, 0) << ", " << x(T - 1, 1)
            << "), final std " << std::sqrt(cov((T - 1) * m + 1, 1)) << " px\n";
  // The start is pinned at the trajector, the end rests on the landmark.
  const bool ok = std::abs(x(1, 0) - 250.0) < 0.1 && std::abs(x(1, 1) - 60.0) < 0.1 &&
                  std::abs(x(T - 1, 0) - 110.0) < 3.0 && std::abs(x(T - 1, 1) - 99.0) < 3.0;
  return ok ? 0 : 1;
}
