// Generation with clearance from obstacles: TrajectorySystem::keep_clear
// (rpdhmm/generator.hpp, docs/constraints.md).
//
// The problem: maximise the likelihood of eq. 24 under the conditions, with
// |x_t[:d] - c| >= r at every free position t for each obstacle (c, r). It is
// solved by an active set of held positions (obstacle j, position t); a held
// position is kept on the tangent half-space of its ball at the current
// iterate, n . x_t = r + n . c with n the unit vector from c to x_t, which
// the banded system eliminates (Conditions::Linear). Every step is one
// banded solve.
#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <stdexcept>
#include <utility>
#include <vector>

#include <Eigen/QR>

#include "rpdhmm/check.hpp"
#include "rpdhmm/generator.hpp"

namespace rpdhmm {
namespace {

using Key = std::pair<Index, Index>;  // (obstacle, position)

// The positions with a coordinate fixed by an equality on a window with one
// non-zero coefficient (the start, hard via-points, an executed prefix).
std::vector<char> fixed_positions(const DeltaWindows& w, const Conditions& c, Index T) {
  std::vector<char> fixed(static_cast<size_t>(T), 0);
  for (const Conditions::Equality& e : c.equalities) {
    if (e.window < 0 || e.window >= w.count()) continue;  // the system's checks report it
    const Index L = w.half_width(e.window);
    Index nonzero = 0, tau0 = 0;
    for (Index tau = -L; tau <= L; ++tau)
      if (w.coefficient(e.window, tau) != 0.0) ++nonzero, tau0 = tau;
    const Index t = e.position + tau0;
    if (nonzero == 1 && t >= 0 && t < T) fixed[static_cast<size_t>(t)] = 1;
  }
  return fixed;
}

// The tangent half-spaces of the held keys at x: unit normals (rows of
// `coef`, zero beyond each obstacle's coordinates), values r + n . c and the
// distances rho.
struct Tangents {
  RowMatrixXd coef;
  Eigen::VectorXd value, rho;
};

Tangents tangents(const RowMatrixXd& x, const std::vector<Key>& keys,
                  const std::vector<Obstacle>& obstacles, double scale) {
  const Index n = static_cast<Index>(keys.size()), T = x.rows(), m = x.cols();
  Tangents out{RowMatrixXd::Zero(n, m), Eigen::VectorXd(n), Eigen::VectorXd(n)};
  for (Index a = 0; a < n; ++a) {
    const auto [j, t] = keys[static_cast<size_t>(a)];
    const Obstacle& ob = obstacles[static_cast<size_t>(j)];
    const Index d = ob.center.size();
    Eigen::VectorXd v = x.row(t).head(d).transpose() - ob.center;
    const double dist = v.norm();
    if (dist < 1e-12 * scale) {  // on the centre: leave across the path
      const Eigen::VectorXd step = (x.row(std::min(t + 1, T - 1)).head(d) -
                                    x.row(std::max<Index>(t - 1, 0)).head(d))
                                       .transpose();
      if (d > 1) {
        v = step;
        v[0] = -step[1];
        v[1] = step[0];
      } else {
        v = Eigen::VectorXd::Ones(1);
      }
      if (v.cwiseAbs().maxCoeff() == 0.0) v = Eigen::VectorXd::Unit(d, 0);
    }
    out.coef.row(a).head(d) = (v / v.norm()).transpose();
    out.value[a] = ob.radius + out.coef.row(a).head(d).dot(ob.center);
    out.rho[a] = dist;
  }
  return out;
}

// lambda with (A x - b)_t = sum lambda n over the keys held at position t
// (`residual` from TrajectorySystem::residual; least squares where several
// balls hold one position).
Eigen::VectorXd held_multipliers(const RowMatrixXd& residual, const std::vector<Key>& keys,
                                 const Tangents& tg) {
  const Index n = static_cast<Index>(keys.size()), m = residual.cols();
  Eigen::VectorXd lam(n);
  std::vector<Index> order(static_cast<size_t>(n));
  for (Index a = 0; a < n; ++a) order[static_cast<size_t>(a)] = a;
  std::stable_sort(order.begin(), order.end(), [&](Index a, Index b) {
    return keys[static_cast<size_t>(a)].second < keys[static_cast<size_t>(b)].second;
  });
  for (size_t s0 = 0; s0 < order.size();) {
    const Index t = keys[static_cast<size_t>(order[s0])].second;
    size_t s1 = s0;
    while (s1 < order.size() && keys[static_cast<size_t>(order[s1])].second == t) ++s1;
    const Eigen::VectorXd g = residual.row(t).transpose();
    if (s1 - s0 == 1) {
      lam[order[s0]] = tg.coef.row(order[s0]).dot(g);
    } else {
      Eigen::MatrixXd N(m, static_cast<Index>(s1 - s0));
      for (size_t s = s0; s < s1; ++s)
        N.col(static_cast<Index>(s - s0)) = tg.coef.row(order[s]).transpose();
      const Eigen::VectorXd l = N.completeOrthogonalDecomposition().solve(g);
      for (size_t s = s0; s < s1; ++s) lam[order[s]] = l[static_cast<Index>(s - s0)];
    }
    s0 = s1;
  }
  return lam;
}

}  // namespace

RowMatrixXd TrajectorySystem::residual(const DeltaWindows& w, const detail::GaussianView& g,
                                       const Conditions& c,
                                       const std::vector<Index>& positions) const {
  const Index T = num_positions(), m = dim(), K = w.count(), Lp = w.max_half_width();
  const Index km = K * m, span = 2 * Lp + 1;
  const RowMatrixXd& x = mean_;
  // coef[k span + a]: window k's coefficient at offset a - L' (zero outside it)
  std::vector<double> coef(static_cast<size_t>(K * span), 0.0);
  for (Index k = 0; k < K; ++k)
    for (Index tau = -w.half_width(k); tau <= w.half_width(k); ++tau)
      coef[static_cast<size_t>(k * span + tau + Lp)] = w.coefficient(k, tau);
  // the feature frames i whose support i .. i + 2L' holds a requested position
  std::vector<char> touched(static_cast<size_t>(g.frames), 0);
  for (Index t : positions)
    for (Index i = std::max<Index>(0, t - 2 * Lp); i <= std::min(t, g.frames - 1); ++i)
      touched[static_cast<size_t>(i)] = 1;
  RowMatrixXd out = RowMatrixXd::Zero(T, m);
  std::vector<double> e(static_cast<size_t>(km)), r(static_cast<size_t>(km));
  for (Index i = 0; i < g.frames; ++i) {
    if (!touched[static_cast<size_t>(i)]) continue;
    const Index s = g.source(i);
    const double* mu = g.mean(s);
    const double* xi = x.data() + i * m;  // position i, the first of the frame's support
    for (Index k = 0; k < K; ++k)
      for (Index j = 0; j < m; ++j) {
        double v = 0.0;
        for (Index a = 0; a < span; ++a) v += coef[static_cast<size_t>(k * span + a)] * xi[a * m + j];
        e[static_cast<size_t>(k * m + j)] = v - mu[k * m + j];
      }
    if (g.form == PrecisionForm::kFull) {
      for (Index a = 0; a < km; ++a) {
        const double* row = g.precision_row(s, a);
        double v = 0.0;
        for (Index b = 0; b < km; ++b) v += row[b] * e[static_cast<size_t>(b)];
        r[static_cast<size_t>(a)] = v;
      }
    } else {
      const double* diag = g.precision_row(s, 0);
      for (Index a = 0; a < km; ++a) r[static_cast<size_t>(a)] = diag[a] * e[static_cast<size_t>(a)];
    }
    double* oi = out.data() + i * m;
    for (Index k = 0; k < K; ++k)
      for (Index a = 0; a < span; ++a) {
        const double cf = coef[static_cast<size_t>(k * span + a)];
        if (cf == 0.0) continue;
        for (Index j = 0; j < m; ++j) oi[a * m + j] += cf * r[static_cast<size_t>(k * m + j)];
      }
  }
  for (const Conditions::Gaussian& s : c.gaussians) {
    const Index L = w.half_width(s.window);
    Eigen::VectorXd h = Eigen::VectorXd::Zero(m);
    for (Index tau = -L; tau <= L; ++tau)
      h += w.coefficient(s.window, tau) * x.row(s.position + tau).transpose();
    const Eigen::VectorXd d = s.precision * (h - s.mean);
    for (Index tau = -L; tau <= L; ++tau)
      out.row(s.position + tau) += w.coefficient(s.window, tau) * d.transpose();
  }
  for (size_t a = 0; a < kkt_rows_.size(); ++a)
    for (const auto& [flat, cf] : kkt_rows_[a])
      out.data()[flat] -= cf * multipliers_[static_cast<Index>(a)];
  return out;
}

TrajectorySystem TrajectorySystem::keep_clear_impl(const char* function, const DeltaWindows& w,
                                                   const detail::GaussianView& g,
                                                   const Conditions& conditions,
                                                   const std::vector<Obstacle>& obstacles,
                                                   ClearanceReport* report,
                                                   const ClearanceOptions& options) {
  const char* arg = "obstacles";
  const Index m = g.dim, T = g.frames + 2 * w.max_half_width();
  RPDHMM_CHECK_ARG(options.max_rounds >= 1, function, "max_rounds", "an integer >= 1",
                   options.max_rounds);
  RPDHMM_CHECK_ARG(std::isfinite(options.tolerance) && options.tolerance >= 0.0, function,
                   "tolerance", "a finite number >= 0", options.tolerance);
  for (size_t j = 0; j < obstacles.size(); ++j) {
    const Obstacle& ob = obstacles[j];
    RPDHMM_CHECK_ARG(ob.center.size() >= 1 && ob.center.size() <= m, function, arg,
                     "obstacle centres of 1 to " << m << " coordinates",
                     ob.center.size() << " in obstacle " << j);
    RPDHMM_CHECK_ARG(ob.center.allFinite(), function, arg, "finite obstacle centres",
                     "a NaN or infinite value in obstacle " << j);
    RPDHMM_CHECK_ARG(std::isfinite(ob.radius) && ob.radius > 0.0, function, arg,
                     "a finite radius > 0", ob.radius << " in obstacle " << j);
  }
  ClearanceReport local;
  ClearanceReport& rep = report != nullptr ? *report : local;
  rep = ClearanceReport();

  Conditions work = conditions;
  const size_t base_linear = work.linear.size();
  auto build = [&]() {
    return TrajectorySystem(function, w, g, work.empty() ? nullptr : &work);
  };
  const std::vector<char> fixed = fixed_positions(w, conditions, T);
  TrajectorySystem sys = build();
  if (obstacles.empty()) return sys;
  RowMatrixXd x = sys.mean();
  const double scale = std::max(1.0, x.cwiseAbs().maxCoeff());
  std::set<Key> active;
  std::vector<std::pair<Key, double>> warm;  // multipliers carried into the next held set

  // The (obstacle, position) pairs inside a ball and not held; throws when a
  // fixed position is inside.
  auto violations = [&](const RowMatrixXd& y) {
    std::vector<Key> out;
    for (size_t j = 0; j < obstacles.size(); ++j) {
      const Obstacle& ob = obstacles[j];
      const Index d = ob.center.size();
      for (Index t = 0; t < T; ++t) {
        const double dist = (y.row(t).head(d).transpose() - ob.center).norm();
        if (!(dist < ob.radius * (1 - 1e-12))) continue;
        RPDHMM_CHECK_ARG(!fixed[static_cast<size_t>(t)], function, arg,
                         "obstacles clear of the fixed frames (the start and the via-points)",
                         "frame " << t << " at " << dist << " from obstacle " << j
                                  << " of radius " << ob.radius);
        const Key k{static_cast<Index>(j), t};
        if (!active.count(k)) out.push_back(k);
      }
    }
    return out;
  };
  auto set_linear = [&](const std::vector<Key>& keys, const Tangents& tg,
                        const Eigen::VectorXd* lam) {
    work.linear.resize(base_linear);
    for (size_t a = 0; a < keys.size(); ++a) {
      const Index ai = static_cast<Index>(a), t = keys[a].second;
      Conditions::Linear l;
      l.position = t;
      l.coefficients = tg.coef.row(ai).transpose();
      l.value = tg.value[ai];
      if (lam != nullptr) {
        // -lambda/rho (I - n n^T) on the obstacle's coordinates
        const Index d = obstacles[static_cast<size_t>(keys[a].first)].center.size();
        const double wgt = tg.rho[ai] > 0.0 ? -(*lam)[ai] / tg.rho[ai] : 0.0;
        l.curvature = RowMatrixXd::Zero(m, m);
        l.curvature.topLeftCorner(d, d).setIdentity();
        l.curvature -= l.coefficients * l.coefficients.transpose();
        l.curvature *= wgt;
        l.center = x.row(t).transpose();
      }
      work.linear.push_back(std::move(l));
    }
  };

  // At most m held balls per position, with independent normals (the deepest
  // first): a frame inside balls that overlap keeps one condition per
  // direction; the others come back as violations once it has moved.
  auto prune = [&]() {
    std::vector<Key> all(active.begin(), active.end());
    const Tangents tg = tangents(x, all, obstacles, scale);
    std::vector<size_t> order(all.size());
    for (size_t a = 0; a < order.size(); ++a) order[a] = a;
    auto depth = [&](size_t a) {
      return obstacles[static_cast<size_t>(all[a].first)].radius - tg.rho[static_cast<Index>(a)];
    };
    std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
      if (all[a].second != all[b].second) return all[a].second < all[b].second;
      return depth(a) > depth(b);
    });
    for (size_t s0 = 0; s0 < order.size();) {
      size_t s1 = s0;
      while (s1 < order.size() && all[order[s1]].second == all[order[s0]].second) ++s1;
      std::vector<Eigen::VectorXd> basis;  // orthonormal, of the normals kept
      for (size_t s = s0; s < s1; ++s) {
        Eigen::VectorXd v = tg.coef.row(static_cast<Index>(order[s])).transpose();
        for (const Eigen::VectorXd& u : basis) v -= u.dot(v) * u;
        if (static_cast<Index>(basis.size()) < m && v.norm() > 1e-6) {
          basis.push_back(v.normalized());
        } else {
          active.erase(all[order[s]]);
        }
      }
      s0 = s1;
    }
  };

  bool converged = false, last_newton = false;
  std::vector<Key> keys;
  for (int change = 0; change < options.max_rounds; ++change) {
    for (const Key& k : violations(x)) active.insert(k);
    if (active.empty()) {
      converged = true;
      break;
    }
    // hold the set: SQP steps until the trajectory stops moving (the
    // multipliers of positions held before carry over)
    Eigen::VectorXd lam;
    bool have_lam = !warm.empty();
    std::vector<Index> positions;
    // the held keys after a prune, their positions and multipliers (by key)
    auto take_keys = [&](const std::vector<std::pair<Key, double>>& from) {
      keys.assign(active.begin(), active.end());
      positions.clear();
      for (const Key& k : keys) positions.push_back(k.second);
      lam = Eigen::VectorXd::Zero(static_cast<Index>(keys.size()));
      for (size_t a = 0; a < keys.size(); ++a)
        for (const auto& [k, v] : from)
          if (k == keys[a]) lam[static_cast<Index>(a)] = v;
    };
    prune();
    take_keys(warm);
    bool newton = true;
    double last = std::numeric_limits<double>::infinity();
    int growing = 0;
    for (int step = 0; step < options.max_rounds; ++step) {
      ++rep.rounds;
      const size_t held_before = active.size();
      prune();  // the steps move the frames: normals at one may have become dependent
      if (active.size() != held_before) {
        std::vector<std::pair<Key, double>> now;
        for (size_t a = 0; a < keys.size(); ++a) now.push_back({keys[a], lam[static_cast<Index>(a)]});
        take_keys(now);
      }
      const Tangents tg = tangents(x, keys, obstacles, scale);
      bool took_newton = false;
      if (newton && have_lam) {
        set_linear(keys, tg, &lam);
        try {
          sys = build();
          took_newton = true;
        } catch (const std::invalid_argument&) {  // indefinite: a tangent step instead
        }
      }
      if (!took_newton) {
        set_linear(keys, tg, nullptr);
        try {
          sys = build();
        } catch (const std::invalid_argument& err) {
          RPDHMM_CHECK_ARG(false, function, arg,
                           "obstacles whose tangent conditions the frames can meet together",
                           "conditions the banded system refuses (" << err.what() << ")");
        }
      }
      last_newton = took_newton;
      const double moved = (sys.mean() - x).cwiseAbs().maxCoeff();
      growing = took_newton && moved > last ? growing + 1 : 0;
      if (growing >= 3) newton = false;  // Newton steps that keep growing: tangent ones
      last = moved;
      x = sys.mean();
      // the multipliers of the conditions just met (their normals)
      lam = held_multipliers(sys.residual(w, g, conditions, positions), keys, tg);
      have_lam = true;
      if (moved <= options.tolerance * scale) break;
    }
    // then change the set: positions that entered a ball, or the most
    // negative multiplier
    warm.clear();
    const Index n = static_cast<Index>(keys.size());
    if (!violations(x).empty()) {
      for (Index a = 0; a < n; ++a) warm.push_back({keys[static_cast<size_t>(a)], lam[a]});
      continue;
    }
    Index worst = 0;
    lam.minCoeff(&worst);
    if (lam[worst] >= -1e-9 * std::max(1.0, lam.cwiseAbs().maxCoeff())) {
      converged = true;
      break;
    }
    active.erase(keys[static_cast<size_t>(worst)]);
    for (Index a = 0; a < n; ++a)
      if (a != worst) warm.push_back({keys[static_cast<size_t>(a)], lam[a]});
    if (active.empty()) {  // the last one released: the trajectory without any
      work.linear.resize(base_linear);
      sys = build();
      x = sys.mean();
      last_newton = false;
      keys.clear();
      ++rep.rounds;
    }
  }
  RPDHMM_CHECK_ARG(converged, function, arg,
                   "obstacles the trajectory can keep clear of within "
                       << options.max_rounds << " changes of the held frames",
                   "no convergence (the obstacles may leave no room between the fixed frames, "
                   "or overlapping balls hold a frame between normals that never point off "
                   "its path)");
  if (last_newton) {
    // the covariance and samples of the distribution conditioned on the held
    // half-spaces, without the curvature of the last Newton step (the mean
    // stays where the steps converged: at a fixed point the curvature term
    // vanishes)
    set_linear(keys, tangents(x, keys, obstacles, scale), nullptr);
    sys = build();
    x = sys.mean();
    ++rep.rounds;
  }
  for (size_t j = 0; j < obstacles.size(); ++j) {
    const Obstacle& ob = obstacles[j];
    const Index d = ob.center.size();
    for (Index t = 0; t < T; ++t) {
      if (fixed[static_cast<size_t>(t)]) continue;
      const double dist = (x.row(t).head(d).transpose() - ob.center).norm();
      RPDHMM_CHECK_ARG(dist >= ob.radius - 1e-6 * std::max(1.0, ob.radius), function, arg,
                       "obstacles the trajectory can keep clear of",
                       "frame " << t << " within the radius of obstacle " << j << " after "
                                << rep.rounds << " rounds");
    }
  }
  rep.held.assign(active.begin(), active.end());
  return sys;
}

TrajectorySystem TrajectorySystem::keep_clear(const DeltaWindows& windows,
                                              const MatrixCRef& state_means,
                                              const MatrixCRef& state_precisions,
                                              PrecisionForm form,
                                              const IndexVectorCRef& state_index,
                                              const Conditions& conditions,
                                              const std::vector<Obstacle>& obstacles,
                                              ClearanceReport* report,
                                              const ClearanceOptions& options) {
  const char* fn = "mlpg_states";
  return keep_clear_impl(fn, windows,
                         detail::check_gaussians(fn, windows, state_means, state_precisions, form,
                                                 &state_index),
                         conditions, obstacles, report, options);
}

TrajectorySystem TrajectorySystem::keep_clear(const DeltaWindows& windows,
                                              const MatrixCRef& means,
                                              const MatrixCRef& precisions, PrecisionForm form,
                                              const Conditions& conditions,
                                              const std::vector<Obstacle>& obstacles,
                                              ClearanceReport* report,
                                              const ClearanceOptions& options) {
  const char* fn = "mlpg";
  return keep_clear_impl(fn, windows,
                         detail::check_gaussians(fn, windows, means, precisions, form, nullptr),
                         conditions, obstacles, report, options);
}

}  // namespace rpdhmm
