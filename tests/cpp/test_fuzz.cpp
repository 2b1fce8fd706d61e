// A seeded random driver (fuzz target) for the exported generator, HMM and
// frame entry points. Each input is drawn at random: shapes that fit and
// shapes that do not (a row or column too many or too few, an empty array,
// an index out of range, a count whose product overflows), values from
// N(0, s^2) at scales s from 1e-150 to 1e150 mixed with NaN, +-inf, 1e300,
// denormals and zeros, random windows and topologies. Every call must either
// return finite output (-inf where a log-likelihood is documented to be -inf)
// or throw std::invalid_argument, the library's error for bad input; any
// other exception, a non-finite result, or (under scripts/sanitize.sh) any
// memory or undefined-behaviour error fails the test.
//
// Each target stops after RPDHMM_FUZZ_ITERATIONS inputs (default 1000000) or
// when its share of RPDHMM_FUZZ_SECONDS runs out (default 20 s for the three
// targets together), whichever comes first, and prints how many inputs ran.
// RPDHMM_FUZZ_SEED (default 20110925) makes a run reproducible; a failure
// names the target, the input number and the seed.
#include "test_support.hpp"
#include "rpdhmm/frames.hpp"
#include "rpdhmm/generator.hpp"
#include "rpdhmm/hmm.hpp"
#ifdef RPDHMM_TEST_CHOLMOD
#include "rpdhmm/cholmod_generator.hpp"
#endif

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <typeinfo>
#include <vector>

using rpdhmm::Anchoring;
using rpdhmm::CovarianceType;
using rpdhmm::DeltaWindows;
using rpdhmm::EmOptions;
using rpdhmm::ForwardAlgorithm;
using rpdhmm::Frame;
using rpdhmm::FrameType;
using rpdhmm::HmmParams;
using rpdhmm::Index;
using rpdhmm::IndexVector;
using rpdhmm::PrecisionForm;
using rpdhmm::RowMatrixXd;
using rpdhmm::StartPin;
using rpdhmm::TrajectorySystem;
using rpdhmm::VectorXd;

namespace {

constexpr int kTargets = 3;  // generator, hmm, frames
constexpr Index kMax = std::numeric_limits<Index>::max();

double env_number(const char* name, double fallback) {
  const char* v = std::getenv(name);
  if (!v || !*v) return fallback;
  char* end = nullptr;
  const double x = std::strtod(v, &end);
  return end && *end == '\0' && std::isfinite(x) && x >= 0 ? x : fallback;
}

// Random inputs for one target and the bookkeeping of its outcomes.
class Fuzzer {
 public:
  // `stream` gives each target its own sequence of inputs for one seed.
  Fuzzer(const char* target, std::uint64_t stream)
      : target_(target),
        seed_(static_cast<std::uint64_t>(env_number("RPDHMM_FUZZ_SEED", 20110925))),
        gen_(seed_ + 0x9E3779B97F4A7C15ULL * stream),
        seconds_(env_number("RPDHMM_FUZZ_SECONDS", 20.0) / kTargets),
        max_inputs_(static_cast<long>(env_number("RPDHMM_FUZZ_ITERATIONS", 1e6))),
        start_(std::chrono::steady_clock::now()) {}

  ~Fuzzer() {
    const double s = elapsed();
    std::printf("fuzz %s: %ld inputs, %ld calls (%ld returned, %ld refused) in %.1f s, seed %llu\n",
                target_, inputs_, returned_ + refused_, returned_, refused_, s,
                static_cast<unsigned long long>(seed_));
    std::fflush(stdout);
  }

  // Whether another input may run.
  bool next() {
    if (inputs_ >= max_inputs_ || (inputs_ > 0 && elapsed() >= seconds_)) return false;
    ++inputs_;
    return true;
  }

  bool coin(double p) { return std::uniform_real_distribution<double>(0.0, 1.0)(gen_) < p; }
  Index size(Index lo, Index hi) { return std::uniform_int_distribution<Index>(lo, hi)(gen_); }
  template <class T>
  const T& pick(const std::vector<T>& v) {
    return v[static_cast<size_t>(size(0, static_cast<Index>(v.size()) - 1))];
  }

  // A size that is usually `n`, sometimes one more or less (never below 0).
  Index near(Index n, double p = 0.05) {
    if (!coin(p)) return n;
    return std::max<Index>(0, n + (coin(0.5) ? 1 : -1));
  }

  // A count that is small, or negative, or so large that any product with it overflows.
  Index count(Index hi) {
    if (!coin(0.05)) return size(0, hi);
    return pick<Index>({-1, -kMax - 1, kMax, Index{1} << 62, kMax / 2 + 7});
  }

  // A special value (NaN, +-inf, huge, tiny, denormal, zero); `finite_only` keeps
  // it finite and at most 1e300 in magnitude.
  double special(bool finite_only = false) {
    static const std::vector<double> any = {
        std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
        -std::numeric_limits<double>::infinity(), 1e300, -1e300, 1e-300, 4.9e-324, -4.9e-324,
        0.0, -0.0, 1e154, std::numeric_limits<double>::max(), std::numeric_limits<double>::min()};
    static const std::vector<double> finite = {1e300, -1e300, 1e-300, 4.9e-324, 0.0, -0.0, 1e154,
                                               -1e154, 2.2e-308};
    return pick(finite_only ? finite : any);
  }

  // A scale for the values of one input.
  double scale() { return pick<double>({1.0, 1.0, 1.0, 1e3, 1e-3, 1e150, 1e-150}); }

  // rows x cols values N(0, s^2), each special with probability p.
  RowMatrixXd matrix(Index rows, Index cols, double s, double p, bool finite_only = false) {
    std::normal_distribution<double> n(0.0, s);
    RowMatrixXd a(rows, cols);
    for (Index i = 0; i < a.size(); ++i) a.data()[i] = coin(p) ? special(finite_only) : n(gen_);
    return a;
  }

  // `count` blocks of d x d, symmetric positive definite at scale s (most of
  // the time), sometimes asymmetric, indefinite or with special entries.
  RowMatrixXd spd_stack(Index count, Index d, double s, double p) {
    RowMatrixXd out(count * d, d);
    for (Index k = 0; k < count; ++k) {
      const RowMatrixXd a = matrix(d, d, 1.0, 0.0);
      RowMatrixXd b = a * a.transpose() + 0.1 * RowMatrixXd::Identity(d, d);
      b *= s;
      if (d == 0) continue;
      if (coin(p)) b(size(0, d - 1), size(0, d - 1)) = special();
      if (coin(p)) b(size(0, d - 1), size(0, d - 1)) *= -1.0;
      if (coin(p / 2)) b = -b;
      out.middleRows(k * d, d) = b;
    }
    return out;
  }

  // Windows: the paper's, or 1-3 random odd windows (sometimes even or non-finite).
  DeltaWindows windows() {
    if (coin(0.7)) return DeltaWindows::standard();
    std::vector<std::vector<double>> w;
    const Index K = size(1, 3);
    for (Index k = 0; k < K; ++k) {
      Index len = pick<Index>({1, 3, 3, 5});
      if (coin(0.03)) len = pick<Index>({0, 2, 4});
      std::vector<double> c(static_cast<size_t>(len));
      for (double& x : c) x = coin(0.02) ? special() : std::normal_distribution<double>()(gen_);
      if (k == 0 && coin(0.7)) c.assign(1, 1.0);  // a static window, usually
      w.push_back(c);
    }
    return DeltaWindows(std::move(w));
  }

  // Run one call: it returns (its checks pass) or throws std::invalid_argument.
  template <class F>
  void call(const char* what, F&& f) {
    try {
      f();
      ++returned_;
    } catch (const std::invalid_argument&) {
      ++refused_;
    } catch (const std::exception& e) {
      ADD_FAILURE() << target_ << " input " << inputs_ << " (seed " << seed_ << "): " << what
                    << " threw " << typeid(e).name() << ": " << e.what();
    }
  }

  // A returned result must be finite (`allow_minus_inf`: -inf is also fine).
  template <class Derived>
  void expect_finite(const Eigen::DenseBase<Derived>& a, const char* what,
                     bool allow_minus_inf = false) {
    for (Index i = 0; i < a.size(); ++i) {
      const double v = a.derived().data()[i];
      if (std::isfinite(v) || (allow_minus_inf && v == -std::numeric_limits<double>::infinity()))
        continue;
      ADD_FAILURE() << target_ << " input " << inputs_ << " (seed " << seed_ << "): " << what
                    << " returned " << v << " at entry " << i << " of " << a.size();
      return;
    }
  }

  std::mt19937_64& gen() { return gen_; }

 private:
  double elapsed() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }

  const char* target_;
  std::uint64_t seed_;
  std::mt19937_64 gen_;
  double seconds_;
  long max_inputs_;
  std::chrono::steady_clock::time_point start_;
  long inputs_ = 0, returned_ = 0, refused_ = 0;
};

}  // namespace

TEST(Fuzz, Generator) {
  Fuzzer fz("generator", 1);
  while (fz.next()) {
    std::unique_ptr<DeltaWindows> w;
    fz.call("DeltaWindows", [&] { w = std::make_unique<DeltaWindows>(fz.windows()); });
    if (!w) continue;
    const Index K = w->count(), m = fz.size(1, 3), D = K * m;
    const bool per_state = fz.coin(0.5);
    const Index F = fz.coin(0.03) ? 0 : fz.size(1, 30);
    const Index S = per_state ? fz.size(1, 4) : F;  // Gaussians given
    const double s = fz.scale(), p = fz.coin(0.8) ? 0.0 : 0.05;
    PrecisionForm form = fz.coin(0.5) ? PrecisionForm::kFull : PrecisionForm::kDiagonal;
    const bool full = form == PrecisionForm::kFull;
    if (fz.coin(0.01)) form = static_cast<PrecisionForm>(fz.size(2, 9));
    const RowMatrixXd means = fz.matrix(fz.near(S), fz.near(D), s, p);
    const double ps = fz.scale();
    RowMatrixXd prec =
        full ? fz.spd_stack(fz.near(S), fz.near(D), ps, p)
             : RowMatrixXd(fz.matrix(fz.near(S), fz.near(D), 1.0, p).cwiseAbs() * ps);
    IndexVector q(per_state ? fz.near(F) : 0);
    for (Index i = 0; i < q.size(); ++i)
      q(i) = fz.coin(0.01) ? fz.pick<Index>({-1, S, kMax})
                           : std::min(S - 1, i * S / std::max<Index>(F, 1));

    if (per_state) {
      fz.call("mlpg_states", [&] {
        fz.expect_finite(rpdhmm::mlpg_states(*w, means, prec, form, q), "mlpg_states");
      });
    } else {
      fz.call("mlpg", [&] { fz.expect_finite(rpdhmm::mlpg(*w, means, prec, form), "mlpg"); });
    }
#ifdef RPDHMM_TEST_CHOLMOD
    if (fz.coin(0.1)) {
      if (per_state)
        fz.call("cholmod_mlpg_states", [&] {
          fz.expect_finite(rpdhmm::cholmod_mlpg_states(*w, means, prec, form, q),
                           "cholmod_mlpg_states");
        });
      else
        fz.call("cholmod_mlpg", [&] {
          fz.expect_finite(rpdhmm::cholmod_mlpg(*w, means, prec, form), "cholmod_mlpg");
        });
    }
#endif
    if (fz.coin(0.5)) {
      std::unique_ptr<TrajectorySystem> sys;
      fz.call("TrajectorySystem", [&] {
        sys = per_state ? std::make_unique<TrajectorySystem>(*w, means, prec, form, q)
                        : std::make_unique<TrajectorySystem>(*w, means, prec, form);
        fz.expect_finite(sys->mean(), "TrajectorySystem.mean");
      });
      if (!sys) continue;
      fz.call("covariance_blocks", [&] {
        fz.expect_finite(sys->covariance_blocks(), "TrajectorySystem.covariance_blocks");
      });
      const Index n = fz.count(3);
      fz.call("sample", [&] { fz.expect_finite(sys->sample(n, fz.gen()()), "sample"); });
    }
  }
}

TEST(Fuzz, Hmm) {
  Fuzzer fz("hmm", 2);
  while (fz.next()) {
    const Index N = fz.size(1, 5), D = fz.size(1, 4);
    HmmParams p;
    p.covariance_type = fz.coin(0.5) ? CovarianceType::kFull : CovarianceType::kDiagonal;
    const bool full = p.covariance_type == CovarianceType::kFull;
    if (fz.coin(0.01)) p.covariance_type = static_cast<CovarianceType>(fz.size(2, 9));
    p.allow_skip = fz.coin(0.3);
    p.end_in_last_state = fz.coin(0.8);
    const double s = fz.scale(), pv = fz.coin(0.8) ? 0.0 : 0.03;
    p.means = fz.matrix(fz.near(N), fz.near(D), s, pv);
    const double cs = s * s * fz.pick<double>({1.0, 1.0, 1e-6, 1e6});
    p.covars = full ? fz.spd_stack(fz.near(N), fz.near(D), cs, pv)
                    : RowMatrixXd(fz.matrix(fz.near(N), fz.near(D), 1.0, pv).cwiseAbs() * cs);
    p.transitions.setZero(fz.near(N), fz.near(3, 0.02));
    for (Index i = 0; i < std::min(N, p.transitions.rows()) && p.transitions.cols() == 3; ++i) {
      const double a = std::uniform_real_distribution<double>(0.05, 0.95)(fz.gen());
      if (i == N - 1)
        p.transitions(i, 0) = 1.0;
      else if (p.allow_skip && i + 2 < N)
        p.transitions.row(i) << a, 0.9 * (1 - a), 0.1 * (1 - a);
      else
        p.transitions.row(i) << a, 1 - a, 0.0;
      if (fz.coin(pv)) p.transitions(i, fz.size(0, 2)) = fz.special();
    }
    // Sequences: 1-3 of 0-20 frames, sometimes lengths that do not add up or overflow.
    IndexVector len(fz.coin(0.02) ? 0 : fz.size(1, 3));
    for (Index l = 0; l < len.size(); ++l) len(l) = fz.size(N, N + 15);
    Index total = len.sum();
    if (fz.coin(0.05) && len.size() > 0) len(fz.size(0, len.size() - 1)) = fz.count(20);
    if (fz.coin(0.03)) total = fz.near(total, 1.0);
    const RowMatrixXd X = fz.matrix(total, fz.near(D, 0.02), s, fz.coin(0.9) ? 0.0 : 0.01);
    const int threads = fz.coin(0.8) ? 1 : 2;

    fz.call("min_sequence_length", [&] {
      rpdhmm::min_sequence_length(fz.count(8), p.allow_skip, p.end_in_last_state);
    });
    fz.call("check_params", [&] { rpdhmm::check_params(p, "check_params"); });
    const Index what = fz.size(0, 7);
    if (what == 0) {
      const ForwardAlgorithm alg =
          fz.coin(0.7) ? ForwardAlgorithm::kScaled : ForwardAlgorithm::kLog;
      fz.call("log_likelihoods", [&] {
        fz.expect_finite(rpdhmm::log_likelihoods(p, X, len, threads, alg), "log_likelihoods",
                         /*allow_minus_inf=*/true);
      });
    } else if (what == 1) {
      fz.call("posteriors", [&] {
        const rpdhmm::Posteriors r = rpdhmm::posteriors(p, X, len, threads);
        fz.expect_finite(r.posteriors, "posteriors");
        fz.expect_finite(r.log_likelihoods, "posteriors (log-likelihoods)");
      });
    } else if (what == 2) {
      fz.call("viterbi", [&] {
        const rpdhmm::Alignment a = rpdhmm::viterbi(p, X, len, threads);
        fz.expect_finite(a.log_likelihoods, "viterbi", /*allow_minus_inf=*/true);
        for (Index t = 0; t < a.states.size(); ++t)
          if (a.states(t) < -1 || a.states(t) >= N)
            ADD_FAILURE() << "viterbi returned state " << a.states(t);
#pragma GCC diagnostic push  // average_durations is deprecated, its tests stay until it goes
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
        rpdhmm::average_durations(a.durations);
#pragma GCC diagnostic pop
      });
    } else if (what == 3) {
      const Index n = fz.coin(0.9) ? fz.size(1, 5) : fz.count(5);
      const double floor = fz.coin(0.95) ? fz.pick<double>({0.0, 1e-3, 0.1}) : fz.special();
      fz.call("uniform_segmentation", [&] {
        const HmmParams r = rpdhmm::uniform_segmentation(X, len, n, p.covariance_type,
                                                         p.allow_skip, p.end_in_last_state, floor);
        fz.expect_finite(r.means, "uniform_segmentation (means)");
        fz.expect_finite(r.covars, "uniform_segmentation (covars)");
        fz.expect_finite(r.transitions, "uniform_segmentation (transitions)");
      });
    } else if (what == 4 || what == 5) {
      EmOptions o;
      o.n_iter = static_cast<int>(fz.size(0, 3));
      o.covar_floor = fz.coin(0.95) ? fz.pick<double>({0.0, 1e-3, 1e-2}) : fz.special();
      o.tol = fz.coin(0.95) ? 1e-4 : fz.special();
      o.n_threads = threads;
      if (what == 4) {
        fz.call("fit_em", [&] {
          const rpdhmm::EmResult r = rpdhmm::fit_em(p, X, len, o);
          fz.expect_finite(r.params.means, "fit_em (means)");
          fz.expect_finite(r.params.covars, "fit_em (covars)");
          fz.expect_finite(r.params.transitions, "fit_em (transitions)");
          fz.expect_finite(Eigen::Map<const VectorXd>(r.log_likelihoods.data(),
                                                      static_cast<Index>(r.log_likelihoods.size())),
                           "fit_em (log-likelihoods)");
        });
      } else {
        o.n_iter = static_cast<int>(fz.size(0, 1));
        fz.call("leave_one_out", [&] {
          for (const rpdhmm::EmResult& r : rpdhmm::leave_one_out(p, X, len, o)) {
            fz.expect_finite(r.params.means, "leave_one_out (means)");
            fz.expect_finite(r.params.covars, "leave_one_out (covars)");
          }
        });
      }
    } else if (what == 6) {
      const VectorXd var = fz.matrix(fz.near(D), 1, 1.0, pv).cwiseAbs();
      const double floor = fz.coin(0.95) ? fz.pick<double>({0.0, 1e-3, 0.5}) : fz.special();
      fz.call("apply_covariance_floor", [&] {
        HmmParams q = p;
        rpdhmm::apply_covariance_floor(q, var, floor);
        fz.expect_finite(q.covars, "apply_covariance_floor");
      });
    } else {
      fz.call("feature_variances", [&] {
        fz.expect_finite(rpdhmm::feature_variances(X), "feature_variances");
      });
    }
  }
}

TEST(Fuzz, Frames) {
  Fuzzer fz("frames", 3);
  const VectorXd none;
  while (fz.next()) {
    FrameType type = static_cast<FrameType>(fz.size(1, 4));
    if (fz.coin(0.01)) type = static_cast<FrameType>(fz.pick<int>({0, 5, -1}));
    const Index m = fz.coin(0.97) ? fz.size(2, 3) : fz.pick<Index>({0, 1, 4});
    const double s = fz.scale(), p = fz.coin(0.7) ? 0.0 : 0.1;
    // Values of at most 1e300 in magnitude (NaN and inf only when `p` allows
    // specials of any kind), so that every transform of finite input is finite.
    const bool any = fz.coin(0.2);
    auto point = [&](Index n) -> VectorXd {
      return fz.matrix(n, 1, std::min(s, 1e150), p, !any);
    };
    const VectorXd x1 = point(m), ref = point(fz.near(m)), center = point(fz.near(m));
    const RowMatrixXd cands = fz.matrix(fz.near(3), fz.near(m), std::min(s, 1e150), p, !any);
    const DeltaWindows w = DeltaWindows::standard();
    const Index D = 3 * m;
    const RowMatrixXd feats = fz.matrix(fz.near(8), fz.near(D), std::min(s, 1e150), p, !any);

    Frame f;
    bool made = false;
    fz.call("make_frame", [&] {
      f = rpdhmm::make_frame(type, x1, ref, center);
      made = true;
      fz.expect_finite(f.R, "make_frame (R)");
      fz.expect_finite(f.origin, "make_frame (origin)");
      if (f.valid) {
        const RowMatrixXd e = f.R.transpose() * f.R - RowMatrixXd::Identity(m, m);
        if (!(e.cwiseAbs().maxCoeff() <= 1e-12)) ADD_FAILURE() << "valid frame, R not orthogonal";
      }
    });
    fz.call("candidate_features", [&] {
      const auto cf = rpdhmm::candidate_features(type, feats, x1, cands, center, w);
      if (!any) fz.expect_finite(cf.features, "candidate_features");
    });
    if (!made) continue;
    if (fz.coin(0.05)) f.R(0, 0) = fz.special();  // a crafted frame (as from a pickle)
    const RowMatrixXd pts = fz.matrix(fz.near(5), fz.near(m), std::min(s, 1e150), p, !any);
    fz.call("to_intrinsic", [&] {
      const RowMatrixXd y = rpdhmm::to_intrinsic(f, pts);
      if (!any) fz.expect_finite(y, "to_intrinsic");
    });
    fz.call("to_world", [&] {
      const RowMatrixXd y = rpdhmm::to_world(f, pts);
      if (!any) fz.expect_finite(y, "to_world");
    });
    fz.call("features_to_intrinsic", [&] {
      const RowMatrixXd y = rpdhmm::features_to_intrinsic(f, feats, w);
      if (!any) fz.expect_finite(y, "features_to_intrinsic");
    });
    const Index N = fz.size(1, 3);
    const RowMatrixXd means = fz.matrix(fz.near(N), fz.near(D), std::min(s, 1e100), p, !any);
    const RowMatrixXd covars =
        fz.spd_stack(fz.near(N), fz.near(D), fz.pick<double>({1.0, 1e-3, 1e3, 1e-100, 1e100}), p);
    IndexVector dur(fz.near(N));
    for (Index i = 0; i < dur.size(); ++i) dur(i) = fz.count(6);
    const Anchoring anchoring = fz.coin(0.5) ? Anchoring::Origin : Anchoring::Paper;
    StartPin pin = static_cast<StartPin>(fz.size(0, 2));
    if (fz.coin(0.01)) pin = static_cast<StartPin>(7);
    const double eps = fz.coin(0.95) ? 1e-4 : fz.special();
    fz.call("generation_input", [&] {
      const rpdhmm::GenerationInput g =
          rpdhmm::generation_input(f, means, covars, dur, x1, w, anchoring, pin, eps);
      if (!any) {
        fz.expect_finite(g.means, "generation_input (means)");
        fz.expect_finite(g.covars, "generation_input (covars)");
        fz.expect_finite(g.precisions, "generation_input (precisions)");
      }
    });
  }
}
