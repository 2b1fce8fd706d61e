// Uses the installed library through find_package(rpdhmm): delta features of
// a short ramp must be its slope.
#include <rpdhmm/rpdhmm.hpp>

#include <cmath>
#include <iostream>

int main() {
  const auto windows = rpdhmm::DeltaWindows::standard();
  rpdhmm::RowMatrixXd x(5, 2);
  for (int t = 0; t < 5; ++t) x.row(t) << 2.0 * t, -1.0 * t;
  const rpdhmm::RowMatrixXd xi = windows.features(x);
  const bool ok = xi.rows() == 3 && std::abs(xi(0, 2) - 2.0) < 1e-12 &&
                  std::abs(xi(0, 3) + 1.0) < 1e-12 && std::abs(xi(0, 4)) < 1e-12;
  std::cout << "rpdhmm " << rpdhmm::version() << " consumer: " << (ok ? "ok" : "WRONG") << "\n";
  return ok ? 0 : 1;
}
