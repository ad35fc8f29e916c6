#pragma once
// Hardy multiquadric radial basis function metamodel with a linear polynomial tail.
//
//   f(x) = mean + std * ( sum_i w_i sqrt(|u - u_i|_s^2 + c^2) + b_0 + sum_j b_j u_j ),
//   u = (x - lower) / (upper - lower)          (inputs scaled to [0,1]^d by the variable bounds)
//   |v|_s^2 = sum_j s_j^2 v_j^2                 (optional anisotropic scales, s = 1 otherwise)
//
// The weights solve the augmented saddle-point system (Hardy 1971; Micchelli 1986)
//   [ Phi - lambda I   P ] [w]   [ (y - mean)/std ]
//   [ P^T              0 ] [b] = [ 0              ],   P = [1  u],
// by the null-space method: with Z an orthonormal basis of ker P^T (from a Householder QR of P),
// -Z^T (Phi - lambda I) Z is symmetric positive definite because the multiquadric is conditionally
// negative definite of order 1 (Micchelli 1986), so a Cholesky factorisation solves it robustly and
// its failure is a reliable sign of numerical breakdown. The ridge lambda >= 0 is subtracted
// (Phi - lambda I) for the same reason: that keeps the reduced matrix definite for every lambda,
// and it is the native-space smoothing spline for a conditionally negative definite kernel.
//
// Shape c, scales s and ridge lambda are chosen by minimising Rippa's (1999) closed-form
// leave-one-out error e_k = a_k / (M^-1)_kk on the augmented system (valid with the ridge too),
// or generalised cross-validation (Craven & Wahba 1979) when asked.
//
// A constant response is fitted exactly by the constant model (all weights zero) and the report
// carries a warning: downstream users (Sobol indices) then see a zero-variance response explicitly.
#include <Eigen/Dense>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "doe/design.hpp"

namespace prestretch::surrogate {

enum class Smoothing { off, automatic, fixed };
enum class Criterion { loo, gcv };

struct RbfOptions {
  // Shape parameter c in scaled (unit-cube) units; empty = chosen by the criterion.
  std::optional<double> shape;
  // Tune one scale per variable (after the isotropic shape), starting from s = 1.
  bool anisotropic = false;
  // Fixed scales (one per variable); when given they are used as they are (not tuned).
  std::vector<double> scales;
  // off: interpolation (lambda = 0); automatic: lambda chosen with c and s; fixed: lambda = ridge.
  Smoothing smoothing = Smoothing::off;
  // lambda for Smoothing::fixed. It is compared with the kernel values (unit-cube distances), not
  // with the response: the smoothed fit does not depend on the response's scale or offset.
  double ridge = 0.0;
  Criterion criterion = Criterion::loo;

  // Search ranges and tolerances of the tuning.
  double shape_min = 1e-3;   // c range of the log-grid scan, unit-cube units
  double shape_max = 20.0;
  int shape_grid = 25;       // points of the log-grid scan of c
  double ridge_min = 1e-10;  // lambda range when smoothing is automatic
  double ridge_max = 1e1;
  double scale_ratio_max = 1e3;  // each anisotropic scale stays within [1/r, r]
  int max_evaluations = 600;     // criterion evaluations in the local refinement
  double tolerance = 1e-4;       // relative tolerance on log-parameters in the refinement
  double duplicate_tolerance = 1e-12;  // unit-cube distance below which two points are duplicates
  double condition_warning = 1e12;     // warn above this 2-norm condition of the reduced matrix
  // Tuning rejects parameters whose interpolant cannot be evaluated more accurately than this
  // (normalised-output units, bound eps * (sum |w_i| max phi + sum |b_j|)): near the flat limit
  // the weights grow and cancel, and the LOO criterion would be chasing rounding noise.
  double max_rounding = 1e-10;
};

struct AccuracyReport {
  Eigen::Index n_points = 0;
  double r2 = 0.0;             // on the training points (1 for interpolation)
  double rms = 0.0;            // training residual RMS, response units
  double rms_rel = 0.0;        // rms / (max y - min y)
  double max_abs_error = 0.0;  // training residual, response units
  double loo_rms = 0.0;        // leave-one-out (PRESS) RMS, response units
  double loo_r2 = 0.0;         // 1 - PRESS / SST
  double loo_max_abs_error = 0.0;
  double shape = 0.0;
  std::vector<double> scales;
  double ridge = 0.0;
  double condition_estimate = 0.0;  // 2-norm condition of -Z^T (Phi - lambda I) Z
  std::string criterion;            // "loo" or "gcv"
  double criterion_value = 0.0;     // in normalised-output units
  int evaluations = 0;              // criterion evaluations spent on tuning
  double fit_seconds = 0.0;
  std::vector<std::string> warnings;
  // The paper's Fig. 5 data, one entry per point: observed (FE) value, fitted value and the
  // leave-one-out prediction (the model refitted without that point, same c, s, lambda).
  Eigen::VectorXd observed, fitted, loo_predicted;

  nlohmann::json to_json() const;
  std::string report() const;
};

class RbfModel {
 public:
  RbfModel() = default;

  const std::vector<doe::Variable>& variables() const { return variables_; }
  const std::string& response() const { return response_; }
  Eigen::Index dimension() const { return static_cast<Eigen::Index>(variables_.size()); }
  Eigen::Index n_centres() const { return centres_.rows(); }
  double shape() const { return shape_; }
  const Eigen::VectorXd& scales() const { return scales_; }
  double ridge() const { return ridge_; }

  // Prediction and gradient in physical units (x in the variables' order).
  double predict(const Eigen::VectorXd& x) const;
  Eigen::VectorXd predict(const Eigen::MatrixXd& X) const;  // one point per row
  Eigen::VectorXd gradient(const Eigen::VectorXd& x) const;  // d f / d x_j, physical units

  nlohmann::json to_json() const;
  // Throws std::invalid_argument naming the missing or malformed key.
  static RbfModel from_json(const nlohmann::json& j);
  void save(const std::filesystem::path& path) const;  // atomic
  // Throws std::runtime_error "FILE: ..." naming the file and the missing/bad key.
  static RbfModel load(const std::filesystem::path& path);

 private:
  friend RbfModel fit_rbf(const Eigen::MatrixXd&, const Eigen::VectorXd&,
                          const std::vector<doe::Variable>&, const std::string&, const RbfOptions&,
                          AccuracyReport*);
  // Validates the members and fills the scaled-centre cache used by predict().
  void finalize();

  std::vector<doe::Variable> variables_;
  std::string response_;
  Eigen::MatrixXd centres_;  // n x d, unit-cube coordinates
  Eigen::VectorXd weights_;  // n, normalised-output units
  Eigen::VectorXd tail_;     // d + 1: b_0, b_1..b_d (unit-cube coordinates)
  Eigen::VectorXd scales_;   // d
  double shape_ = 1.0;
  double ridge_ = 0.0;
  double output_mean_ = 0.0;
  double output_std_ = 1.0;
  Eigen::MatrixXd scaled_centres_;  // centres_ * diag(scales_), column-major for batch prediction
};

// The first pair of rows (0-based, i < j) of X (physical units) closer than `tolerance` in the unit
// cube of the variables, if any: the check fit_rbf() makes, exposed so callers can name file lines.
std::optional<std::pair<Eigen::Index, Eigen::Index>> find_duplicate(const Eigen::MatrixXd& X,
                                                                    const std::vector<doe::Variable>& variables,
                                                                    double tolerance = 1e-12);

// Fits the model to the points X (n x d, physical units, one per row) and responses y.
// Throws std::invalid_argument for: sizes that do not match, a non-finite value (naming row and
// column), duplicate points (naming both rows, 1-based), fewer than d + 2 points, points that do
// not span the inputs (the linear tail is then undetermined), invalid options.
RbfModel fit_rbf(const Eigen::MatrixXd& X, const Eigen::VectorXd& y,
                 const std::vector<doe::Variable>& variables, const std::string& response,
                 const RbfOptions& options = {}, AccuracyReport* report = nullptr);

}  // namespace prestretch::surrogate
