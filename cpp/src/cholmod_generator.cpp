#include "rpdhmm/cholmod_generator.hpp"

#include <cholmod.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "rpdhmm/check.hpp"

namespace rpdhmm {
namespace {

// CHOLMOD reports errors through a C callback without user data; the message
// of the last error on this thread is kept here and raised after the call.
thread_local std::string cholmod_last_error;

void record_error(int status, const char* /*file*/, int /*line*/, const char* message) {
  if (status < 0) cholmod_last_error = message ? message : "unknown error";
}

class Common {
 public:
  explicit Common(const char* function) : function_(function) {
    cholmod_l_start(&c_);
    c_.print = 0;
    c_.error_handler = record_error;
    check("cholmod_l_start");
  }
  ~Common() { cholmod_l_finish(&c_); }
  Common(const Common&) = delete;
  Common& operator=(const Common&) = delete;

  cholmod_common* get() { return &c_; }

  // Throw std::runtime_error if the last CHOLMOD call failed.
  void check(const char* call) {
    if (c_.status < 0) {
      const std::string msg = std::string("rpdhmm.") + function_ + ": CHOLMOD " + call +
                              " failed (status " + std::to_string(c_.status) +
                              "): " + cholmod_last_error;
      cholmod_last_error.clear();
      throw std::runtime_error(msg);
    }
  }
  template <typename P>
  P* checked(P* p, const char* call) {
    check(call);
    if (!p)
      throw std::runtime_error(std::string("rpdhmm.") + function_ + ": CHOLMOD " + call +
                               " returned nothing");
    return p;
  }

 private:
  const char* function_;
  cholmod_common c_;
};

// Owners of CHOLMOD objects: `free` releases p with the common.
template <class T, int (*free)(T**, cholmod_common*)>
struct Owner {
  T* p = nullptr;
  Common& c;
  ~Owner() { free(&p, c.get()); }
};
using Sparse = Owner<cholmod_sparse, &cholmod_l_free_sparse>;
using Dense = Owner<cholmod_dense, &cholmod_l_free_dense>;
using Triplet = Owner<cholmod_triplet, &cholmod_l_free_triplet>;
using Factor = Owner<cholmod_factor, &cholmod_l_free_factor>;

void add_entry(cholmod_triplet* t, SuiteSparse_long i, SuiteSparse_long j, double v) {
  auto* ri = static_cast<SuiteSparse_long*>(t->i);
  auto* ci = static_cast<SuiteSparse_long*>(t->j);
  auto* x = static_cast<double*>(t->x);
  ri[t->nnz] = i;
  ci[t->nnz] = j;
  x[t->nnz] = v;
  ++t->nnz;
}

RowMatrixXd solve(const char* function, const DeltaWindows& w, const detail::GaussianView& g) {
  const Index F = g.frames, m = g.dim, K = w.count(), Km = g.features, lp = w.max_half_width();
  const bool full = g.form == PrecisionForm::kFull;
  const char* arg = g.state_index ? "state_means" : "means";
  // The non-zero window coefficients (k, tau, w^(k)(tau)), in the order W is built.
  struct Coefficient {
    Index k, tau;
    double v;
  };
  std::vector<Coefficient> coefs;
  for (Index k = 0; k < K; ++k)
    for (Index tau = -w.half_width(k); tau <= w.half_width(k); ++tau)
      if (w.coefficient(k, tau) != 0.0) coefs.push_back({k, tau, w.coefficient(k, tau)});
  // Every size CHOLMOD is asked for, counted once before anything is allocated.
  const Index T = F + 2 * lp;
  const Index rows = detail::checked_product(function, arg, {F, Km});
  const Index cols = detail::checked_product(function, arg, {T, m});
  const Index wnnz =
      detail::checked_product(function, arg, {static_cast<Index>(coefs.size()), F, m});
  const Index pnnz = detail::checked_product(function, arg, {rows, full ? Km : 1});
  Common c(function);

  // W: row i*Km + k*m + j, column (i + L' + tau)*m + j, value w^(k)(tau) (eq. 22).
  Triplet wt{c.checked(cholmod_l_allocate_triplet(rows, cols, wnnz, 0, CHOLMOD_REAL, c.get()),
                       "allocate_triplet"),
             c};
  for (Index i = 0; i < F; ++i)
    for (const Coefficient& e : coefs)
      for (Index j = 0; j < m; ++j)
        add_entry(wt.p, i * Km + e.k * m + j, (i + lp + e.tau) * m + j, e.v);
  Sparse W{c.checked(cholmod_l_triplet_to_sparse(wt.p, wt.p->nnz, c.get()), "triplet_to_sparse"),
           c};

  // P: block diagonal, every entry stored (unsymmetric storage for the product).
  Triplet pt{c.checked(cholmod_l_allocate_triplet(rows, rows, pnnz, 0, CHOLMOD_REAL, c.get()),
                       "allocate_triplet"),
             c};
  Dense mu{
      c.checked(cholmod_l_allocate_dense(rows, 1, rows, CHOLMOD_REAL, c.get()), "allocate_dense"),
      c};
  auto* mux = static_cast<double*>(mu.p->x);
  for (Index i = 0; i < F; ++i) {
    const Index s = g.source(i);
    for (Index r = 0; r < Km; ++r) {
      mux[i * Km + r] = g.mean(s)[r];
      if (full) {
        const double* pr = g.precision_row(s, r);
        for (Index col = 0; col < Km; ++col) add_entry(pt.p, i * Km + r, i * Km + col, pr[col]);
      } else {
        add_entry(pt.p, i * Km + r, i * Km + r, g.precision_row(s, 0)[r]);
      }
    }
  }
  Sparse P{c.checked(cholmod_l_triplet_to_sparse(pt.p, pt.p->nnz, c.get()), "triplet_to_sparse"),
           c};

  // A = W^T (P W), upper triangle; b = W^T (P mu).
  Sparse PW{c.checked(cholmod_l_ssmult(P.p, W.p, 0, 1, 0, c.get()), "ssmult"), c};
  Sparse Wt{c.checked(cholmod_l_transpose(W.p, 1, c.get()), "transpose"), c};
  Sparse A{c.checked(cholmod_l_ssmult(Wt.p, PW.p, 1, 1, 1, c.get()), "ssmult"), c};
  Dense pmu{c.checked(cholmod_l_zeros(rows, 1, CHOLMOD_REAL, c.get()), "zeros"), c};
  Dense b{c.checked(cholmod_l_zeros(cols, 1, CHOLMOD_REAL, c.get()), "zeros"), c};
  double one[2] = {1.0, 0.0}, zero[2] = {0.0, 0.0};
  cholmod_l_sdmult(P.p, 0, one, zero, mu.p, pmu.p, c.get());
  c.check("sdmult");
  cholmod_l_sdmult(W.p, 1, one, zero, pmu.p, b.p, c.get());
  c.check("sdmult");

  Factor L{c.checked(cholmod_l_analyze(A.p, c.get()), "analyze"), c};
  cholmod_l_factorize(A.p, L.p, c.get());
  const char* prec_arg = g.state_index ? "state_precisions" : "precisions";
  if (c.get()->status == CHOLMOD_NOT_POSDEF || L.p->minor < L.p->n) {
    cholmod_last_error.clear();
    RPDHMM_CHECK_ARG(
        false, function, prec_arg,
        "windows and precisions that make W^T P W (eq. 24) positive definite",
        "a matrix that is not positive definite (CHOLMOD stopped at column " << L.p->minor << ")");
  }
  c.check("factorize");
  const double rcond = cholmod_l_rcond(L.p, c.get());
  c.check("rcond");
  RPDHMM_CHECK_ARG(rcond >= kCholmodRcondTolerance, function, prec_arg,
                   "windows and precisions that make W^T P W (eq. 24) positive definite",
                   "a singular system (reciprocal condition estimate " << rcond << ")");
  Dense x{c.checked(cholmod_l_solve(CHOLMOD_A, L.p, b.p, c.get()), "solve"), c};
  RowMatrixXd out = Eigen::Map<const RowMatrixXd>(static_cast<const double*>(x.p->x), T, m);
  detail::check_solution(function, g, out);
  return out;
}

}  // namespace

RowMatrixXd cholmod_mlpg(const DeltaWindows& windows, const MatrixCRef& means,
                         const MatrixCRef& precisions, PrecisionForm form) {
  const auto g = detail::check_gaussians("cholmod_mlpg", windows, means, precisions, form, nullptr);
  return solve("cholmod_mlpg", windows, g);
}

RowMatrixXd cholmod_mlpg_states(const DeltaWindows& windows, const MatrixCRef& state_means,
                                const MatrixCRef& state_precisions, PrecisionForm form,
                                const IndexVectorCRef& state_index) {
  const auto g = detail::check_gaussians("cholmod_mlpg_states", windows, state_means,
                                         state_precisions, form, &state_index);
  return solve("cholmod_mlpg_states", windows, g);
}

}  // namespace rpdhmm
