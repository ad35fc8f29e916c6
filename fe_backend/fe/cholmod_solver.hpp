#pragma once
// Sparse symmetric direct solver for the tangent: CHOLMOD supernodal Cholesky (LLᵀ) with a
// fill-reducing ordering (AMD, METIS when it fills less), symbolic analysis once per pattern,
// numeric factorization per Newton iteration. When CHOLMOD reports the matrix not positive
// definite, it falls back to a simplicial LDLᵀ of CHOLMOD (indefinite, no pivoting), then to
// Eigen's SparseLU, and counts the fallbacks.
#include <memory>
#include <string>

#include "fe_backend/fe/assembly.hpp"

namespace prestretch::fe {

class CholmodSolver {
 public:
  CholmodSolver();
  ~CholmodSolver();
  CholmodSolver(const CholmodSolver&) = delete;
  CholmodSolver& operator=(const CholmodSolver&) = delete;

  // Factorizes A (upper triangle). The first call analyses the pattern; later calls with the same
  // pattern reuse the analysis. Returns false (with message()) when every method failed.
  bool factorize(const UpperMatrix& A);
  // x = A⁻¹ b with the last factorization.
  bool solve(const double* b, double* x);

  int factorizations() const { return factorizations_; }
  int fallbacks() const { return fallbacks_; }       // factorizations that were not LLᵀ
  bool last_was_fallback() const { return last_fallback_; }
  const std::string& message() const { return message_; }
  long factor_nonzeros() const;                       // nnz(L) of the Cholesky factor
  std::string ordering() const;                       // ordering CHOLMOD chose

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int factorizations_ = 0, fallbacks_ = 0;
  bool last_fallback_ = false;
  std::string message_;
};

}  // namespace prestretch::fe
