// Baum-Welch for the left-to-right HMM (rpdhmm/hmm.hpp, eq. 8): the
// covariance floor, uniform segmentation, the M-step, fit_em and the
// leave-one-out models from sufficient statistics.
#include "rpdhmm/hmm.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

#include "hmm_kernels.hpp"
#include "parallel.hpp"
#include "rpdhmm/check.hpp"

namespace rpdhmm {

using namespace hmm_detail;  // NOLINT(build/namespaces): the kernels of this file
using detail::parallel_for;
using detail::resolve_threads;

namespace {

void check_em_options(const EmOptions& o) {
  RPDHMM_CHECK_ARG(o.n_iter >= 0, "fit_em", "n_iter", "an integer >= 0", o.n_iter);
  RPDHMM_CHECK_ARG(!std::isnan(o.tol) && o.tol < std::numeric_limits<double>::infinity(), "fit_em",
                   "tol", "a number (or -inf to run all iterations)", o.tol);
  RPDHMM_CHECK_ARG(std::isfinite(o.covar_floor) && o.covar_floor >= 0.0, "fit_em", "covar_floor",
                   "a finite number >= 0", o.covar_floor);
}

void check_floor_args(const HmmParams& p, const VectorXd& variances, double floor) {
  RPDHMM_CHECK_ARG(variances.size() == p.dim(), "apply_covariance_floor", "variances",
                   p.dim() << " feature variances", variances.size());
  RPDHMM_CHECK_ARG(variances.allFinite() && (variances.array() > 0.0).all(),
                   "apply_covariance_floor", "variances", "finite positive variances",
                   "a value <= 0 or not finite");
  RPDHMM_CHECK_ARG(std::isfinite(floor) && floor >= 0.0, "apply_covariance_floor", "floor",
                   "a finite number >= 0", floor);
}

}  // namespace

VectorXd feature_variances(const MatrixCRef& X) {
  RPDHMM_CHECK_ARG(X.rows() >= 1 && X.cols() >= 1, "feature_variances", "X",
                   "a (T, D) array with T >= 1 and D >= 1",
                   "shape " << detail::shape_str(X.rows(), X.cols()));
  RPDHMM_CHECK_FINITE(X, "feature_variances", "X");
  const Eigen::RowVectorXd mean = X.colwise().mean();
  VectorXd v = (X.rowwise() - mean).array().square().colwise().mean().transpose();
  const double vmax = v.maxCoeff();
  RPDHMM_CHECK_ARG(vmax > 0.0, "feature_variances", "X", "at least one feature that varies",
                   "every feature constant over all " << X.rows() << " frames");
  RPDHMM_CHECK_ARG(std::isfinite(vmax), "feature_variances", "X",
                   "features whose variance stays within the range of a double (about 1e308)",
                   "a variance that overflows to inf");
  v = v.cwiseMax(1e-10 * vmax);
  return v;
}

namespace {

// The covariance floor on parameters of a known good shape (see apply_covariance_floor).
void floor_covariances(HmmParams& p, const VectorXd& variances, double floor) {
  check_floor_args(p, variances, floor);
  if (floor == 0.0) return;
  const Index N = p.n_states(), D = p.dim();
  if (p.covariance_type == CovarianceType::kDiagonal) {
    for (Index i = 0; i < N; ++i)
      p.covars.row(i) = p.covars.row(i).cwiseMax(floor * variances.transpose());
    return;
  }
  const VectorXd sd = variances.cwiseSqrt();
  const VectorXd inv_sd = sd.cwiseInverse();
  Eigen::LLT<Eigen::MatrixXd> llt(D);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(D);
  for (Index i = 0; i < N; ++i) {
    auto block = p.covars.middleRows(i * D, D);
    Eigen::MatrixXd c = inv_sd.asDiagonal() * Eigen::MatrixXd(block) * inv_sd.asDiagonal();
    c = 0.5 * (c + c.transpose());
    llt.compute(c - floor * Eigen::MatrixXd::Identity(D, D));
    if (llt.info() == Eigen::Success && (llt.matrixLLT().diagonal().array() > 0.0).all()) continue;
    eig.compute(c);
    const VectorXd lam = eig.eigenvalues().cwiseMax(floor);
    c = eig.eigenvectors() * lam.asDiagonal() * eig.eigenvectors().transpose();
    c = sd.asDiagonal() * c * sd.asDiagonal();
    block = 0.5 * (c + c.transpose());
  }
}

}  // namespace

void apply_covariance_floor(HmmParams& p, const VectorXd& variances, double floor) {
  check_gaussian_params(p, "apply_covariance_floor");
  HmmParams floored = p;
  floor_covariances(floored, variances, floor);
  // Covariances scaled by variances far from their size can overflow.
  RPDHMM_CHECK_ARG(floored.covars.allFinite(), "apply_covariance_floor", "variances",
                   "variances on the scale of the covariances (their ratios and products stay "
                   "within the range of a double)",
                   "a floored covariance that overflows to inf or NaN");
  p.covars = std::move(floored.covars);
}

namespace {

// Means and covariances estimated from data (uniform segmentation, an
// M-step) must be finite: sums of squares of finite data can overflow.
void check_statistics(const HmmParams& p, const char* function) {
  RPDHMM_CHECK_ARG(p.means.allFinite() && p.covars.allFinite(), function, "X",
                   "frames whose sums and sums of squares stay within the range of a double "
                   "(about 1e308)",
                   "state means or covariances that overflow to inf or NaN");
}

}  // namespace

namespace {

// The M-step of fit_em on statistics gathered about p's current means; the
// estimates must be finite before they are floored.
void m_step(HmmParams& p, const Stats& total, const VectorXd& variances, double floor,
            const char* function) {
  const Index N = p.n_states(), D = p.dim();
  const bool full = p.covariance_type == CovarianceType::kFull;
  for (Index i = 0; i < N; ++i) {
    const double occ = total.occupancy[i];
    if (!(occ >= kMinOccupancy)) continue;
    const Eigen::RowVectorXd dm = total.first.row(i) / occ;
    p.means.row(i) += dm;
    if (full) {
      Eigen::MatrixXd c = total.second.middleRows(i * D, D) / occ - dm.transpose() * dm;
      p.covars.middleRows(i * D, D) = 0.5 * (c + c.transpose());
    } else {
      p.covars.row(i) = total.second.row(i) / occ - dm.array().square().matrix();
    }
  }
  for (Index i = 0; i + 1 < N; ++i) {
    const double s = total.trans.row(i).sum();
    if (s > 0.0) p.transitions.row(i) = total.trans.row(i) / s;
  }
  check_statistics(p, function);
  floor_covariances(p, variances, floor);
}

}  // namespace

HmmParams uniform_segmentation(const MatrixCRef& X, const IndexVectorCRef& lengths, Index n_states,
                               CovarianceType covariance_type, bool allow_skip,
                               bool end_in_last_state, double covar_floor) {
  const char* fn = "uniform_segmentation";
  RPDHMM_CHECK_ARG(n_states >= 1, fn, "n_states", "an integer >= 1", n_states);
  RPDHMM_CHECK_ARG(
      covariance_type == CovarianceType::kFull || covariance_type == CovarianceType::kDiagonal, fn,
      "covariance_type", "CovarianceType::kFull or kDiagonal",
      "the value " << static_cast<int>(covariance_type));
  RPDHMM_CHECK_ARG(std::isfinite(covar_floor) && covar_floor >= 0.0, fn, "covar_floor",
                   "a finite number >= 0", covar_floor);
  RPDHMM_CHECK_ARG(X.cols() >= 1, fn, "X", "a (T, D) array with D >= 1",
                   "shape " << detail::shape_str(X.rows(), X.cols()));
  std::ostringstream why;
  why << "uniform segmentation gives each of the " << n_states << " states a frame";
  const Sequences seq = check_sequences(X, lengths, X.cols(), n_states, fn, why.str().c_str());
  const Index N = n_states, D = X.cols(), L = seq.count();
  const bool full = covariance_type == CovarianceType::kFull;
  // t N < T N for the state of a frame, and the N D^2 covariances, counted first.
  detail::checked_product(fn, "n_states", {seq.max_length, N});
  detail::checked_product(fn, "n_states", {N, D, full ? D : 1});
  auto state_of = [&](Index t, Index T) { return t * N / T; };
  VectorXd count = VectorXd::Zero(N);
  RowMatrixXd sum = RowMatrixXd::Zero(N, D);
  for (Index l = 0; l < L; ++l)
    for (Index t = 0, T = seq.length(l); t < T; ++t) {
      const Index i = state_of(t, T);
      count[i] += 1.0;
      sum.row(i) += X.row(seq.offsets[l] + t);
    }
  HmmParams p;
  p.covariance_type = covariance_type;
  p.allow_skip = allow_skip;
  p.end_in_last_state = end_in_last_state;
  p.means = sum.array().colwise() / count.array();
  p.covars.setZero(full ? N * D : N, D);
  std::vector<double> dev(static_cast<size_t>(D));
  for (Index l = 0; l < L; ++l)
    for (Index t = 0, T = seq.length(l); t < T; ++t) {
      const Index i = state_of(t, T);
      for (Index a = 0; a < D; ++a) dev[a] = X(seq.offsets[l] + t, a) - p.means(i, a);
      if (full) {
        for (Index a = 0; a < D; ++a)
          for (Index b = 0; b < D; ++b) p.covars(i * D + a, b) += dev[a] * dev[b];
      } else {
        for (Index a = 0; a < D; ++a) p.covars(i, a) += dev[a] * dev[a];
      }
    }
  for (Index i = 0; i < N; ++i) {
    if (full)
      p.covars.middleRows(i * D, D) /= count[i];
    else
      p.covars.row(i) /= count[i];
  }
  p.transitions.setZero(N, 3);
  for (Index i = 0; i < N; ++i) {
    if (i == N - 1) {
      p.transitions(i, 0) = 1.0;
      continue;
    }
    const double d = count[i] / static_cast<double>(L);
    const double stay = d / (d + 1.0), rest = 1.0 - stay;
    p.transitions(i, 0) = stay;
    if (allow_skip && i + 2 < N) {
      p.transitions(i, 1) = 0.9 * rest;
      p.transitions(i, 2) = 0.1 * rest;
    } else {
      p.transitions(i, 1) = rest;
    }
  }
  check_statistics(p, fn);
  if (covar_floor > 0.0) {
    floor_covariances(p, feature_variances(X), covar_floor);
    check_statistics(p, fn);
  }
  return p;
}

EmResult fit_em(const HmmParams& initial, const MatrixCRef& X, const IndexVectorCRef& lengths,
                const EmOptions& options) {
  check_em_options(options);
  check_param_values(initial, "fit_em");
  const Sequences seq = check_model_sequences(initial, X, lengths, "fit_em");
  const VectorXd variances =
      options.covar_floor > 0.0 ? feature_variances(X) : VectorXd::Ones(initial.dim());
  const Index N = initial.n_states(), D = initial.dim();
  const bool full = initial.covariance_type == CovarianceType::kFull;
  const double n_frames = static_cast<double>(X.rows());

  EmResult r;
  r.params = initial;
  HmmParams& p = r.params;
  std::vector<Stats> blocks;
  Stats total;
  VectorXd ll;
  std::vector<Recursion> recursions;
  const VectorXd xmax = feature_magnitudes(X);
  Prepared m = prepare(p, "fit_em");
  std::vector<Worker> workers = make_workers(m, workers_for(options.n_threads, seq.count()));
  for (int it = 0;; ++it) {
    if (it > 0) m = prepare(p, "fit_em");
    check_emission_range(m, xmax, "fit_em");
    const bool last = it == options.n_iter;
    // The pass after the last M-step would only score p (EmOptions::final_estep).
    if (last && it > 0 && !options.final_estep) break;
    run_estep(m, X, seq, workers, ForwardAlgorithm::kScaled, last, &blocks, ll, &recursions);
    r.log_space_esteps += std::count(recursions.begin(), recursions.end(), Recursion::kLog);
    check_log_likelihoods(ll, "fit_em");
    double sum = 0.0;
    for (Index l = 0; l < ll.size(); ++l) {
      RPDHMM_CHECK_ARG(
          ll[l] > kNegInf, "fit_em", "X", "sequences with an admissible state path",
          "sequence " << l << " with probability 0 under the model of iteration " << it);
      sum += ll[l];
    }
    RPDHMM_CHECK_ARG(std::isfinite(sum), "fit_em", "X",
                     "sequences whose total log-likelihood stays within the range of a double",
                     sum << " at iteration " << it);
    r.log_likelihoods.push_back(sum);
    if (it > 0) {
      const double gain = (sum - r.log_likelihoods[static_cast<size_t>(it) - 1]) / n_frames;
      if (gain < options.tol) {
        r.converged = true;
        break;
      }
    }
    if (last) break;

    // M-step on the statistics reduced in block order.
    total.reset(N, D, full);
    for (const Stats& b : blocks) total.add(b);
    m_step(p, total, variances, options.covar_floor, "fit_em");
    r.n_iter = it + 1;
  }
  return r;
}

std::vector<EmResult> leave_one_out(const HmmParams& model, const MatrixCRef& X,
                                    const IndexVectorCRef& lengths, const EmOptions& options) {
  const char* fn = "leave_one_out";
  check_em_options(options);
  check_param_values(model, fn);
  const Sequences seq = check_model_sequences(model, X, lengths, fn);
  const Index L = seq.count(), N = model.n_states(), D = model.dim();
  RPDHMM_CHECK_ARG(L >= 2, fn, "lengths", "at least 2 sequences (one is left out)",
                   L << " sequence");
  const bool full = model.covariance_type == CovarianceType::kFull;
  // One E-step under `model`, keeping the statistics of every sequence.
  const Prepared m = prepare(model, fn);
  check_emission_range(m, feature_magnitudes(X), fn);
  std::vector<Worker> workers = make_workers(m, resolve_threads(options.n_threads, L));
  std::vector<Stats> stats(static_cast<size_t>(L));
  VectorXd ll(L);
  std::vector<Recursion> recursions(static_cast<size_t>(L));
  const Index stride = X.outerStride();
  parallel_for(L, static_cast<int>(workers.size()), [&](Index l, int w) {
    stats[l].reset(N, D, full);
    ll[l] = workers[w].estep(X.data() + seq.offsets[l] * stride, stride, seq.length(l),
                             ForwardAlgorithm::kScaled, &stats[l], nullptr);
    recursions[static_cast<size_t>(l)] = workers[w].recursion();
  });
  const Index in_log = std::count(recursions.begin(), recursions.end(), Recursion::kLog);
  check_log_likelihoods(ll, fn);
  for (Index l = 0; l < L; ++l)
    RPDHMM_CHECK_ARG(ll[l] > kNegInf, fn, "X", "sequences with an admissible state path",
                     "sequence " << l << " with probability 0 under the model");
  Stats total;
  total.reset(N, D, full);
  for (const Stats& s : stats) total.add(s);
  // Per-sequence feature sums about the overall mean give every fold's
  // feature variances (the floor's scale) without another pass over X.
  const Eigen::RowVectorXd centre = X.colwise().mean();
  RowMatrixXd s1(L, D), s2(L, D);
  for (Index l = 0; l < L; ++l) {
    const auto rows = X.middleRows(seq.offsets[l], seq.length(l)).rowwise() - centre;
    s1.row(l) = rows.colwise().sum();
    s2.row(l) = rows.array().square().colwise().sum().matrix();
  }
  const Eigen::RowVectorXd S1 = s1.colwise().sum(), S2 = s2.colwise().sum();

  std::vector<EmResult> out(static_cast<size_t>(L));
  for (Index l = 0; l < L; ++l) {
    EmResult& r = out[static_cast<size_t>(l)];
    r.params = model;
    Stats fold = total;
    fold.occupancy -= stats[l].occupancy;
    fold.first -= stats[l].first;
    fold.second -= stats[l].second;
    fold.trans -= stats[l].trans;
    fold.occupancy = fold.occupancy.cwiseMax(0.0);  // rounding of the differences
    fold.trans = fold.trans.cwiseMax(0.0);
    VectorXd variances = VectorXd::Ones(D);
    if (options.covar_floor > 0.0) {
      const double n = static_cast<double>(X.rows() - seq.length(l));
      const Eigen::RowVectorXd mean = (S1 - s1.row(l)) / n;
      VectorXd v = ((S2 - s2.row(l)) / n - mean.array().square().matrix()).transpose();
      const double vmax = v.maxCoeff();
      RPDHMM_CHECK_ARG(vmax > 0.0, fn, "X",
                       "at least one feature that varies without each sequence",
                       "every feature constant over all sequences but " << l);
      variances = v.cwiseMax(1e-10 * vmax);
    }
    m_step(r.params, fold, variances, options.covar_floor, fn);
    check_statistics(r.params, fn);
    r.n_iter = 1;
    // The shared E-step's sequences of this fold.
    r.log_space_esteps = in_log - (recursions[static_cast<size_t>(l)] == Recursion::kLog ? 1 : 0);
    if (options.n_iter > 0) {
      RowMatrixXd others(X.rows() - seq.length(l), D);
      IndexVector others_len(L - 1);
      for (Index j = 0, row = 0, k = 0; j < L; ++j) {
        if (j == l) continue;
        others.middleRows(row, seq.length(j)) = X.middleRows(seq.offsets[j], seq.length(j));
        row += seq.length(j);
        others_len[k++] = seq.length(j);
      }
      EmResult refined = fit_em(r.params, others, others_len, options);
      refined.n_iter += 1;
      refined.log_space_esteps += r.log_space_esteps;
      r = std::move(refined);
    }
  }
  return out;
}

}  // namespace rpdhmm
