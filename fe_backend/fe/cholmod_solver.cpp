#include "fe_backend/fe/cholmod_solver.hpp"

#include <cholmod.h>

#include <Eigen/SparseLU>
#include <cstring>
#include <vector>

namespace prestretch::fe {

struct CholmodSolver::Impl {
  cholmod_common common{};
  cholmod_common ldl_common{};
  cholmod_factor* L = nullptr;       // supernodal LLᵀ
  cholmod_factor* LDL = nullptr;     // simplicial LDLᵀ fallback
  cholmod_sparse* A = nullptr;       // points to header once a pattern is set
  std::vector<int> col_ptr, row_idx; // owned copies (CHOLMOD wants non-const pointers)
  enum class Active { none, llt, ldlt, lu } active = Active::none;
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  int n = 0;

  Impl() {
    cholmod_start(&common);
    common.supernodal = CHOLMOD_SUPERNODAL;
    common.final_ll = true;
    common.print = 0;
    common.quick_return_if_not_posdef = true;
    cholmod_start(&ldl_common);
    ldl_common.supernodal = CHOLMOD_SIMPLICIAL;
    ldl_common.final_ll = false;
    ldl_common.print = 0;
  }
  ~Impl() {
    if (L) cholmod_free_factor(&L, &common);
    if (LDL) cholmod_free_factor(&LDL, &ldl_common);
    cholmod_finish(&common);
    cholmod_finish(&ldl_common);
  }

  // A CHOLMOD header over our own arrays (no copy of the values).
  void wrap(const UpperMatrix& M) {
    if (A && n == M.n && col_ptr == M.col_ptr) {
      A->x = const_cast<double*>(M.values.data());
      return;
    }
    // New pattern: drop the analyses.
    if (L) cholmod_free_factor(&L, &common);
    if (LDL) cholmod_free_factor(&LDL, &ldl_common);
    n = M.n;
    col_ptr = M.col_ptr;
    row_idx = M.row_idx;
    header = cholmod_sparse{};
    header.nrow = header.ncol = static_cast<size_t>(n);
    header.nzmax = row_idx.size();
    header.p = col_ptr.data();
    header.i = row_idx.data();
    header.x = const_cast<double*>(M.values.data());
    header.stype = 1;   // upper triangle stored
    header.itype = CHOLMOD_INT;
    header.xtype = CHOLMOD_REAL;
    header.dtype = CHOLMOD_DOUBLE;
    header.sorted = 1;
    header.packed = 1;
    A = &header;
  }
  cholmod_sparse header{};
};

CholmodSolver::CholmodSolver() : impl_(std::make_unique<Impl>()) {}
CholmodSolver::~CholmodSolver() = default;

long CholmodSolver::factor_nonzeros() const {
  if (!impl_->L) return 0;
  return static_cast<long>(impl_->common.lnz);
}

std::string CholmodSolver::ordering() const {
  if (!impl_->L) return "none";
  switch (impl_->L->ordering) {
    case CHOLMOD_NATURAL: return "natural";
    case CHOLMOD_AMD: return "AMD";
    case CHOLMOD_METIS: return "METIS";
    case CHOLMOD_NESDIS: return "NESDIS";
    case CHOLMOD_COLAMD: return "COLAMD";
    default: return "other";
  }
}

bool CholmodSolver::factorize(const UpperMatrix& M) {
  Impl& s = *impl_;
  s.wrap(M);
  ++factorizations_;
  last_fallback_ = false;
  message_.clear();
  if (!s.L) {
    s.L = cholmod_analyze(s.A, &s.common);
    if (!s.L) {
      message_ = "CHOLMOD analysis failed (status " + std::to_string(s.common.status) + ")";
      return false;
    }
  }
  const int ok = cholmod_factorize(s.A, s.L, &s.common);
  if (ok && s.common.status == CHOLMOD_OK && s.L->minor == s.L->n) {
    s.active = Impl::Active::llt;
    return true;
  }
  // Not positive definite (or numerically singular): LDLᵀ without the positive-pivot requirement.
  last_fallback_ = true;
  ++fallbacks_;
  if (!s.LDL) s.LDL = cholmod_analyze(s.A, &s.ldl_common);
  if (s.LDL && cholmod_factorize(s.A, s.LDL, &s.ldl_common) && s.ldl_common.status == CHOLMOD_OK &&
      s.LDL->minor == s.LDL->n) {
    s.active = Impl::Active::ldlt;
    return true;
  }
  // Last resort: LU with partial pivoting of the full matrix.
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(2 * M.row_idx.size());
  for (int j = 0; j < M.n; ++j)
    for (int p = M.col_ptr[j]; p < M.col_ptr[j + 1]; ++p) {
      trip.emplace_back(M.row_idx[p], j, M.values[p]);
      if (M.row_idx[p] != j) trip.emplace_back(j, M.row_idx[p], M.values[p]);
    }
  Eigen::SparseMatrix<double> full(M.n, M.n);
  full.setFromTriplets(trip.begin(), trip.end());
  s.lu.compute(full);
  if (s.lu.info() == Eigen::Success) {
    s.active = Impl::Active::lu;
    return true;
  }
  s.active = Impl::Active::none;
  message_ = "tangent is singular: Cholesky, LDL^T and LU all failed";
  return false;
}

bool CholmodSolver::solve(const double* b, double* x) {
  Impl& s = *impl_;
  if (s.active == Impl::Active::none) return false;
  if (s.active == Impl::Active::lu) {
    Eigen::Map<const Eigen::VectorXd> bb(b, s.n);
    Eigen::Map<Eigen::VectorXd>(x, s.n) = s.lu.solve(bb);
    return s.lu.info() == Eigen::Success;
  }
  cholmod_common* c = s.active == Impl::Active::llt ? &s.common : &s.ldl_common;
  cholmod_factor* F = s.active == Impl::Active::llt ? s.L : s.LDL;
  cholmod_dense* B = cholmod_allocate_dense(s.n, 1, s.n, CHOLMOD_REAL, c);
  std::memcpy(B->x, b, sizeof(double) * s.n);
  cholmod_dense* X = cholmod_solve(CHOLMOD_A, F, B, c);
  cholmod_free_dense(&B, c);
  if (!X) return false;
  std::memcpy(x, X->x, sizeof(double) * s.n);
  cholmod_free_dense(&X, c);
  return true;
}

}  // namespace prestretch::fe
