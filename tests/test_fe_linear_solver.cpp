// The tangent's linear solver: supernodal Cholesky for positive definite matrices, for
// indefinite ones the shifted Cholesky preconditioning MINRES, and the shifted matrix of a
// pseudo-transient step, each checked against a dense LU of the same matrix (Eigen's
// PartialPivLU, an independent method).
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <thread>
#include <vector>

#ifdef PRESTRETCH_HAVE_OPENMP
#include <omp.h>
#endif

#include "fe_backend/fe/cholmod_solver.hpp"

using namespace prestretch::fe;

namespace {

// Upper triangle of the 3-D 7-point Laplacian on an m³ grid plus `shift`·I: positive definite
// for shift > 0, indefinite with a few negative eigenvalues for shift slightly below −λ_min
// (λ_min = 6 − 6 cos(π/(m+1)), m = 8: 0.3618).
UpperMatrix grid_laplacian(int m, double shift) {
  UpperMatrix A;
  A.n = m * m * m;
  A.col_ptr.assign(A.n + 1, 0);
  auto id = [m](int i, int j, int k) { return (k * m + j) * m + i; };
  for (int k = 0; k < m; ++k)
    for (int j = 0; j < m; ++j)
      for (int i = 0; i < m; ++i) {
        const int c = id(i, j, k);
        // Rows above the diagonal in this column, ascending: (k−1), (j−1), (i−1), then c.
        if (k > 0) A.row_idx.push_back(id(i, j, k - 1)), A.values.push_back(-1.0);
        if (j > 0) A.row_idx.push_back(id(i, j - 1, k)), A.values.push_back(-1.0);
        if (i > 0) A.row_idx.push_back(id(i - 1, j, k)), A.values.push_back(-1.0);
        A.row_idx.push_back(c);
        A.values.push_back(6.0 + shift);
        A.col_ptr[c + 1] = static_cast<int>(A.row_idx.size());
      }
  return A;
}

Eigen::VectorXd random_vector(int n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = g(rng);
  return v;
}

double relative_error(const UpperMatrix& A, const Eigen::VectorXd& x, const Eigen::VectorXd& b) {
  const Eigen::VectorXd reference = A.dense().partialPivLu().solve(b);
  return (x - reference).norm() / reference.norm();
}

}  // namespace

TEST(FeLinearSolver, PositiveDefiniteUsesPlainCholesky) {
  const UpperMatrix A = grid_laplacian(8, 0.01);
  const Eigen::VectorXd b = random_vector(A.n, 1);
  Eigen::VectorXd x(A.n);
  CholmodSolver solver;
  ASSERT_TRUE(solver.factorize(A));
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_FALSE(solver.last_was_fallback());
  EXPECT_EQ(solver.last_shift(), 0.0);
  EXPECT_GT(solver.factor_nonzeros(), A.nonzeros());
  EXPECT_LT(relative_error(A, x, b), 1e-10);
}

#ifdef PRESTRETCH_HAVE_OPENMP
// The solver makes OpenMP regions inactive while CHOLMOD runs (its regions have a fixed thread
// count) and must give the caller's setting back, also when solver threads overlap.
TEST(FeLinearSolver, OpenMpSettingIsRestoredAfterOverlappingSolves) {
  omp_set_max_active_levels(3);
  const UpperMatrix A = grid_laplacian(8, 0.01);
  std::vector<std::thread> threads;
  std::vector<double> errors(3, 1.0);
  for (int t = 0; t < 3; ++t)
    threads.emplace_back([&, t] {
      const Eigen::VectorXd b = random_vector(A.n, 10 + t);
      Eigen::VectorXd x(A.n);
      for (int k = 0; k < 3; ++k) {
        CholmodSolver solver;
        if (solver.factorize(A) && solver.solve(b.data(), x.data())) errors[t] = relative_error(A, x, b);
      }
    });
  for (auto& th : threads) th.join();
  for (const double e : errors) EXPECT_LT(e, 1e-10);
  EXPECT_EQ(omp_get_max_active_levels(), 3);
}
#endif

TEST(FeLinearSolver, IndefiniteSolvedByShiftedCholeskyAndMinres) {
  // m = 8: eigenvalues Σ_d (2 − 2 cos(π k_d / 9)), the smallest 0.3618 (k = 1,1,1), the next
  // 0.7091 (three-fold). A shift of −0.5 leaves exactly one negative eigenvalue (−0.138); all
  // others are ≥ 0.209.
  const UpperMatrix A = grid_laplacian(8, -0.5);
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(A.dense());
  ASSERT_NEAR(eig.eigenvalues()[0], -0.1382, 1e-4);
  ASSERT_NEAR(eig.eigenvalues()[1], 0.2091, 1e-4);
  const Eigen::VectorXd b = random_vector(A.n, 2);
  Eigen::VectorXd x(A.n);
  CholmodOptions options;
  options.shifted_after_indefinite = 2;
  CholmodSolver solver(options);
  ASSERT_TRUE(solver.factorize(A));
  EXPECT_TRUE(solver.last_was_fallback());
  EXPECT_GT(solver.last_shift(), 0.0);
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_GT(solver.minres_iterations(), 0);
  EXPECT_LE(solver.minres_iterations(), 30);
  EXPECT_LT(relative_error(A, x, b), 1e-8);
  // With shifted_after_indefinite = 2 the next two tangents of the pattern go straight to the
  // shifted factor (and MINRES still solves them exactly); the third gets the plain
  // factorization again.
  const UpperMatrix B = grid_laplacian(8, 0.5);
  for (int k = 0; k < 2; ++k) {
    ASSERT_TRUE(solver.factorize(B));
    EXPECT_TRUE(solver.last_was_fallback());
    ASSERT_TRUE(solver.solve(b.data(), x.data()));
    EXPECT_LT(relative_error(B, x, b), 1e-9);
  }
  ASSERT_TRUE(solver.factorize(B));
  EXPECT_FALSE(solver.last_was_fallback());
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_LT(relative_error(B, x, b), 1e-10);
  EXPECT_EQ(solver.fallbacks(), 3);
  EXPECT_EQ(solver.factorizations(), 4);
}

TEST(FeLinearSolver, ManyNegativeEigenvaluesStillSolvedExactly) {
  // Shift −3: about a third of the spectrum is negative. MINRES with the shifted preconditioner
  // cannot reach 1e-10 in its 30 iterations, so the solver must either return an inexact step
  // within the accepted residual or fall back to LDLᵀ, which is exact.
  const UpperMatrix A = grid_laplacian(6, -3.0);
  const Eigen::VectorXd b = random_vector(A.n, 3);
  Eigen::VectorXd x(A.n);
  CholmodOptions options;
  options.inexact_tolerance = 1e-12;   // demand an exact answer: forces the LDLᵀ fallback
  CholmodSolver solver(options);
  ASSERT_TRUE(solver.factorize(A));
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_LT(relative_error(A, x, b), 1e-8);
}

TEST(FeLinearSolver, PseudoTransientSolvesTheShiftedMatrix) {
  // The pseudo-transient step solves (A + σ diag|A|) x = b with σ ≥ σ_min; the diagonal of the
  // grid Laplacian with shift s is 6 + s, so the reference is the dense LU of A + σ (6 + s) I.
  const Eigen::VectorXd b = random_vector(512, 4);
  Eigen::VectorXd x(512);
  CholmodSolver solver;
  // Positive definite: the requested σ is used as it is.
  const UpperMatrix spd = grid_laplacian(8, 0.5);
  ASSERT_TRUE(solver.factorize_shifted(spd, 0.01));
  EXPECT_DOUBLE_EQ(solver.last_shift(), 0.01);
  EXPECT_FALSE(solver.last_was_fallback());
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  Eigen::MatrixXd shifted = spd.dense() + 0.01 * 6.5 * Eigen::MatrixXd::Identity(512, 512);
  EXPECT_LT((x - shifted.partialPivLu().solve(b)).norm() / x.norm(), 1e-10);
  // Indefinite (one eigenvalue −0.138, diagonal 5.5): σ = 1e-3 (+0.0055) and 1e-2 (+0.055)
  // leave it negative; 1e-1 (+0.55) is the first positive definite shift of the sequence.
  const UpperMatrix indefinite = grid_laplacian(8, -0.5);
  ASSERT_TRUE(solver.factorize_shifted(indefinite, 1e-3));
  EXPECT_NEAR(solver.last_shift(), 0.1, 1e-12);
  EXPECT_TRUE(solver.last_was_fallback());
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  shifted = indefinite.dense() + 0.1 * 5.5 * Eigen::MatrixXd::Identity(512, 512);
  EXPECT_LT((x - shifted.partialPivLu().solve(b)).norm() / x.norm(), 1e-10);
  EXPECT_EQ(solver.minres_iterations(), 0);   // the shifted matrix is the system: no Krylov
}

TEST(FeLinearSolver, StalledMinresOnALargeSystemTakesTheShiftedStep) {
  // Above ldlt_max_equations a MINRES that stops early returns (A + σ diag|A|)⁻¹ b, the damped
  // step from the shifted factor, instead of paying for a simplicial LDLᵀ.
  const UpperMatrix A = grid_laplacian(6, -3.0);   // a third of the spectrum negative
  const Eigen::VectorXd b = random_vector(A.n, 5);
  Eigen::VectorXd x(A.n);
  CholmodOptions options;
  options.inexact_tolerance = 1e-12;
  options.ldlt_max_equations = 100;   // A has 216
  CholmodSolver solver(options);
  ASSERT_TRUE(solver.factorize(A));
  const double sigma = solver.last_shift();
  ASSERT_GT(sigma, 0.0);
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_EQ(solver.damped_steps(), 1);
  const Eigen::MatrixXd shifted =
      A.dense() + sigma * 3.0 * Eigen::MatrixXd::Identity(A.n, A.n);   // diag |6 − 3| = 3
  EXPECT_LT((x - shifted.partialPivLu().solve(b)).norm() / x.norm(), 1e-10);
  // The shifted matrix is positive definite, so x is a descent direction: bᵀx > 0.
  EXPECT_GT(b.dot(x), 0.0);
}

TEST(FeLinearSolver, ReusedFactorPreconditionsTheNextTangent) {
  // With reuse_factor the factor of A serves a nearby B through MINRES: B's solve must match the
  // dense LU of B (not of A) with no new factorization. A far-away C (shift −2.9: a third of the
  // spectrum negative) defeats the stale factor within a 10-iteration budget: it is factored
  // after all, and solved to the same accuracy.
  CholmodOptions options;
  options.reuse_factor = true;
  options.reuse_max_iterations = 10;
  options.inexact_tolerance = 1e-12;   // C's own solve exact (LDLᵀ), as in the test above
  CholmodSolver solver(options);
  const Eigen::VectorXd b = random_vector(512, 6);
  Eigen::VectorXd x(512);
  const UpperMatrix A = grid_laplacian(8, 0.50);
  ASSERT_TRUE(solver.factorize(A));
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_EQ(solver.factorizations(), 1);

  const UpperMatrix B = grid_laplacian(8, 0.52);
  ASSERT_TRUE(solver.factorize(B));
  EXPECT_EQ(solver.factorizations(), 1);
  EXPECT_EQ(solver.reused_factors(), 1);
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_LT(relative_error(B, x, b), 1e-8);
  EXPECT_GT(solver.minres_iterations(), 0);
  // The spectrum of A⁻¹B lies in [(λ+6.52)/(λ+6.5)] ⊂ [1, 1.03]: a few iterations suffice.
  EXPECT_LE(solver.minres_iterations(), 8);

  const UpperMatrix C = grid_laplacian(8, -2.9);   // (−3 makes it singular at m = 8)
  ASSERT_TRUE(solver.factorize(C));
  EXPECT_EQ(solver.reused_factors(), 2);
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_LT(relative_error(C, x, b), 1e-8);
  EXPECT_EQ(solver.factorizations(), 2);   // C was factored inside the solve
}

TEST(FeLinearSolver, ReuseIsOffByDefault) {
  CholmodSolver solver;
  ASSERT_TRUE(solver.factorize(grid_laplacian(6, 0.50)));
  ASSERT_TRUE(solver.factorize(grid_laplacian(6, 0.52)));
  EXPECT_EQ(solver.factorizations(), 2);
  EXPECT_EQ(solver.reused_factors(), 0);
}

// The bounded step: against the dense solve with that entry moved to the right-hand side (the
// other rows solved for x[row] = ±bound), and untouched where the plain solution is within bound.
TEST(FeLinearSolver, BoundedEntrySolvesTheOtherRowsExactly) {
  const UpperMatrix A = grid_laplacian(6, 0.2);
  const Eigen::MatrixXd D = A.dense();
  const Eigen::VectorXd b = random_vector(A.n, 7);
  const Eigen::VectorXd plain = D.partialPivLu().solve(b);
  const int row = 100;
  CholmodSolver solver;
  ASSERT_TRUE(solver.factorize(A));
  for (const double bound : {0.5 * std::abs(plain[row]), 2.0 * std::abs(plain[row])}) {
    Eigen::VectorXd x(A.n);
    bool limited = true;
    ASSERT_TRUE(solve_with_bounded_entry(solver, A.n, b.data(), x.data(), row, bound, &limited));
    if (bound > std::abs(plain[row])) {
      EXPECT_FALSE(limited);
      EXPECT_LT((x - plain).norm() / plain.norm(), 1e-10);
      continue;
    }
    EXPECT_TRUE(limited);
    const double fixed = std::copysign(bound, plain[row]);
    EXPECT_EQ(x[row], fixed);
    // Reference: rows ≠ row of D x = b with x[row] = fixed, an independent dense solve.
    std::vector<int> keep;
    for (int i = 0; i < A.n; ++i)
      if (i != row) keep.push_back(i);
    Eigen::MatrixXd Dr(keep.size(), keep.size());
    Eigen::VectorXd br(keep.size());
    for (std::size_t i = 0; i < keep.size(); ++i) {
      br[i] = b[keep[i]] - D(keep[i], row) * fixed;
      for (std::size_t j = 0; j < keep.size(); ++j) Dr(i, j) = D(keep[i], keep[j]);
    }
    const Eigen::VectorXd xr = Dr.partialPivLu().solve(br);
    double err = 0.0;
    for (std::size_t i = 0; i < keep.size(); ++i) err = std::max(err, std::abs(x[keep[i]] - xr[i]));
    EXPECT_LT(err, 1e-10 * xr.cwiseAbs().maxCoeff());
  }
}

TEST(FeLinearSolver, RegularizedPivotsFactorOnceAndMinresNeedsRankPlusOne) {
  // The grid Laplacian + 0.5 I with the diagonal of one node at −10: one negative eigenvalue,
  // its mode held by that node (as a node pushed through a contact surface holds the arm's). The
  // regularized pass replaces that pivot alone and gives the factor of K + E, E diagonal of
  // rank r = 1, so that the preconditioned operator is the identity but for a rank-one part:
  // MINRES converges in r + 1 = 2 iterations (in exact arithmetic; one more is allowed for
  // rounding). The uniform shift needs a failed pass and shifted ones, and more MINRES
  // iterations, for the same solution.
  UpperMatrix A = grid_laplacian(8, 0.5);
  const int node = 200;
  A.values[A.col_ptr[node + 1] - 1] = -10.0;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(A.dense());
  ASSERT_LT(eig.eigenvalues()[0], 0.0);
  ASSERT_GT(eig.eigenvalues()[1], 0.0);
  const Eigen::VectorXd b = random_vector(A.n, 8);
  Eigen::VectorXd x(A.n), y(A.n);
  CholmodOptions options;
  options.regularize_pivots = true;
  CholmodSolver solver(options);
  ASSERT_TRUE(solver.factorize(A));
  EXPECT_EQ(solver.llt_attempts(), 1);
  EXPECT_TRUE(solver.last_was_fallback());
  EXPECT_EQ(solver.last_shift(), 0.0);
  EXPECT_EQ(solver.last_regularized_pivots(), 1);
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_LE(solver.minres_iterations(), 3);
  EXPECT_LT(relative_error(A, x, b), 1e-9);

  CholmodSolver uniform;   // the default: the σ sequence
  ASSERT_TRUE(uniform.factorize(A));
  ASSERT_TRUE(uniform.solve(b.data(), y.data()));
  EXPECT_GT(uniform.last_shift(), 0.0);
  EXPECT_GE(uniform.llt_attempts(), 2);
  EXPECT_GT(uniform.minres_iterations(), solver.minres_iterations());
  EXPECT_LT(relative_error(A, y, b), 1e-7);   // MINRES to its 1e-10 residual
  std::printf("regularized: 1 pass, %ld MINRES iterations; uniform shift: %ld passes, %ld MINRES "
              "iterations\n", solver.minres_iterations(), uniform.llt_attempts(), uniform.minres_iterations());
}

TEST(FeLinearSolver, RegularizedPivotsInOneDenseBlockOfSeveralPanels) {
  // A dense 100 × 100 matrix is one supernode: dpotrf gets all of it, and the regularized kernel
  // runs in four panels of 32 columns with the trailing updates between them. A diagonally
  // dominant random matrix with two diagonal entries turned negative has two negative
  // eigenvalues, held by those rows; the pass replaces their two pivots, in the first and the
  // third panel. The replaced pivots form a diagonal E only if the panels and the trailing
  // updates are right, which MINRES in r + 1 = 3 iterations (one more for rounding) shows.
  const int n = 100;
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::MatrixXd D = Eigen::MatrixXd::Zero(n, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < j; ++i) D(i, j) = D(j, i) = u(rng);
  for (int i = 0; i < n; ++i) D(i, i) = D.row(i).cwiseAbs().sum() + 1.0;
  for (const int i : {5, 70}) D(i, i) = -D(i, i);
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(D);
  ASSERT_LT(eig.eigenvalues()[1], 0.0);
  ASSERT_GT(eig.eigenvalues()[2], 0.0);
  UpperMatrix A;
  A.n = n;
  A.col_ptr.push_back(0);
  for (int j = 0; j < n; ++j) {
    for (int i = 0; i <= j; ++i) {
      A.row_idx.push_back(i);
      A.values.push_back(D(i, j));
    }
    A.col_ptr.push_back(static_cast<int>(A.row_idx.size()));
  }
  const Eigen::VectorXd b = random_vector(n, 10);
  Eigen::VectorXd x(n);
  CholmodOptions options;
  options.regularize_pivots = true;
  CholmodSolver solver(options);
  ASSERT_TRUE(solver.factorize(A));
  EXPECT_EQ(solver.last_regularized_pivots(), 2);
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_LE(solver.minres_iterations(), 4);
  EXPECT_LT(relative_error(A, x, b), 1e-9);
}

TEST(FeLinearSolver, RegularizedPivotsLeaveAPositiveDefiniteFactorBitForBit) {
  // Where K is positive definite the regularized pass is LAPACK's own factorization: the same
  // solution to the last bit as without the option, no MINRES.
  const UpperMatrix A = grid_laplacian(8, 0.01);
  const Eigen::VectorXd b = random_vector(A.n, 11);
  Eigen::VectorXd x(A.n), y(A.n);
  CholmodOptions options;
  options.regularize_pivots = true;
  CholmodSolver regularized(options), plain;
  ASSERT_TRUE(regularized.factorize(A));
  ASSERT_TRUE(plain.factorize(A));
  EXPECT_FALSE(regularized.last_was_fallback());
  EXPECT_EQ(regularized.last_regularized_pivots(), 0);
  ASSERT_TRUE(regularized.solve(b.data(), x.data()));
  ASSERT_TRUE(plain.solve(b.data(), y.data()));
  EXPECT_EQ(regularized.minres_iterations(), 0);
  for (int i = 0; i < A.n; ++i) ASSERT_EQ(x[i], y[i]) << i;
}

TEST(FeLinearSolver, TooManyRegularizedPivotsFallBackToTheUniformShift) {
  // A third of the spectrum negative: far more pivots fail than the limit allows, so the pass
  // stops there and the σ sequence solves the system as without the option.
  const UpperMatrix A = grid_laplacian(6, -3.0);
  const Eigen::VectorXd b = random_vector(A.n, 12);
  Eigen::VectorXd x(A.n);
  CholmodOptions options;
  options.regularize_pivots = true;
  options.max_regularized_pivots = 4;
  options.inexact_tolerance = 1e-12;   // an exact answer (LDLᵀ where MINRES stops early)
  CholmodSolver solver(options);
  ASSERT_TRUE(solver.factorize(A));
  EXPECT_GT(solver.last_shift(), 0.0);
  EXPECT_EQ(solver.last_regularized_pivots(), 0);
  ASSERT_TRUE(solver.solve(b.data(), x.data()));
  EXPECT_LT(relative_error(A, x, b), 1e-8);
}

// blas_kernels() is OpenBLAS's own name for the kernels it runs. ctest runs this test a second
// time with OPENBLAS_CORETYPE=Prescott (blas_kernels_forced: the SSE3 kernels, which every x86-64
// CPU runs), where OpenBLAS must have taken that choice and the name must say so.
TEST(FeLinearSolver, BlasKernelsAreOpenBlasChoice) {
  const std::string kernels = blas_kernels();
  EXPECT_FALSE(kernels.empty());
  EXPECT_NE(kernels, "unknown");
  std::printf("BLAS kernels: %s\n", kernels.c_str());
  const char* forced = std::getenv("OPENBLAS_CORETYPE");
  if (!forced) return;
  auto lower = [](std::string t) {
    std::transform(t.begin(), t.end(), t.begin(), [](unsigned char c) { return std::tolower(c); });
    return t;
  };
  EXPECT_EQ(lower(kernels), lower(forced));
}
