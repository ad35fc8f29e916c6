#pragma once
// Sparse symmetric direct solver for the tangent: CHOLMOD supernodal Cholesky (LLᵀ) with a
// fill-reducing ordering (AMD, METIS when it fills less), symbolic analysis once per pattern,
// numeric factorization per Newton iteration.
//
// A tangent that is not positive definite (soft muscle under large active stress: the geometric
// and volumetric terms outweigh μ = 0.015 MPa) is still solved: the supernodal Cholesky factors
// the diagonally shifted matrix K + σ diag|K|, for the smallest σ of a decade sequence that makes
// it positive definite, and preconditioned MINRES (Paige & Saunders 1975) solves K x = b with
// that factor as the preconditioner. Only eigenvalues of K below about σ stay far from 1 in the
// preconditioned spectrum, so near equilibrium (small σ) MINRES converges in 10–30 iterations,
// each a pair of triangular solves. Far from equilibrium it may stop early; a step whose linear
// residual is below `inexact_tolerance` is taken as an inexact Newton step. Otherwise a
// simplicial LDLᵀ of CHOLMOD and then Eigen's SparseLU are the last resorts (an order of magnitude
// slower than the supernodal factorization at 50k tets: no dense kernels).
//
// Factor reuse: consecutive Newton tangents differ little, so the factor of one is a good
// preconditioner for the next. With `reuse_factor`, factorize() may keep the last factor and
// solve() runs MINRES on the new tangent with it; when that does not reach `reuse_tolerance`
// within `reuse_max_iterations`, the tangent is factored after all and solved as usual. One
// MINRES iteration costs a pair of triangular solves (0.05 s with the 25.7 M factor at 45k tets),
// a factorization 0.8 s or more, so a reuse pays off while MINRES needs fewer than about ten.
#include <memory>
#include <string>

#include "fe_backend/fe/assembly.hpp"

namespace prestretch::fe {

struct CholmodOptions {
  double minres_tolerance = 1e-10;   // relative residual of a shifted-preconditioned solve
  int minres_max_iterations = 30;    // each one a pair of triangular solves
  double inexact_tolerance = 0.1;    // accepted relative residual when MINRES stops early
  double initial_shift = 1e-4;       // σ of the first shifted factorization, relative to |K_ii|
  double max_shift = 10.0;
  // When MINRES stops above inexact_tolerance: up to this many equations the simplicial LDLᵀ
  // gives the exact Newton step; above it (22 s per LDLᵀ at 50k tets against 0.8 s for the
  // supernodal LLᵀ) the step is (K + σ diag|K|)⁻¹ b from the shifted factor already at hand, a
  // damped step along a descent direction of the potential energy (the matrix is positive
  // definite) that the pseudo-transient continuation of the nonlinear solver builds on.
  int ldlt_max_equations = 10000;
  // After a tangent that was not positive definite, this many following factorizations go
  // straight to the shifted matrix: a plain attempt costs nearly a whole factorization before it
  // meets the failing pivot, but where the next tangent is positive definite after all, the
  // skip replaces its exact solve by MINRES (docs/fe.md §3 measures both).
  int shifted_after_indefinite = 0;
  // Regularized pivots: the supernodal factorization of K replaces each pivot d ≤ ε|a_jj| of a
  // supernode's diagonal block (a_jj the entry as the block comes in) by max(|d|, ε|a_jj|) and
  // goes on (cholmod_solver.cpp, dpotrf_), so one pass gives the
  // Cholesky factor of K + E, E diagonal with r nonzeros (r the pivots replaced; the block is
  // first factored as it is and only redone where that fails, so positive definite tangents get
  // the plain factor bit for bit). MINRES with that factor as the preconditioner meets an
  // operator P⁻¹K that differs from the identity in a subspace of rank r and converges in r + 1
  // iterations in exact arithmetic, however large E. An indefinite tangent with a few negative
  // eigenvalues then costs one factorization and a few MINRES iterations, against a failed
  // attempt, the shifted factorizations of the σ sequence and MINRES with a preconditioner that
  // σ diag|K| spoils for every row (σ up to 10 on the elbow model, docs/fe.md §3). Where more
  // than `max_regularized_pivots` are replaced, or the pass fails, the uniform shift follows.
  // With it, shifted_after_indefinite has no use and is ignored.
  bool regularize_pivots = false;
  int max_regularized_pivots = 16;
  double pivot_floor = 1e-8;   // ε
  // Factor reuse (above). A reused MINRES may run as long as it is cheaper than a new factor:
  // the iterations the factor needed on its own tangent plus (last factorization time) / (time
  // per MINRES iteration), measured as the solver runs, at most reuse_max_iterations. When it
  // needed more than half of that extra budget the next tangent is factored. A factor serves at
  // most reuse_max_age tangents after its own.
  bool reuse_factor = false;
  double reuse_tolerance = 1e-9;
  int reuse_max_iterations = 60;
  int reuse_max_age = 4;
};

class CholmodSolver {
 public:
  explicit CholmodSolver(CholmodOptions options = {});
  ~CholmodSolver();
  CholmodSolver(const CholmodSolver&) = delete;
  CholmodSolver& operator=(const CholmodSolver&) = delete;

  // Factorizes A (upper triangle). The first call analyses the pattern; later calls with the same
  // pattern reuse the analysis. Returns false (with message()) when every method failed. With
  // reuse_factor it may only take A's values and keep the last factor (reused_factors()).
  bool factorize(const UpperMatrix& A);
  // Factorizes A + σ diag|A| for the smallest σ of the decade sequence σ_min, 10 σ_min, ... that
  // makes it positive definite, and solves with that matrix itself (no MINRES): the linear
  // system of a pseudo-transient step (see solver.hpp). last_shift() gives the σ used; a σ above
  // σ_min counts as a fallback. Returns false when no σ up to max_shift is positive definite.
  bool factorize_shifted(const UpperMatrix& A, double min_shift);
  // x = A⁻¹ b with the last factorization (the shifted matrix after factorize_shifted). Where A
  // is solved by MINRES (a shifted or reused factor), a `relative_tolerance` above the options'
  // tolerance asks for no more than ‖b − A x‖₂ ≤ relative_tolerance ‖b‖₂: the forcing term of an
  // inexact Newton step (solver.cpp). 0: the options' tolerances.
  bool solve(const double* b, double* x, double relative_tolerance = 0.0);

  int factorizations() const { return factorizations_; }   // numeric factorizations done
  int reused_factors() const { return reused_; }           // tangents solved with an older factor
  double factorization_seconds() const { return factorization_seconds_; }
  int fallbacks() const { return fallbacks_; }       // factorizations that were not a plain LLᵀ
  bool last_was_fallback() const { return last_fallback_; }
  double last_shift() const { return last_shift_; }  // σ of the last factorization (0: none)
  long minres_iterations() const { return minres_iterations_; }   // total over all solves
  int damped_steps() const { return damped_steps_; }  // shifted solves taken for a stalled MINRES
  // Pivots the last factorization replaced (CholmodOptions::regularize_pivots).
  int last_regularized_pivots() const { return last_regularized_; }
  long llt_attempts() const;   // supernodal passes, failed ones included
  const std::string& message() const { return message_; }
  long factor_nonzeros() const;                       // nnz(L) of the Cholesky factor
  std::string ordering() const;                       // ordering CHOLMOD chose

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  CholmodOptions options_;
  int factorizations_ = 0, fallbacks_ = 0, reused_ = 0;
  double factorization_seconds_ = 0.0;
  bool last_fallback_ = false;
  double last_shift_ = 0.0;
  long minres_iterations_ = 0;
  int damped_steps_ = 0;
  int last_regularized_ = 0;
  std::string message_;

  bool factorize_now(const UpperMatrix& M);
  // MINRES with the current factor as preconditioner; counts its iterations.
  int counted_minres(const double* b, double* x, double tolerance, int max_iterations,
                     double* relative_residual);
  // Points CHOLMOD at A, resets the per-factorization state and analyses a new pattern.
  bool begin_factorization(const UpperMatrix& M);
  // Factors A + σ diag|A| for the smallest σ = σ_0 10^k ≤ max_shift that is positive definite.
  bool factor_smallest_shift(const UpperMatrix& M, double sigma0);
};

// The solution of A x = b (n equations, last factorization of `solver`) in every row but `row`,
// with x[row] held to ±bound where the plain solution exceeds it: x = A⁻¹b + s A⁻¹e_row, s such
// that x[row] = ±bound, which is exact in the other rows because A(A⁻¹e_row) = e_row. For a
// Newton step it is the step of the other unknowns for a limited change of one: the hinge angle
// of a forearm whose condensed stiffness is a few N·mm/deg (docs/fe.md §4). One more solve with
// the factor at hand where the bound acts. *limited (optional) tells whether it did. Returns false
// when a solve fails or A⁻¹ has no entry at (row, row).
bool solve_with_bounded_entry(CholmodSolver& solver, long n, const double* b, double* x, int row,
                              double bound, bool* limited = nullptr,
                              double relative_tolerance = 0.0);

// OpenBLAS's name for the kernels it chose for this CPU ("Haswell", "SkylakeX", ...; the
// environment variable OPENBLAS_CORETYPE chooses others when the library loads). The
// factorization spends most of its time in them, and their rounding is part of every Newton
// path: counts of Newton iterations repeat only with the same kernels (docs/arm.md, "The BLAS
// kernels").
std::string blas_kernels();

}  // namespace prestretch::fe
