#include "fe_backend/fe/cholmod_solver.hpp"

#include <cholmod.h>

#include <Eigen/SparseLU>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <mutex>
#include <vector>

#ifdef PRESTRETCH_HAVE_OPENMP
#include <omp.h>
#endif
#include <dlfcn.h>

#ifdef PRESTRETCH_INLINE_SERIAL_OPENMP
// With max-active-levels 0 (SerialOpenMP below) libgomp still runs every region as a team of one:
// it sets the team up, and ends it with a barrier that wakes waiters by a futex system call even
// when there are none. CHOLMOD's supernodal factorization opens a region per supernode, about
// 2,400 per factorization on the coarse arm: 1.3 M system calls per design point, 2 of its 9 s
// of factorization (docs/fe.md §3). This definition of libgomp's entry point for `omp parallel`
// (GCC's ABI, the same since GCC 4.9) takes precedence over the library's in this program: a
// region that may not be active runs as a plain call of its body, which is what a team of one
// thread does (omp_get_thread_num() 0 and omp_get_num_threads() 1 inside it); every other region
// goes to libgomp. The Newton paths are the same bit for bit with and without it.
extern "C" void GOMP_parallel(void (*body)(void*), void* data, unsigned num_threads, unsigned flags) {
  using Entry = void (*)(void (*)(void*), void*, unsigned, unsigned);
  static const Entry libgomp = reinterpret_cast<Entry>(dlsym(RTLD_NEXT, "GOMP_parallel"));
  if (omp_get_max_active_levels() == 0 || !libgomp) {
    body(data);
    return;
  }
  libgomp(body, data, num_threads, flags);
}
#endif

namespace {

// Regularized pivots (CholmodOptions::regularize_pivots) for the calling thread: on while the
// solver's own factorization runs, with the count of the pivots replaced.
struct PivotRegularization {
  bool active = false;
  double floor = 1e-8;
  int limit = 0;      // more replaced pivots than this end the factorization as failed
  int replaced = 0;
};
thread_local PivotRegularization pivot_regularization;

extern "C" {
void dtrsm_(const char* side, const char* uplo, const char* transa, const char* diag, const int* m,
            const int* n, const double* alpha, const double* a, const int* lda, double* b, const int* ldb);
void dsyrk_(const char* uplo, const char* trans, const int* n, const int* k, const double* alpha,
            const double* a, const int* lda, const double* beta, double* c, const int* ldc);
}

// Lower Cholesky factor of the n×n block A (column-major, leading dimension lda) in place, right-
// looking in panels of 32 columns (the trailing update by OpenBLAS' dtrsm and dsyrk). With
// `regularize`, a pivot d ≤ floor·|a_jj| (a_jj its diagonal entry as the block came in) becomes
// max(|d|, floor·|a_jj|), so that L Lᵀ = A + E with E diagonal; returns the pivots replaced. The
// bound is each pivot's own: a bound relative to the largest diagonal entry of the block would
// replace the soft tissue's small positive pivots of a block that also holds the hinge angle's
// row (N·mm/rad, some eight decades larger), hundreds per factorization on the elbow model.
// Without `regularize`, or at a pivot that is not finite or stays zero, returns −(j + 1) for the
// first pivot j that fails, as LAPACK's info does.
int cholesky_block(int n, double* A, int lda, bool regularize, double floor) {
  auto at = [&](int i, int j) -> double& { return A[i + static_cast<long>(j) * lda]; };
  thread_local std::vector<double> entry;
  entry.resize(n);
  for (int j = 0; j < n; ++j) entry[j] = std::abs(at(j, j));
  constexpr int kPanel = 32;
  const double one = 1.0, minus_one = -1.0;
  int replaced = 0;
  for (int k0 = 0; k0 < n; k0 += kPanel) {
    const int kb = std::min(kPanel, n - k0);
    for (int j = k0; j < k0 + kb; ++j) {
      double d = at(j, j);
      if (!std::isfinite(d)) return -(j + 1);
      const double bound = floor * entry[j];
      if (!(d > bound) || !(d > 0.0)) {
        if (!regularize) return -(j + 1);
        d = std::max(std::abs(d), bound);
        if (!(d > 0.0)) return -(j + 1);
        ++replaced;
      }
      const double l = std::sqrt(d);
      at(j, j) = l;
      for (int i = j + 1; i < k0 + kb; ++i) at(i, j) /= l;
      for (int c = j + 1; c < k0 + kb; ++c) {
        const double lc = at(c, j);
        for (int i = c; i < k0 + kb; ++i) at(i, c) -= at(i, j) * lc;
      }
    }
    const int m = n - k0 - kb;
    if (m <= 0) continue;
    dtrsm_("R", "L", "T", "N", &m, &kb, &one, &at(k0, k0), &lda, &at(k0 + kb, k0), &lda);
    dsyrk_("L", "N", &m, &kb, &minus_one, &at(k0 + kb, k0), &lda, &one, &at(k0 + kb, k0 + kb), &lda);
  }
  return replaced;
}

}  // namespace

// LAPACK's dpotrf, which CHOLMOD's supernodal factorization calls for the diagonal block of each
// supernode. This definition takes precedence over the library's in the program (as
// GOMP_parallel's above) and passes every call on to it, except while the solver regularizes
// pivots on this thread: then a block whose plain factorization fails is restored and factored
// again with its non-positive pivots replaced (cholesky_block), and the call reports success.
extern "C" void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info) {
  using Entry = void (*)(const char*, const int*, double*, const int*, int*);
  static const Entry lapack = reinterpret_cast<Entry>(dlsym(RTLD_NEXT, "dpotrf_"));
  PivotRegularization& reg = pivot_regularization;
  const bool lower = *uplo == 'L' || *uplo == 'l';
  if (lapack && (!reg.active || !lower)) {
    lapack(uplo, n, a, lda, info);
    return;
  }
  if (!lower) {   // no LAPACK behind this definition: only CHOLMOD's lower blocks are served
    *info = -1;
    return;
  }
  thread_local std::vector<double> saved;
  if (lapack) {
    saved.resize(static_cast<std::size_t>(*n) * *n);
    for (int j = 0; j < *n; ++j)
      std::copy(a + static_cast<long>(j) * *lda + j, a + static_cast<long>(j) * *lda + *n,
                saved.begin() + static_cast<long>(j) * *n + j);
    lapack(uplo, n, a, lda, info);
    if (*info == 0) return;
    for (int j = 0; j < *n; ++j)
      std::copy(saved.begin() + static_cast<long>(j) * *n + j, saved.begin() + static_cast<long>(j + 1) * *n,
                a + static_cast<long>(j) * *lda + j);
  }
  const int r = cholesky_block(*n, a, *lda, reg.active, reg.floor);
  if (r < 0) {
    *info = -r;
    return;
  }
  reg.replaced += r;
  // Past the limit the factor is not wanted (the uniform shift takes over): fail here, where
  // CHOLMOD stops at once, rather than finish it.
  *info = reg.replaced > reg.limit ? 1 : 0;
}

namespace prestretch::fe {

namespace {

// CHOLMOD's supernodal code (SuiteSparse 5, Debian 12) runs small loops (clearing the row map,
// zeroing each supernode) as OpenMP regions with num_threads(CHOLMOD_OMP_NUM_THREADS), fixed at
// 4 when it was built, whatever OMP_NUM_THREADS says. On two cores that is one wake-up of three
// threads per supernode: on the coarse arm it doubled the factorization time and made 6.7 M
// context switches per design point (docs/fe.md §8). The heavy work is in BLAS, which has its
// own threads. While any CHOLMOD call of this process runs, OpenMP regions are made inactive
// (max-active-levels 0) and the setting is restored when the last one ends; the count makes that
// right when several solver threads (study workers) overlap.
class SerialOpenMP {
 public:
  SerialOpenMP() {
#ifdef PRESTRETCH_HAVE_OPENMP
    std::lock_guard lock(shared().mutex);
    if (shared().users++ == 0) {
      shared().saved_levels = omp_get_max_active_levels();
      omp_set_max_active_levels(0);
    }
#endif
  }
  ~SerialOpenMP() {
#ifdef PRESTRETCH_HAVE_OPENMP
    std::lock_guard lock(shared().mutex);
    if (--shared().users == 0) omp_set_max_active_levels(shared().saved_levels);
#endif
  }
  SerialOpenMP(const SerialOpenMP&) = delete;
  SerialOpenMP& operator=(const SerialOpenMP&) = delete;

 private:
  struct Shared {
    std::mutex mutex;
    int users = 0;          // CHOLMOD calls running now, over all threads
    int saved_levels = 0;   // the setting before the first of them
  };
  static Shared& shared() {
    static Shared s;
    return s;
  }
};

// One MINRES iteration (a pair of triangular solves and a product with K) costs about a
// sixteenth of a factorization on the 45k-tet spindle (12.5 ms against 0.2 s) and a tenth or more
// on smaller meshes: this many are about half a factorization.
constexpr int kSlowMinres = 8;

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) s += a[i] * b[i];
  return s;
}

}  // namespace

struct CholmodSolver::Impl {
  cholmod_common common{};
  cholmod_common ldl_common{};
  // Supernodal LLᵀ of P K Pᵀ (or of the shifted K), P the fill-reducing ordering. CHOLMOD's
  // supernodal code reads the lower triangle of the matrix it factors; handed K's upper triangle
  // and P it would build tril(P K Pᵀ) by a transpose into a freshly allocated matrix at every
  // factorization (on the coarse arm 6.5 % of the run, and most of its page faults). So that
  // matrix is held here, `permuted`, with a fixed map from K's entries into it, and L is the
  // analysis of it in its own (natural) order.
  cholmod_factor* L = nullptr;
  cholmod_sparse* permuted = nullptr;   // tril(P K Pᵀ): row i of it is row perm[i] of K
  std::vector<int> to_permuted;         // K.values[q] is permuted->x[to_permuted[q]]
  std::vector<int> perm;
  int ordering = CHOLMOD_NATURAL;       // the ordering CHOLMOD chose for K
  // The supernodal solves' right-hand side, solution and CHOLMOD's workspaces, kept from one
  // solve to the next (cholmod_solve2): MINRES makes up to 30 solves per Newton iteration.
  cholmod_dense *solve_b = nullptr, *solve_x = nullptr, *solve_y = nullptr, *solve_e = nullptr;
  cholmod_factor* LDL = nullptr;     // simplicial LDLᵀ fallback
  cholmod_sparse* A = nullptr;       // points to header once a pattern is set
  cholmod_sparse header{};
  // An owned copy of the pattern (CHOLMOD wants non-const pointers; the header points into it)
  // and, while a shifted factor stands in for K, the values of K for MINRES.
  UpperMatrix K;
  std::vector<double> shifted;       // K + σ diag|K|
  // stale: K is solved by MINRES preconditioned with the factor of an earlier matrix.
  enum class Active { none, llt, shifted, stale, ldlt, lu } active = Active::none;
  int age = 0;              // tangents the current factor has served after its own
  bool reusable = false;    // the current factor may precondition the next tangent
  int own_iterations = 0;                // MINRES iterations it took on its own tangent
  Eigen::SparseLU<Eigen::SparseMatrix<double>> lu;
  int n = 0;
  double shift_hint = 0.0;           // the σ of the last shifted factor
  int last_minres_iterations = 0;    // of the last MINRES with a shifted factor
  int skip_plain = 0;   // plain attempts still to skip (CholmodOptions::shifted_after_indefinite)
  long llt_attempts = 0;   // supernodal passes, failed ones included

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
    free_solve_workspace();
    if (L) cholmod_free_factor(&L, &common);
    if (permuted) cholmod_free_sparse(&permuted, &common);
    if (LDL) cholmod_free_factor(&LDL, &ldl_common);
    cholmod_finish(&common);
    cholmod_finish(&ldl_common);
  }

  // A CHOLMOD header over our own arrays (no copy of the values).
  void wrap(const UpperMatrix& M) {
    if (A && n == M.n && K.col_ptr == M.col_ptr) {
      A->x = const_cast<double*>(M.values.data());
      return;
    }
    // New pattern: drop the analyses.
    free_solve_workspace();
    if (L) cholmod_free_factor(&L, &common);
    if (permuted) cholmod_free_sparse(&permuted, &common);
    if (LDL) cholmod_free_factor(&LDL, &ldl_common);
    n = M.n;
    K.n = M.n;
    K.col_ptr = M.col_ptr;
    K.row_idx = M.row_idx;
    header = cholmod_sparse{};
    header.nrow = header.ncol = static_cast<size_t>(n);
    header.nzmax = K.row_idx.size();
    header.p = K.col_ptr.data();
    header.i = K.row_idx.data();
    header.x = const_cast<double*>(M.values.data());
    header.stype = 1;   // upper triangle stored
    header.itype = CHOLMOD_INT;
    header.xtype = CHOLMOD_REAL;
    header.dtype = CHOLMOD_DOUBLE;
    header.sorted = 1;
    header.packed = 1;
    A = &header;
  }

  // Chooses the ordering for K's pattern, builds tril(P K Pᵀ)'s pattern and the map into it, and
  // analyses that matrix as it stands (no ordering, no postorder: P has both already, so the
  // elimination tree and supernodes are those CHOLMOD finds for K with P).
  bool analyse() {
    const SerialOpenMP serial;
    cholmod_factor* ordered = cholmod_analyze(A, &common);
    if (!ordered) return false;
    ordering = ordered->ordering;
    const int* P = static_cast<const int*>(ordered->Perm);
    perm.assign(P, P + n);
    cholmod_free_factor(&ordered, &common);
    std::vector<int> inverse(n);
    for (int i = 0; i < n; ++i) inverse[perm[i]] = i;

    // Entry q of K (row r ≤ column c) lands in column min(r', c'), row max(r', c') of the
    // permuted matrix, r' = inverse[r]; rows sorted within each column.
    std::vector<std::vector<std::pair<int, int>>> columns(n);   // (row, q)
    for (int c = 0; c < n; ++c)
      for (int q = K.col_ptr[c]; q < K.col_ptr[c + 1]; ++q) {
        const int a = inverse[K.row_idx[q]], b = inverse[c];
        columns[std::min(a, b)].emplace_back(std::max(a, b), q);
      }
    const std::size_t nnz = K.row_idx.size();
    permuted = cholmod_allocate_sparse(n, n, nnz, /*sorted*/ 1, /*packed*/ 1, /*stype*/ -1,
                                       CHOLMOD_REAL, &common);
    if (!permuted) return false;
    int* Pp = static_cast<int*>(permuted->p);
    int* Pi = static_cast<int*>(permuted->i);
    to_permuted.assign(nnz, -1);
    Pp[0] = 0;
    for (int c = 0; c < n; ++c) {
      std::sort(columns[c].begin(), columns[c].end());
      int at = Pp[c];
      for (const auto& [row, q] : columns[c]) {
        Pi[at] = row;
        to_permuted[q] = at++;
      }
      Pp[c + 1] = at;
      std::vector<std::pair<int, int>>().swap(columns[c]);
    }

    const int methods = common.nmethods, method0 = common.method[0].ordering;
    const int postorder = common.postorder;
    common.nmethods = 1;
    common.method[0].ordering = CHOLMOD_NATURAL;
    common.postorder = false;
    L = cholmod_analyze(permuted, &common);
    common.nmethods = methods;
    common.method[0].ordering = method0;
    common.postorder = postorder;
    return L != nullptr;
  }

  // With regularize (CholmodOptions::regularize_pivots), *replaced gets the pivots replaced.
  bool factor_llt(const double* x, bool regularize = false, double floor = 0.0, int limit = 0,
                  int* replaced = nullptr) {
    double* values = static_cast<double*>(permuted->x);
    const std::size_t nnz = to_permuted.size();
    for (std::size_t q = 0; q < nnz; ++q) values[to_permuted[q]] = x[q];
    const SerialOpenMP serial;
    ++llt_attempts;
    PivotRegularization& reg = pivot_regularization;
    reg = PivotRegularization{regularize, floor, limit, 0};
    const int ok = cholmod_factorize(permuted, L, &common);
    if (replaced) *replaced = reg.replaced;
    reg.active = false;
    return ok && common.status == CHOLMOD_OK && L->minor == L->n;
  }

  // x = K⁻¹ b with the supernodal factor of P K Pᵀ (or of the shifted matrix).
  bool llt_solve(const double* b, double* x) {
    if (!solve_b && !(solve_b = cholmod_allocate_dense(n, 1, n, CHOLMOD_REAL, &common))) return false;
    double* pb = static_cast<double*>(solve_b->x);
    for (int i = 0; i < n; ++i) pb[i] = b[perm[i]];
    {
      const SerialOpenMP serial;
      if (!cholmod_solve2(CHOLMOD_A, L, solve_b, nullptr, &solve_x, nullptr, &solve_y, &solve_e, &common))
        return false;
    }
    const double* px = static_cast<const double*>(solve_x->x);
    for (int i = 0; i < n; ++i) x[perm[i]] = px[i];
    return true;
  }
  void free_solve_workspace() {
    for (cholmod_dense** d : {&solve_b, &solve_x, &solve_y, &solve_e})
      if (*d) cholmod_free_dense(d, &common);
  }

  bool factor_ldlt(double* x) {
    A->x = x;
    const SerialOpenMP serial;
    if (!LDL) LDL = cholmod_analyze(A, &ldl_common);
    return LDL && cholmod_factorize(A, LDL, &ldl_common) && ldl_common.status == CHOLMOD_OK &&
           LDL->minor == LDL->n;
  }

  bool factor_solve(cholmod_factor* F, cholmod_common* c, const double* b, double* x) {
    cholmod_dense* B = cholmod_allocate_dense(n, 1, n, CHOLMOD_REAL, c);
    if (!B) return false;
    std::memcpy(B->x, b, sizeof(double) * n);
    cholmod_dense* X = nullptr;
    {
      const SerialOpenMP serial;
      X = cholmod_solve(CHOLMOD_A, F, B, c);
    }
    cholmod_free_dense(&B, c);
    if (!X) return false;
    std::memcpy(x, X->x, sizeof(double) * n);
    cholmod_free_dense(&X, c);
    return true;
  }

  // Preconditioned MINRES for K x = b with the shifted factor as the (SPD) preconditioner, in the
  // form of Paige & Saunders (1975). Writes the last iterate to x_out, its relative true residual
  // to *relative_residual, and returns the iteration count.
  int minres(const double* b, double* x_out, double tolerance, int max_iterations,
             double* relative_residual) {
    std::vector<double> x(n, 0.0), r1(b, b + n), r2(b, b + n), y(n), v(n), w(n, 0.0), w1(n),
        w2(n, 0.0), Av(n);
    *relative_residual = 1.0;
    if (!llt_solve(r1.data(), y.data())) return 0;
    const double bnorm = std::sqrt(dot(r1, r1));
    if (bnorm == 0.0) {
      std::fill(x_out, x_out + n, 0.0);
      *relative_residual = 0.0;
      return 0;
    }
    const double beta1 = std::sqrt(std::max(dot(r1, y), 0.0));
    double beta = beta1, oldb = 0.0, dbar = 0.0, epsln = 0.0, phibar = beta1, cs = -1.0, sn = 0.0;
    int it = 0;
    auto true_residual = [&] {
      K.multiply(x.data(), Av.data());
      double s = 0.0;
      for (int i = 0; i < n; ++i) s += (b[i] - Av[i]) * (b[i] - Av[i]);
      return std::sqrt(s) / bnorm;
    };
    bool converged = false;
    while (it < max_iterations && beta > 0.0) {
      ++it;
      for (int i = 0; i < n; ++i) v[i] = y[i] / beta;
      K.multiply(v.data(), y.data());
      if (it >= 2)
        for (int i = 0; i < n; ++i) y[i] -= (beta / oldb) * r1[i];
      const double alfa = dot(v, y);
      for (int i = 0; i < n; ++i) y[i] -= (alfa / beta) * r2[i];
      r1.swap(r2);
      r2 = y;
      if (!llt_solve(r2.data(), y.data())) return it;
      oldb = beta;
      beta = std::sqrt(std::max(dot(r2, y), 0.0));
      const double oldeps = epsln;
      const double delta = cs * dbar + sn * alfa;
      const double gbar = sn * dbar - cs * alfa;
      epsln = sn * beta;
      dbar = -cs * beta;
      const double gamma = std::max(std::hypot(gbar, beta), 1e-300);
      cs = gbar / gamma;
      sn = beta / gamma;
      const double phi = cs * phibar;
      phibar = sn * phibar;
      w1.swap(w2);   // w1 <- w2
      w2.swap(w);    // w2 <- w
      for (int i = 0; i < n; ++i) {
        w[i] = (v[i] - oldeps * w1[i] - delta * w2[i]) / gamma;
        x[i] += phi * w[i];
      }
      // phibar is the preconditioned residual norm; confirm with the true residual.
      if (phibar <= tolerance * beta1) {
        *relative_residual = true_residual();
        if (*relative_residual <= tolerance) {
          converged = true;
          break;
        }
      }
    }
    if (!converged) *relative_residual = true_residual();
    std::copy(x.begin(), x.end(), x_out);
    return it;
  }
};

CholmodSolver::CholmodSolver(CholmodOptions options)
    : impl_(std::make_unique<Impl>()), options_(options) {
  impl_->shift_hint = options_.initial_shift;
}
CholmodSolver::~CholmodSolver() = default;

long CholmodSolver::llt_attempts() const { return impl_->llt_attempts; }

long CholmodSolver::factor_nonzeros() const {
  if (!impl_->L) return 0;
  return static_cast<long>(impl_->common.lnz);
}

// OpenBLAS's own query (its cblas.h, which CHOLMOD's build does not otherwise need).
extern "C" char* openblas_get_corename(void);

std::string blas_kernels() {
  const char* name = openblas_get_corename();
  return name && *name ? name : "unknown";
}

std::string CholmodSolver::ordering() const {
  if (!impl_->L) return "none";
  switch (impl_->ordering) {
    case CHOLMOD_NATURAL: return "natural";
    case CHOLMOD_AMD: return "AMD";
    case CHOLMOD_METIS: return "METIS";
    case CHOLMOD_NESDIS: return "NESDIS";
    case CHOLMOD_COLAMD: return "COLAMD";
    default: return "other";
  }
}

bool CholmodSolver::begin_factorization(const UpperMatrix& M) {
  Impl& s = *impl_;
  s.wrap(M);
  ++factorizations_;
  last_fallback_ = false;
  last_shift_ = 0.0;
  last_regularized_ = 0;
  message_.clear();
  if (!s.L) {
    if (!s.analyse()) {
      message_ = "CHOLMOD analysis failed (status " + std::to_string(s.common.status) + ")";
      return false;
    }
  }
  return true;
}

bool CholmodSolver::factorize(const UpperMatrix& M) {
  Impl& s = *impl_;
  const bool same_pattern = s.A && s.n == M.n && s.K.col_ptr == M.col_ptr && s.K.row_idx == M.row_idx;
  if (options_.reuse_factor && s.reusable && same_pattern && s.age < options_.reuse_max_age) {
    s.K.values = M.values;
    s.active = Impl::Active::stale;
    ++s.age;
    ++reused_;
    last_fallback_ = false;
    message_.clear();
    return true;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const bool ok = factorize_now(M);
  factorization_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  s.age = 0;
  s.own_iterations = 0;
  s.reusable = ok && (s.active == Impl::Active::llt || s.active == Impl::Active::shifted);
  return ok;
}

bool CholmodSolver::factorize_now(const UpperMatrix& M) {
  if (!begin_factorization(M)) return false;
  Impl& s = *impl_;
  double* values = const_cast<double*>(M.values.data());
  bool skipped = false;
  if (options_.regularize_pivots) {
    // One pass: the plain factor where K is positive definite, else that of K + E (options);
    // the pass fails where more pivots than the limit would be replaced.
    int replaced = 0;
    if (s.factor_llt(values, true, options_.pivot_floor, options_.max_regularized_pivots, &replaced)) {
      if (replaced > 0) {
        last_fallback_ = true;
        ++fallbacks_;
        last_regularized_ = replaced;
        s.K.values = M.values;   // K itself for MINRES
      }
      s.active = replaced > 0 ? Impl::Active::shifted : Impl::Active::llt;
      return true;
    }
  } else if (s.skip_plain > 0) {
    --s.skip_plain;
    skipped = true;
  } else if (s.factor_llt(values)) {
    s.active = Impl::Active::llt;
    return true;
  }
  last_fallback_ = true;
  ++fallbacks_;

  // Not positive definite: factor K + σ diag|K| for the smallest σ of a geometric sequence that
  // makes it so, and keep K for MINRES.
  s.K.values = M.values;
  // The sequence starts at the last σ that worked, or a decade below it where MINRES with that σ
  // took more than about half a factorization: a smaller σ preconditions better, which may pay
  // for a failed attempt (nearly a whole factorization: the failing pivot is in the last
  // supernodes). Counted in iterations, not timed, so that the Newton path is deterministic.
  const double sigma0 = s.last_minres_iterations > kSlowMinres
                            ? std::max(s.shift_hint / 10.0, 1e-10)
                            : s.shift_hint;
  if (factor_smallest_shift(M, sigma0)) {
    s.active = Impl::Active::shifted;
    if (!skipped && !options_.regularize_pivots) s.skip_plain = options_.shifted_after_indefinite;
    s.shift_hint = last_shift_;
    s.A->x = values;
    return true;
  }
  s.A->x = values;
  // Even a large shift did not give a positive definite matrix: LDLᵀ without pivoting.
  if (s.factor_ldlt(values)) {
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
  message_ = "tangent is singular: Cholesky, shifted Cholesky, LDL^T and LU all failed";
  return false;
}

bool CholmodSolver::factor_smallest_shift(const UpperMatrix& M, double sigma0) {
  Impl& s = *impl_;
  s.shifted = M.values;
  std::vector<double> diagonal(M.n);
  double mean = 0.0;
  for (int j = 0; j < M.n; ++j) {
    diagonal[j] = std::abs(M.values[M.col_ptr[j + 1] - 1]);   // the diagonal ends each column
    mean += diagonal[j] / M.n;
  }
  for (double& d : diagonal)
    if (d == 0.0) d = mean > 0.0 ? mean : 1.0;
  for (double sigma = sigma0; sigma <= options_.max_shift; sigma *= 10.0) {
    for (int j = 0; j < M.n; ++j) {
      const int p = M.col_ptr[j + 1] - 1;
      s.shifted[p] = M.values[p] + sigma * diagonal[j];
    }
    if (s.factor_llt(s.shifted.data())) {
      last_shift_ = sigma;
      return true;
    }
  }
  return false;
}

bool CholmodSolver::factorize_shifted(const UpperMatrix& M, double min_shift) {
  const auto t0 = std::chrono::steady_clock::now();
  Impl& s = *impl_;
  s.reusable = false;
  if (!begin_factorization(M)) return false;
  double* values = const_cast<double*>(M.values.data());
  const bool ok = factor_smallest_shift(M, std::max(min_shift, 1e-12));
  s.A->x = values;
  factorization_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!ok) {
    s.active = Impl::Active::none;
    message_ = "no shift up to " + std::to_string(options_.max_shift) +
               " makes the pseudo-transient matrix positive definite";
    return false;
  }
  if (last_shift_ > min_shift * (1.0 + 1e-12)) {
    last_fallback_ = true;
    ++fallbacks_;
  }
  s.active = Impl::Active::llt;   // the factor is the step's own matrix
  return true;
}

int CholmodSolver::counted_minres(const double* b, double* x, double tolerance, int max_iterations,
                                  double* relative_residual) {
  const int iterations = impl_->minres(b, x, tolerance, max_iterations, relative_residual);
  minres_iterations_ += iterations;
  return iterations;
}

bool CholmodSolver::solve(const double* b, double* x, double relative_tolerance) {
  Impl& s = *impl_;
  switch (s.active) {
    case Impl::Active::none: return false;
    case Impl::Active::lu: {
      Eigen::Map<const Eigen::VectorXd> bb(b, s.n);
      Eigen::Map<Eigen::VectorXd>(x, s.n) = s.lu.solve(bb);
      return s.lu.info() == Eigen::Success;
    }
    case Impl::Active::llt: return s.llt_solve(b, x);
    case Impl::Active::ldlt: return s.factor_solve(s.LDL, &s.ldl_common, b, x);
    case Impl::Active::stale: {
      // Worth running while cheaper than factoring this tangent and solving with the new factor.
      // A factorization costs CHOLMOD's flop count of it; a MINRES iteration a pair of triangular
      // solves (4 nnz(L) flops) and a product with K (4 nnz(K)). Counted, not timed, so that the
      // Newton path does not depend on the machine's speed.
      const double per_iteration = 4.0 * s.common.lnz + 4.0 * static_cast<double>(s.K.row_idx.size());
      const double factor_iterations =
          s.common.fl > 0.0 && per_iteration > 0.0 ? s.common.fl / per_iteration : 10.0;
      const int budget = std::min(options_.reuse_max_iterations,
                                  s.own_iterations + static_cast<int>(factor_iterations));
      const double tolerance = std::max(options_.reuse_tolerance, relative_tolerance);
      double residual = 1.0;
      const int iterations = counted_minres(b, x, tolerance, budget, &residual);
      if (residual <= tolerance) {
        if (iterations > s.own_iterations + 0.5 * factor_iterations) s.reusable = false;
        return true;
      }
      // The old factor no longer fits: factor this tangent (K is held in s.K) and solve again.
      s.reusable = false;
      return factorize(s.K) && solve(b, x, relative_tolerance);
    }
    case Impl::Active::shifted: {
      double residual = 1.0;
      s.own_iterations = counted_minres(b, x, std::max(options_.minres_tolerance, relative_tolerance),
                                      options_.minres_max_iterations, &residual);
      s.last_minres_iterations = s.own_iterations;
      // Far from equilibrium a strongly indefinite tangent needs a large shift and MINRES would
      // take hundreds of iterations; an approximate step whose linear residual is a fraction of
      // ‖b‖ is an inexact Newton step (Dembo, Eisenstat & Steihaug 1982) and is taken as it is.
      // Near equilibrium the shift is small and MINRES reaches the full tolerance, so the final
      // iterations stay quadratic.
      if (residual <= options_.inexact_tolerance) return true;
      if (s.n > options_.ldlt_max_equations) {
        ++damped_steps_;
        return s.llt_solve(b, x);
      }
      // MINRES stalled: factor K itself with LDLᵀ from now on.
      const double* keep = static_cast<const double*>(s.A->x);
      const bool ok = s.factor_ldlt(s.K.values.data());
      s.A->x = const_cast<double*>(keep);
      if (!ok) {
        message_ = "shifted MINRES did not converge and LDL^T failed";
        s.active = Impl::Active::none;
        return false;
      }
      s.active = Impl::Active::ldlt;
      return s.factor_solve(s.LDL, &s.ldl_common, b, x);
    }
  }
  return false;
}

bool solve_with_bounded_entry(CholmodSolver& solver, long n, const double* b, double* x, int row,
                              double bound, bool* limited, double relative_tolerance) {
  if (limited) *limited = false;
  if (!solver.solve(b, x, relative_tolerance)) return false;
  if (row < 0 || row >= n || !(bound > 0.0) || std::abs(x[row]) <= bound) return true;
  Eigen::VectorXd e = Eigen::VectorXd::Zero(n), y(n);
  e[row] = 1.0;
  if (!solver.solve(e.data(), y.data(), relative_tolerance) || !y.allFinite() || y[row] == 0.0)
    return false;
  const double target = std::copysign(bound, x[row]);
  const double s = (target - x[row]) / y[row];
  Eigen::Map<Eigen::VectorXd>(x, n) += s * y;
  x[row] = target;   // exact, not up to rounding
  if (limited) *limited = true;
  return true;
}

}  // namespace prestretch::fe
