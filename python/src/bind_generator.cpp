// Bindings for rpdhmm/generator.hpp and rpdhmm/cholmod_generator.hpp.
//
// Argument shapes are checked here (with the GIL held), then the kernels run
// with the GIL released. Precisions arrive as (count, K m, K m) for full
// blocks or (count, K m) for diagonals; `diagonal` says which.
#include <cstdint>
#include <utility>
#include <vector>

#include "bindings.hpp"
#include "rpdhmm/generator.hpp"
#ifdef RPDHMM_HAS_CHOLMOD
#include "rpdhmm/cholmod_generator.hpp"
#endif

namespace rpdhmm {
namespace python {
namespace {

using IndexArray = py::array_t<Index, py::array::c_style | py::array::forcecast>;
using ConstMap = Eigen::Map<const RowMatrixXd>;

ConstMap matrix_of(const DoubleArray& a, const char* function, const char* argument) {
  RPDHMM_CHECK_ARG(a.ndim() == 2, function, argument, "a 2-D array", "shape " << shape_of(a));
  return ConstMap(a.data(), a.shape(0), a.shape(1));
}

ConstMap precisions_of(const DoubleArray& a, bool diagonal, const char* function,
                       const char* argument) {
  if (diagonal) return matrix_of(a, function, argument);
  return block_stack(a, function, argument);
}

Eigen::Map<const Eigen::Matrix<Index, Eigen::Dynamic, 1>> index_of(const IndexArray& a,
                                                                   const char* function) {
  RPDHMM_CHECK_ARG(a.ndim() == 1, function, "state_index", "a 1-D array of state indices",
                   "shape " << shape_of(a));
  return {a.data(), a.shape(0)};
}

PrecisionForm form_of(bool diagonal) {
  return diagonal ? PrecisionForm::kDiagonal : PrecisionForm::kFull;
}

// A NumPy array of the given shape that owns `m`'s buffer (no copy).
py::array_t<double> adopt(RowMatrixXd&& m, std::vector<py::ssize_t> shape) {
  if (m.size() == 0) return py::array_t<double>(shape);
  auto* owner = new RowMatrixXd(std::move(m));
  py::capsule free_owner(owner, [](void* p) { delete static_cast<RowMatrixXd*>(p); });
  return py::array_t<double>(shape, owner->data(), free_owner);
}

py::array_t<double> trajectory(RowMatrixXd&& x) {
  const py::ssize_t T = x.rows(), m = x.cols();
  return adopt(std::move(x), {T, m});
}

// Conditions from arrays: equalities (n, 3) [position, window, coordinate]
// with their values (n,); Gaussians (g, 2) [position, window] with means
// (g, m) and precisions (g, m, m). None for no conditions.
Conditions conditions_of(const py::object& eq_index, const py::object& eq_value,
                         const py::object& g_index, const py::object& g_mean,
                         const py::object& g_precision, const py::object& lin_position,
                         const py::object& lin_coef, const py::object& lin_value,
                         const py::object& lin_curvature, const py::object& lin_center,
                         const char* function) {
  Conditions c;
  if (!lin_position.is_none()) {
    const auto pos = lin_position.cast<IndexArray>();
    const auto coef = lin_coef.cast<DoubleArray>();
    const auto val = lin_value.cast<DoubleArray>();
    RPDHMM_CHECK_ARG(pos.ndim() == 1 && coef.ndim() == 2 && coef.shape(0) == pos.shape(0) &&
                         val.ndim() == 1 && val.shape(0) == pos.shape(0),
                     function, "conditions",
                     "linear conditions as (n,) positions, (n, m) coefficients and (n,) values",
                     "shapes " << shape_of(pos) << ", " << shape_of(coef) << " and "
                               << shape_of(val));
    const Index m = coef.shape(1);
    DoubleArray curv, cen;
    if (!lin_curvature.is_none()) {
      curv = lin_curvature.cast<DoubleArray>();
      cen = lin_center.cast<DoubleArray>();
      RPDHMM_CHECK_ARG(curv.ndim() == 3 && curv.shape(0) == pos.shape(0) &&
                           curv.shape(1) == m && curv.shape(2) == m && cen.ndim() == 2 &&
                           cen.shape(0) == pos.shape(0) && cen.shape(1) == m,
                       function, "conditions",
                       "linear curvatures as an (n, m, m) array with (n, m) centres",
                       "shapes " << shape_of(curv) << " and " << shape_of(cen));
    }
    for (py::ssize_t n = 0; n < pos.shape(0); ++n) {
      Conditions::Linear l;
      l.position = pos.at(n);
      l.coefficients = Eigen::Map<const Eigen::VectorXd>(coef.data() + n * m, m);
      l.value = val.at(n);
      if (!lin_curvature.is_none()) {
        l.curvature = Eigen::Map<const RowMatrixXd>(curv.data() + n * m * m, m, m);
        l.center = Eigen::Map<const Eigen::VectorXd>(cen.data() + n * m, m);
      }
      c.linear.push_back(std::move(l));
    }
  }
  if (!eq_index.is_none()) {
    const auto idx = eq_index.cast<IndexArray>();
    const auto val = eq_value.cast<DoubleArray>();
    RPDHMM_CHECK_ARG(idx.ndim() == 2 && idx.shape(1) == 3 && val.ndim() == 1 &&
                         val.shape(0) == idx.shape(0),
                     function, "conditions",
                     "equalities as an (n, 3) index [position, window, coordinate] and (n,) "
                     "values",
                     "shapes " << shape_of(idx) << " and " << shape_of(val));
    for (py::ssize_t n = 0; n < idx.shape(0); ++n)
      c.equalities.push_back({idx.at(n, 0), idx.at(n, 1), idx.at(n, 2), val.at(n)});
  }
  if (!g_index.is_none()) {
    const auto idx = g_index.cast<IndexArray>();
    const auto mu = g_mean.cast<DoubleArray>();
    const auto p = g_precision.cast<DoubleArray>();
    RPDHMM_CHECK_ARG(idx.ndim() == 2 && idx.shape(1) == 2 && mu.ndim() == 2 &&
                         mu.shape(0) == idx.shape(0) && p.ndim() == 3 &&
                         p.shape(0) == idx.shape(0) && p.shape(1) == mu.shape(1) &&
                         p.shape(2) == mu.shape(1),
                     function, "conditions",
                     "Gaussians as an (n, 2) index [position, window], (n, m) means and "
                     "(n, m, m) precisions",
                     "shapes " << shape_of(idx) << ", " << shape_of(mu) << " and "
                               << shape_of(p));
    const Index m = mu.ndim() == 2 ? mu.shape(1) : 0;
    for (py::ssize_t n = 0; n < idx.shape(0); ++n) {
      Conditions::Gaussian g;
      g.position = idx.at(n, 0);
      g.window = idx.at(n, 1);
      g.mean = Eigen::Map<const Eigen::VectorXd>(mu.data() + n * m, m);
      g.precision =
          Eigen::Map<const RowMatrixXd>(p.data() + n * m * m, m, m);
      c.gaussians.push_back(std::move(g));
    }
  }
  return c;
}

TrajectorySystem system_from_frames(const DeltaWindows& w, const DoubleArray& means,
                                    const DoubleArray& precisions, bool diagonal,
                                    const py::object& eq_index, const py::object& eq_value,
                                    const py::object& g_index, const py::object& g_mean,
                                    const py::object& g_precision,
                                    const py::object& lin_position, const py::object& lin_coef,
                                    const py::object& lin_value,
                                    const py::object& lin_curvature,
                                    const py::object& lin_center) {
  const auto mu = matrix_of(means, "mlpg", "means");
  const auto p = precisions_of(precisions, diagonal, "mlpg", "precisions");
  const Conditions c = conditions_of(eq_index, eq_value, g_index, g_mean, g_precision, lin_position,
                                     lin_coef, lin_value, lin_curvature, lin_center, "mlpg");
  py::gil_scoped_release release;
  if (c.empty()) return TrajectorySystem(w, mu, p, form_of(diagonal));
  return TrajectorySystem(w, mu, p, form_of(diagonal), c);
}

TrajectorySystem system_from_states(const DeltaWindows& w, const DoubleArray& means,
                                    const DoubleArray& precisions, const IndexArray& index,
                                    bool diagonal, const py::object& eq_index,
                                    const py::object& eq_value, const py::object& g_index,
                                    const py::object& g_mean, const py::object& g_precision,
                                    const py::object& lin_position, const py::object& lin_coef,
                                    const py::object& lin_value,
                                    const py::object& lin_curvature,
                                    const py::object& lin_center) {
  const auto mu = matrix_of(means, "mlpg_states", "state_means");
  const auto p = precisions_of(precisions, diagonal, "mlpg_states", "state_precisions");
  const auto q = index_of(index, "mlpg_states");
  const Conditions c =
      conditions_of(eq_index, eq_value, g_index, g_mean, g_precision, lin_position, lin_coef,
                    lin_value, lin_curvature, lin_center, "mlpg_states");
  py::gil_scoped_release release;
  if (c.empty()) return TrajectorySystem(w, mu, p, form_of(diagonal), q);
  return TrajectorySystem(w, mu, p, form_of(diagonal), q, c);
}

// Obstacles from arrays: centres (n, m) of which the first dims[j] entries
// count, radii (n,).
std::vector<Obstacle> obstacles_of(const DoubleArray& centers, const py::array& dims_in,
                                   const DoubleArray& radii, const char* function) {
  RPDHMM_CHECK_ARG(dims_in.dtype().kind() == 'i' || dims_in.dtype().kind() == 'u', function,
                   "obstacles", "integer numbers of coordinates (obstacle_dim)",
                   "an array of dtype kind '" << dims_in.dtype().kind() << "'");
  const IndexArray dims = dims_in.cast<IndexArray>();
  RPDHMM_CHECK_ARG(centers.ndim() == 2 && dims.ndim() == 1 && radii.ndim() == 1 &&
                       dims.shape(0) == centers.shape(0) && radii.shape(0) == centers.shape(0),
                   function, "obstacles",
                   "obstacles as (n, m) centres, (n,) numbers of coordinates and (n,) radii",
                   "shapes " << shape_of(centers) << ", " << shape_of(dims) << " and "
                             << shape_of(radii));
  const Index n = centers.shape(0), m = centers.shape(1);
  std::vector<Obstacle> out(static_cast<size_t>(n));
  for (Index j = 0; j < n; ++j) {
    const Index d = dims.at(j);
    RPDHMM_CHECK_ARG(d >= 1 && d <= m, function, "obstacles",
                     "obstacle centres of 1 to " << m << " coordinates",
                     d << " in obstacle " << j);
    out[static_cast<size_t>(j)].center =
        Eigen::Map<const Eigen::VectorXd>(centers.data() + j * m, d);
    out[static_cast<size_t>(j)].radius = radii.at(j);
  }
  return out;
}

// max_rounds as the int of ClearanceOptions, checked here (a Python int of any size comes in).
int rounds_of(Index max_rounds, const char* function) {
  RPDHMM_CHECK_ARG(max_rounds >= 1 && max_rounds <= 1000000, function, "max_rounds",
                   "an integer from 1 to 1000000", max_rounds);
  return static_cast<int>(max_rounds);
}

// The conditions, obstacles and options of a keep_clear call, then `solve`(c,
// obstacles, report, options) with the GIL released; (system, rounds, held).
template <typename Solve>
py::tuple keep_clear_call(const char* fn, const py::object& eq_index, const py::object& eq_value,
                          const py::object& g_index, const py::object& g_mean,
                          const py::object& g_precision, const DoubleArray& centers,
                          const py::array& dims, const DoubleArray& radii, Index max_rounds,
                          double tolerance, Solve solve) {
  const Conditions c = conditions_of(eq_index, eq_value, g_index, g_mean, g_precision, py::none(),
                                     py::none(), py::none(), py::none(), py::none(), fn);
  const std::vector<Obstacle> obs = obstacles_of(centers, dims, radii, fn);
  ClearanceReport rep;
  ClearanceOptions opt;
  opt.max_rounds = rounds_of(max_rounds, fn);
  opt.tolerance = tolerance;
  TrajectorySystem sys;
  {
    py::gil_scoped_release release;
    sys = solve(c, obs, &rep, opt);
  }
  py::array_t<Index> held({static_cast<py::ssize_t>(rep.held.size()), py::ssize_t{2}});
  for (size_t a = 0; a < rep.held.size(); ++a) {
    held.mutable_at(a, 0) = rep.held[a].first;
    held.mutable_at(a, 1) = rep.held[a].second;
  }
  return py::make_tuple(std::move(sys), rep.rounds, held);
}

py::tuple clear_from_states(const DeltaWindows& w, const DoubleArray& means,
                            const DoubleArray& precisions, const IndexArray& index, bool diagonal,
                            const DoubleArray& centers, const py::array& dims,
                            const DoubleArray& radii, const py::object& eq_index,
                            const py::object& eq_value, const py::object& g_index,
                            const py::object& g_mean, const py::object& g_precision,
                            Index max_rounds, double tolerance) {
  const char* fn = "mlpg_states";
  const auto mu = matrix_of(means, fn, "state_means");
  const auto p = precisions_of(precisions, diagonal, fn, "state_precisions");
  const auto q = index_of(index, fn);
  return keep_clear_call(fn, eq_index, eq_value, g_index, g_mean, g_precision, centers, dims,
                         radii, max_rounds, tolerance,
                         [&](const Conditions& c, const std::vector<Obstacle>& obs,
                             ClearanceReport* rep, const ClearanceOptions& opt) {
                           return TrajectorySystem::keep_clear(w, mu, p, form_of(diagonal), q, c,
                                                               obs, rep, opt);
                         });
}

py::tuple clear_from_frames(const DeltaWindows& w, const DoubleArray& means,
                            const DoubleArray& precisions, bool diagonal,
                            const DoubleArray& centers, const py::array& dims,
                            const DoubleArray& radii, const py::object& eq_index,
                            const py::object& eq_value, const py::object& g_index,
                            const py::object& g_mean, const py::object& g_precision,
                            Index max_rounds, double tolerance) {
  const char* fn = "mlpg";
  const auto mu = matrix_of(means, fn, "means");
  const auto p = precisions_of(precisions, diagonal, fn, "precisions");
  return keep_clear_call(fn, eq_index, eq_value, g_index, g_mean, g_precision, centers, dims,
                         radii, max_rounds, tolerance,
                         [&](const Conditions& c, const std::vector<Obstacle>& obs,
                             ClearanceReport* rep, const ClearanceOptions& opt) {
                           return TrajectorySystem::keep_clear(w, mu, p, form_of(diagonal), c, obs,
                                                               rep, opt);
                         });
}

using Solver = RowMatrixXd (*)(const DeltaWindows&, const MatrixCRef&, const MatrixCRef&,
                               PrecisionForm);
using StateSolver = RowMatrixXd (*)(const DeltaWindows&, const MatrixCRef&, const MatrixCRef&,
                                    PrecisionForm, const IndexVectorCRef&);

// `name`(windows, means, precisions, diagonal): a one-shot solver of eq. 24
// on per-frame input (the banded one or CHOLMOD's).
void def_solver(py::module_& m, const char* name, Solver solve, const char* doc) {
  m.def(
      name,
      [name, solve](const DeltaWindows& w, const DoubleArray& means, const DoubleArray& precisions,
                    bool diagonal) {
        const auto mu = matrix_of(means, name, "means");
        const auto p = precisions_of(precisions, diagonal, name, "precisions");
        RowMatrixXd x;
        {
          py::gil_scoped_release release;
          x = solve(w, mu, p, form_of(diagonal));
        }
        return trajectory(std::move(x));
      },
      py::arg("windows"), py::arg("means"), py::arg("precisions"), py::arg("diagonal"), doc);
}

// `name`(windows, state_means, state_precisions, state_index, diagonal): the
// same on state-indexed input.
void def_state_solver(py::module_& m, const char* name, StateSolver solve, const char* doc) {
  m.def(
      name,
      [name, solve](const DeltaWindows& w, const DoubleArray& means, const DoubleArray& precisions,
                    const IndexArray& index, bool diagonal) {
        const auto mu = matrix_of(means, name, "state_means");
        const auto p = precisions_of(precisions, diagonal, name, "state_precisions");
        const auto q = index_of(index, name);
        RowMatrixXd x;
        {
          py::gil_scoped_release release;
          x = solve(w, mu, p, form_of(diagonal), q);
        }
        return trajectory(std::move(x));
      },
      py::arg("windows"), py::arg("state_means"), py::arg("state_precisions"),
      py::arg("state_index"), py::arg("diagonal"), doc);
}

}  // namespace

void bind_generator(py::module_& m) {
  py::class_<TrajectorySystem>(
      m, "TrajectorySystem",
      "The system W^T P W x = W^T P mu of eq. 24, assembled and factored once "
      "(block-banded Cholesky).")
      .def_static("from_frames", &system_from_frames, py::arg("windows"), py::arg("means"),
                  py::arg("precisions"), py::arg("diagonal"), py::arg("eq_index") = py::none(),
                  py::arg("eq_value") = py::none(), py::arg("g_index") = py::none(),
                  py::arg("g_mean") = py::none(), py::arg("g_precision") = py::none(),
                  py::arg("lin_position") = py::none(), py::arg("lin_coef") = py::none(),
                  py::arg("lin_value") = py::none(), py::arg("lin_curvature") = py::none(),
                  py::arg("lin_center") = py::none(),
                  "Per-frame input: means (F, K m); precisions (F, K m, K m), or (F, K m) "
                  "with diagonal=True. Conditions: equalities eq_index (n, 3) [position, "
                  "window, coordinate] with eq_value (n,); Gaussians g_index (g, 2) "
                  "[position, window] with g_mean (g, m) and g_precision (g, m, m); linear "
                  "conditions coef . x_t = value: lin_position (n,), lin_coef (n, m), "
                  "lin_value (n,); optional lin_curvature (n, m, m) H and lin_center (n, m) c: "
                  "the term 1/2 (x_t - c)^T H (x_t - c).")
      .def_static("from_states", &system_from_states, py::arg("windows"), py::arg("state_means"),
                  py::arg("state_precisions"), py::arg("state_index"), py::arg("diagonal"),
                  py::arg("eq_index") = py::none(), py::arg("eq_value") = py::none(),
                  py::arg("g_index") = py::none(), py::arg("g_mean") = py::none(),
                  py::arg("g_precision") = py::none(), py::arg("lin_position") = py::none(),
                  py::arg("lin_coef") = py::none(), py::arg("lin_value") = py::none(),
                  py::arg("lin_curvature") = py::none(), py::arg("lin_center") = py::none(),
                  "State-indexed input: state means (N, K m), precisions (N, K m, K m) or "
                  "(N, K m), and the state of each feature frame (F,). Conditions as for "
                  "from_frames.")
      .def_static("keep_clear_states", &clear_from_states, py::arg("windows"),
                  py::arg("state_means"), py::arg("state_precisions"), py::arg("state_index"),
                  py::arg("diagonal"), py::arg("obstacle_center"), py::arg("obstacle_dim"),
                  py::arg("obstacle_radius"), py::arg("eq_index") = py::none(),
                  py::arg("eq_value") = py::none(), py::arg("g_index") = py::none(),
                  py::arg("g_mean") = py::none(), py::arg("g_precision") = py::none(),
                  py::arg("max_rounds") = ClearanceOptions().max_rounds,
                  py::arg("tolerance") = ClearanceOptions().tolerance,
                  "TrajectorySystem::keep_clear on state-indexed input: obstacles as "
                  "obstacle_center (n, m) of which the first obstacle_dim[j] entries count and "
                  "obstacle_radius (n,); conditions as for from_states. Returns (system, "
                  "rounds, held (h, 2) [obstacle, position]).")
      .def_static("keep_clear_frames", &clear_from_frames, py::arg("windows"), py::arg("means"),
                  py::arg("precisions"), py::arg("diagonal"), py::arg("obstacle_center"),
                  py::arg("obstacle_dim"), py::arg("obstacle_radius"),
                  py::arg("eq_index") = py::none(), py::arg("eq_value") = py::none(),
                  py::arg("g_index") = py::none(), py::arg("g_mean") = py::none(),
                  py::arg("g_precision") = py::none(),
                  py::arg("max_rounds") = ClearanceOptions().max_rounds,
                  py::arg("tolerance") = ClearanceOptions().tolerance,
                  "keep_clear_states on per-frame input.")
      .def_property_readonly("num_positions", &TrajectorySystem::num_positions, "T = F + 2L'.")
      .def_property_readonly("dim", &TrajectorySystem::dim, "m.")
      .def_property_readonly(
          "multipliers",
          [](const TrajectorySystem& s) {
            py::array_t<double> out(s.multipliers().size());
            std::copy(s.multipliers().data(), s.multipliers().data() + s.multipliers().size(),
                      out.mutable_data());
            return out;
          },
          "Lagrange multipliers of the conditions met by the KKT correction (the "
          "equalities on non-static windows, in their order; eliminated conditions have none).")
      .def_property_readonly(
          "mean",
          [](const TrajectorySystem& s) {
            py::array_t<double> out({s.num_positions(), s.dim()});
            std::copy(s.mean().data(), s.mean().data() + s.mean().size(), out.mutable_data());
            return out;
          },
          "x_hat, the solution of eq. 24, (T, m).")
      .def(
          "covariance_blocks",
          [](const TrajectorySystem& s) {
            RowMatrixXd blocks;
            {
              py::gil_scoped_release release;
              blocks = s.covariance_blocks();
            }
            const py::ssize_t T = s.num_positions(), d = s.dim();
            return adopt(std::move(blocks), {T, d, d});
          },
          "Diagonal m x m blocks of (W^T P W)^-1, (T, m, m).")
      .def(
          "sample",
          [](const TrajectorySystem& s, Index n, std::uint64_t seed) {
            RowMatrixXd draws;
            {
              py::gil_scoped_release release;
              draws = s.sample(n, seed);
            }
            const py::ssize_t T = s.num_positions(), d = s.dim();
            return adopt(std::move(draws), {static_cast<py::ssize_t>(n), T, d});
          },
          py::arg("n"), py::arg("seed"),
          "n draws from N(x_hat, (W^T P W)^-1), (n, T, m); deterministic per seed.");

  def_solver(m, "mlpg", &mlpg, "Eq. 24 with per-frame input, banded Cholesky; returns (T, m).");
  def_state_solver(m, "mlpg_states", &mlpg_states,
                   "Eq. 24 with state-indexed input, banded Cholesky; returns (T, m).");
#ifdef RPDHMM_HAS_CHOLMOD
  def_solver(m, "cholmod_mlpg", &cholmod_mlpg,
             "Eq. 24 with per-frame input by CHOLMOD; returns (T, m).");
  def_state_solver(m, "cholmod_mlpg_states", &cholmod_mlpg_states,
                   "Eq. 24 with state-indexed input by CHOLMOD; returns (T, m).");
#endif
}

}  // namespace python
}  // namespace rpdhmm
