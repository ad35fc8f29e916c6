#pragma once
// Variance-based global sensitivity: first-order and total Sobol' indices (Sobol' 1993).
//
// Design (Saltelli et al. 2010, "Variance based sensitivity analysis of model output. Design and
// estimator for the total sensitivity index", Comput. Phys. Commun. 181, 259-270): one scrambled
// Sobol' sample of dimension 2d and N_b points gives A (first d columns) and B (last d columns);
// A_B^(i) is A with column i taken from B. f is evaluated on A, B and the d matrices A_B^(i):
// N_b (d + 2) evaluations. N_b = evaluations / (d + 2) rounded DOWN to a power of two, so that A and
// B keep the (t, m, 2d)-net property of the sequence; the evaluations actually used are reported.
//
// Estimators (y = f(B), y' = f(A_B^(i)) share x_i only; f(A) and f(A_B^(i)) share all but x_i):
//   first order, Janon et al. 2014 (default; "Asymptotic normality and efficiency of two Sobol index
//     estimators", ESAIM: PS 18, 342-364):
//       S_i = (<y y'> − m²) / (<(y² + y'²)/2> − m²),  m = <(y + y')/2>
//     both outputs of the pair enter the mean and the variance, which makes it asymptotically
//     efficient among estimators of this pair.
//   first order, Saltelli 2010 (eq. (b) of Table 2): S_i = <f(B) (f(A_B^(i)) − f(A))> / V
//   total, Jansen 1999 (default; Comput. Phys. Commun. 117, 35-43):
//       T_i = <(f(A) − f(A_B^(i)))²> / 2 / V
//   total, Janon form: T_i = 1 − S_~i with the Janon estimator applied to the pair (f(A), f(A_B^(i))),
//     i.e. Jansen's numerator divided by the variance of that pair instead of the global V.
//   V is the variance of the pooled f(A) and f(B) (2 N_b values).
// Second order (optional, Saltelli 2002): with B_A^(i) = B with column i from A, f(B_A^(i)) and
// f(A_B^(j)) share exactly x_i and x_j, so the Janon estimator on that pair gives the closed index
// S_ij^c and S_ij = S_ij^c − S_i − S_j. Costs N_b (2d + 2) evaluations in total.
//
// Nothing is clamped: estimates are reported as computed (a small negative S_i of an unimportant
// variable is sampling error, and its confidence interval shows it). Shares are index / sum of the
// indices (so they sum to 1); with a non-positive sum they are NaN.
// Bootstrap (Archer et al. 1997): resample the N_b rows with replacement (std::mt19937_64 seeded
// with seed + 1), recompute every estimator, percentile interval at the given confidence.
#include <Eigen/Dense>
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace prestretch::sensitivity {

enum class FirstOrderEstimator { janon, saltelli2010 };
enum class TotalEstimator { jansen, janon };

struct SobolOptions {
  int evaluations = 10240;  // budget of evaluations of f (total N); the power-of-two rounding uses <= N
  std::uint64_t seed = 1;   // scrambling of the Sobol' sequence and bootstrap
  int bootstrap = 0;        // resamples for the confidence intervals (0: intervals are NaN)
  double confidence = 0.95;
  bool second_order = false;
  FirstOrderEstimator first_estimator = FirstOrderEstimator::janon;
  TotalEstimator total_estimator = TotalEstimator::jansen;
};

struct SobolIndices {
  std::vector<std::string> names;
  Eigen::VectorXd first, total;              // in names order
  Eigen::MatrixXd first_ci, total_ci;        // d x 2: [lo, hi]; NaN without bootstrap
  Eigen::VectorXd shares_first, shares_total;  // index / sum of indices (sum 1)
  Eigen::MatrixXd second;                    // d x d, symmetric, NaN on the diagonal / when not computed
  int evaluations = 0;                       // evaluations of f actually used
  int base_samples = 0;                      // N_b
  int bootstrap = 0;
  double confidence = 0.95;
  double mean = 0.0, variance = 0.0;         // of the output over the box (pooled A and B)
  std::string first_estimator, total_estimator;
  std::vector<std::string> warnings;

  // Keys: names, first, total, first_ci, total_ci, shares_first, shares_total, evaluations,
  // base_samples, bootstrap, confidence, mean, variance, estimators, warnings (+ second).
  nlohmann::json to_json() const;
  std::string report() const;
};

// f maps a batch of points of the unit cube (one per row, columns in names order) to one output per
// row. It is called once with all N_b (d + 2) points. Throws std::invalid_argument for an empty name
// list, a budget too small for N_b >= 2, d > 80 (the Sobol' table has 161 dimensions), a confidence
// outside (0, 1), or negative bootstrap; std::runtime_error when f returns the wrong size or a
// non-finite value (naming the point).
SobolIndices sobol_indices(const std::function<Eigen::VectorXd(const Eigen::MatrixXd& unit_points)>& f,
                           const std::vector<std::string>& names, const SobolOptions& options);

// The estimators on given outputs (for tests and for callers with their own design):
// fA, fB of size N, fAB N x d (column i = f(A_B^(i))).
struct SobolEstimates {
  Eigen::VectorXd first, total;
  double mean = 0.0, variance = 0.0;
};
SobolEstimates sobol_estimates(const Eigen::VectorXd& fA, const Eigen::VectorXd& fB, const Eigen::MatrixXd& fAB,
                               FirstOrderEstimator first = FirstOrderEstimator::janon,
                               TotalEstimator total = TotalEstimator::jansen);

}  // namespace prestretch::sensitivity
