#include "surrogate/rbf.hpp"

#include <nlopt.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "doe/table.hpp"

namespace prestretch::surrogate {

using Eigen::Index;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

// Everything about a fit that does not depend on (c, s, lambda).
struct FitData {
  MatrixXd U;   // n x d unit-cube coordinates
  VectorXd yn;  // normalised responses
  Eigen::HouseholderQR<MatrixXd> qr;  // of P = [1 U]
  MatrixXd Zt;  // m x n, rows: orthonormal basis of ker P^T
  VectorXd Zty; // m
  Index n = 0, d = 0, m = 0;
};

// One solve of the augmented system at given parameters.
struct Solve {
  bool ok = false;
  VectorXd w;          // weights
  VectorXd diag;       // -(M^-1)_kk, k < n  (positive)
  VectorXd loo_error;  // e_k = y_k - s^(k)(x_k), Rippa 1999 eq. (1.8) on the augmented system
  double loo_mse = 0.0;
  double gcv = 0.0;
  double condition_lower = 0.0;  // (max L_ii / min L_ii)^2 <= cond_2(B)
  VectorXd b;                    // tail coefficients
  // Rounding bound of evaluating the interpolant: eps (sum |w_i| max phi + sum |b_j|). Near the
  // flat limit (large c) the weights grow without bound and cancel; past this point predictions,
  // gradients and the LOO criterion itself are rounding noise.
  double rounding = 0.0;
  MatrixXd A;                    // Phi - lambda I (kept for the tail and the final condition)
  MatrixXd B;                    // -Z^T A Z
};

MatrixXd kernel_matrix(const MatrixXd& U, double c, const VectorXd& s) {
  const Index n = U.rows(), d = U.cols();
  MatrixXd Phi(n, n);
  const double c2 = c * c;
  for (Index j = 0; j < n; ++j) {
    Phi(j, j) = c;
    for (Index i = j + 1; i < n; ++i) {
      double r2 = 0.0;
      for (Index k = 0; k < d; ++k) {
        const double t = s[k] * (U(i, k) - U(j, k));
        r2 += t * t;
      }
      Phi(i, j) = Phi(j, i) = std::sqrt(r2 + c2);
    }
  }
  return Phi;
}

Solve solve(const FitData& data, double c, const VectorXd& s, double lambda) {
  Solve out;
  out.A = kernel_matrix(data.U, c, s);
  out.A.diagonal().array() -= lambda;
  // B = -Z^T A Z, the trailing m x m block of -Q^T A Q (Householder application, O(n^2 d)).
  MatrixXd T = data.qr.householderQ().adjoint() * out.A;
  T.applyOnTheRight(data.qr.householderQ());
  out.B = -T.bottomRightCorner(data.m, data.m);
  Eigen::LLT<MatrixXd> llt(out.B);
  if (llt.info() != Eigen::Success) return out;
  const VectorXd Ld = llt.matrixL().toDenseMatrix().diagonal();
  const double lmin = Ld.minCoeff(), lmax = Ld.maxCoeff();
  if (!(lmin > 0.0) || !std::isfinite(lmax)) return out;
  out.condition_lower = (lmax / lmin) * (lmax / lmin);
  // w = Z (Z^T A Z)^-1 Z^T y = -Z B^-1 Z^T y;  (M^-1)_11 = -Z B^-1 Z^T = -G G^T, G = Z L^-T.
  const VectorXd v = llt.solve(data.Zty);
  out.w = -(data.Zt.transpose() * v);
  const MatrixXd H = llt.matrixL().solve(data.Zt);  // m x n, column k = row k of G
  out.diag = H.colwise().squaredNorm().transpose();
  if (!(out.diag.minCoeff() > 0.0)) return out;
  out.loo_error = -out.w.cwiseQuotient(out.diag);
  out.loo_mse = out.loo_error.squaredNorm() / static_cast<double>(data.n);
  // GCV (Craven & Wahba 1979): residual = -lambda w and tr(I - H) = lambda sum(diag); lambda
  // cancels, so the same expression is the lambda -> 0 limit for interpolation.
  const double tr = out.diag.sum();
  out.gcv = static_cast<double>(data.n) * out.w.squaredNorm() / (tr * tr);
  // Tail from the first block row: P b = y - A w (consistent, P has full column rank).
  out.b = data.qr.solve(VectorXd(data.yn - out.A * out.w));
  out.rounding = std::numeric_limits<double>::epsilon() *
                 (out.w.lpNorm<1>() * out.A.cwiseAbs().maxCoeff() + out.b.lpNorm<1>());
  out.ok = std::isfinite(out.loo_mse) && std::isfinite(out.gcv) && out.b.allFinite();
  return out;
}

// Golden-section search of f on [a, b] (Kiefer 1953), returns the best abscissa seen.
double golden_section(const std::function<double(double)>& f, double a, double b, double tol,
                      double x_best, double f_best) {
  const double g = 0.5 * (std::sqrt(5.0) - 1.0);
  double x1 = b - g * (b - a), x2 = a + g * (b - a);
  double f1 = f(x1), f2 = f(x2);
  auto keep = [&](double x, double fx) {
    if (fx < f_best) { f_best = fx; x_best = x; }
  };
  keep(x1, f1);
  keep(x2, f2);
  while (b - a > tol) {
    if (f1 <= f2) {
      b = x2; x2 = x1; f2 = f1;
      x1 = b - g * (b - a); f1 = f(x1); keep(x1, f1);
    } else {
      a = x1; x1 = x2; f1 = f2;
      x2 = a + g * (b - a); f2 = f(x2); keep(x2, f2);
    }
  }
  return x_best;
}

struct NloptProblem {
  std::function<double(const double*)> f;
};

double nlopt_trampoline(unsigned, const double* x, double*, void* data) {
  return static_cast<NloptProblem*>(data)->f(x);
}

// Local derivative-free refinement (Powell's BOBYQA; Subplex when BOBYQA refuses) in place.
void refine(std::vector<double>& x, const std::vector<double>& lower, const std::vector<double>& upper,
            double step, const std::function<double(const double*)>& f, const RbfOptions& options) {
  NloptProblem problem{f};
  for (nlopt_algorithm algorithm : {NLOPT_LN_BOBYQA, NLOPT_LN_SBPLX}) {
    nlopt_opt opt = nlopt_create(algorithm, static_cast<unsigned>(x.size()));
    nlopt_set_lower_bounds(opt, lower.data());
    nlopt_set_upper_bounds(opt, upper.data());
    nlopt_set_min_objective(opt, nlopt_trampoline, &problem);
    nlopt_set_xtol_abs1(opt, options.tolerance);
    nlopt_set_ftol_rel(opt, 1e-10);
    nlopt_set_maxeval(opt, options.max_evaluations);
    nlopt_set_initial_step1(opt, step);
    std::vector<double> trial = x;
    double value = 0.0;
    const nlopt_result result = nlopt_optimize(opt, trial.data(), &value);
    nlopt_destroy(opt);
    if (result > 0 || result == NLOPT_ROUNDOFF_LIMITED) {
      x = trial;
      return;
    }
  }
}

std::string fmt(double v) {
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Fitting

std::optional<std::pair<Index, Index>> find_duplicate(const MatrixXd& X, const std::vector<doe::Variable>& variables,
                                                      double tolerance) {
  const MatrixXd U = doe::to_unit(X, variables);
  // O(n^2 d): negligible next to the O(n^3) fit at DOE sizes.
  for (Index i = 0; i < U.rows(); ++i)
    for (Index j = i + 1; j < U.rows(); ++j)
      if ((U.row(i) - U.row(j)).norm() <= tolerance) return std::make_pair(i, j);
  return std::nullopt;
}

RbfModel fit_rbf(const MatrixXd& X, const VectorXd& y, const std::vector<doe::Variable>& variables,
                 const std::string& response, const RbfOptions& options, AccuracyReport* report) {
  const auto t0 = std::chrono::steady_clock::now();
  doe::validate(variables);
  if (response.empty()) throw std::invalid_argument("the response has an empty name");
  const Index n = X.rows(), d = X.cols();
  if (d != static_cast<Index>(variables.size()))
    throw std::invalid_argument("the points have " + std::to_string(d) + " columns but there are " +
                                std::to_string(variables.size()) + " variables");
  if (y.size() != n)
    throw std::invalid_argument(std::to_string(n) + " points but " + std::to_string(y.size()) +
                                " values of response '" + response + "'");
  for (Index i = 0; i < n; ++i) {
    for (Index j = 0; j < d; ++j)
      if (!std::isfinite(X(i, j)))
        throw std::invalid_argument("point " + std::to_string(i + 1) + ", variable '" +
                                    variables[static_cast<std::size_t>(j)].name + "': value is not finite");
    if (!std::isfinite(y[i]))
      throw std::invalid_argument("point " + std::to_string(i + 1) + ", response '" + response +
                                  "': value is not finite");
  }
  if (n < d + 2)
    throw std::invalid_argument(std::to_string(n) + " points are too few for a multiquadric with a linear tail in " +
                                std::to_string(d) + " variables: at least " + std::to_string(d + 2) + " are needed");
  if (options.shape && !(std::isfinite(*options.shape) && *options.shape > 0.0))
    throw std::invalid_argument("RBF shape must be a positive finite number, got " + fmt(*options.shape));
  if (!options.scales.empty()) {
    if (static_cast<Index>(options.scales.size()) != d)
      throw std::invalid_argument("RBF scales: " + std::to_string(options.scales.size()) + " given for " +
                                  std::to_string(d) + " variables");
    for (double v : options.scales)
      if (!(std::isfinite(v) && v > 0.0))
        throw std::invalid_argument("RBF scales must be positive finite numbers, got " + fmt(v));
  }
  if (options.smoothing == Smoothing::fixed && !(std::isfinite(options.ridge) && options.ridge >= 0.0))
    throw std::invalid_argument("RBF smoothing (ridge) must be a non-negative finite number, got " + fmt(options.ridge));
  if (!(options.shape_min > 0.0 && options.shape_min < options.shape_max) || options.shape_grid < 3 ||
      !(options.ridge_min > 0.0 && options.ridge_min < options.ridge_max) || !(options.scale_ratio_max > 1.0) ||
      options.max_evaluations < 1 || !(options.tolerance > 0.0))
    throw std::invalid_argument("RBF options: invalid search range or tolerance");

  FitData data;
  data.n = n;
  data.d = d;
  data.m = n - d - 1;
  data.U = doe::to_unit(X, variables);

  // Duplicates make Phi singular (two equal rows): name them rather than return NaN weights.
  if (const auto dup = find_duplicate(X, variables, options.duplicate_tolerance))
    throw std::invalid_argument("points " + std::to_string(dup->first + 1) + " and " + std::to_string(dup->second + 1) +
                                " (1-based rows) coincide: an interpolating RBF needs distinct points; "
                                "remove or average the duplicates");

  MatrixXd P(n, d + 1);
  P.col(0).setOnes();
  P.rightCols(d) = data.U;
  {
    Eigen::ColPivHouseholderQR<MatrixXd> rank_qr(P);
    rank_qr.setThreshold(1e-10);
    if (rank_qr.rank() < d + 1) {
      for (Index j = 0; j < d; ++j)
        if (data.U.col(j).maxCoeff() - data.U.col(j).minCoeff() <= 1e-12)
          throw std::invalid_argument("variable '" + variables[static_cast<std::size_t>(j)].name +
                                      "' has the same value at every point: the linear tail is undetermined");
      throw std::invalid_argument("the points lie in a lower-dimensional affine subspace of the inputs: "
                                  "the linear tail is undetermined");
    }
  }
  data.qr.compute(P);
  {
    MatrixXd Q = data.qr.householderQ();
    data.Zt = Q.rightCols(data.m).transpose();
  }

  RbfModel model;
  model.variables_ = variables;
  model.response_ = response;
  model.centres_ = data.U;
  const double mean = y.mean();
  const double sst = (y.array() - mean).square().sum();
  const double range = y.maxCoeff() - y.minCoeff();
  AccuracyReport rep;
  rep.n_points = n;
  rep.criterion = options.criterion == Criterion::loo ? "loo" : "gcv";

  if (range <= 1e-13 * std::max(1.0, y.cwiseAbs().maxCoeff())) {
    // Constant response: the constant model is exact; say so instead of dividing by zero.
    model.output_mean_ = mean;
    model.output_std_ = 1.0;
    model.weights_ = VectorXd::Zero(n);
    model.tail_ = VectorXd::Zero(d + 1);
    model.shape_ = options.shape.value_or(1.0);
    model.scales_ = options.scales.empty() ? VectorXd::Ones(d)
                                           : VectorXd::Map(options.scales.data(), d).eval();
    model.ridge_ = 0.0;
    model.finalize();
    rep.r2 = rep.loo_r2 = 1.0;
    rep.shape = model.shape_;
    rep.scales.assign(model.scales_.data(), model.scales_.data() + d);
    rep.observed = y;
    rep.fitted = rep.loo_predicted = VectorXd::Constant(n, mean);
    rep.warnings.push_back("response '" + response + "' is constant (" + fmt(mean) +
                           ") at every point: fitted the constant model");
    rep.fit_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (report) *report = rep;
    return model;
  }

  const double stdev = std::sqrt(sst / static_cast<double>(n - 1));
  data.yn = (y.array() - mean) / stdev;
  data.Zty = data.Zt * data.yn;

  // ---- tuning --------------------------------------------------------------------------------
  int evaluations = 0;
  double best_seen = std::numeric_limits<double>::infinity();
  double rounding_limit = options.max_rounding;  // relaxed below if no shape at all meets it
  auto criterion = [&](double c, const VectorXd& s, double lambda) {
    ++evaluations;
    const Solve sol = solve(data, c, s, lambda);
    // Past these limits the criterion itself is rounding noise: treat as infeasible.
    if (!sol.ok || sol.condition_lower > 1e14 || sol.rounding > rounding_limit)
      return std::numeric_limits<double>::infinity();
    const double v = options.criterion == Criterion::loo ? sol.loo_mse : sol.gcv;
    best_seen = std::min(best_seen, v);
    return v;
  };
  // NLopt needs finite values: an infeasible point costs far more than anything seen.
  auto finite = [&](double v) { return std::isfinite(v) ? v : 1e6 * (1.0 + std::abs(best_seen)); };

  VectorXd s = options.scales.empty() ? VectorXd::Ones(d) : VectorXd::Map(options.scales.data(), d).eval();
  double c = options.shape.value_or(1.0);
  double lambda = options.smoothing == Smoothing::fixed ? options.ridge : 0.0;
  const bool tune_c = !options.shape.has_value();
  const bool tune_lambda = options.smoothing == Smoothing::automatic;
  const double lc_lo = std::log(options.shape_min), lc_hi = std::log(options.shape_max);
  const double ll_lo = std::log(options.ridge_min), ll_hi = std::log(options.ridge_max);

  // Stage 1: isotropic. Log-grid scan (the criterion can have several local minima in c), then a
  // local refinement from the best grid point.
  if (tune_c || tune_lambda) {
    const int nc = tune_c ? options.shape_grid : 1;
    const int nl = tune_lambda ? 8 : 1;
    double best = std::numeric_limits<double>::infinity();
    int best_ic = -1, best_il = 0;
    auto scan = [&] {
      for (int ic = 0; ic < nc; ++ic)
        for (int il = 0; il < nl; ++il) {
          const double cc = tune_c ? std::exp(lc_lo + (lc_hi - lc_lo) * ic / (nc - 1)) : c;
          const double ll = tune_lambda ? std::exp(ll_lo + (ll_hi - ll_lo) * il / (nl - 1)) : lambda;
          const double v = criterion(cc, s, ll);
          if (v < best) { best = v; best_ic = ic; best_il = il; }
        }
    };
    scan();
    if (best_ic < 0) {
      // Very many or very clustered points: even the smallest shape has large cancelling weights.
      // Fit anyway and say so (the final report carries the rounding warning).
      rounding_limit = std::numeric_limits<double>::infinity();
      scan();
    }
    if (best_ic < 0)
      throw std::runtime_error("RBF fit: the system is numerically singular for every shape parameter in [" +
                               fmt(options.shape_min) + ", " + fmt(options.shape_max) + "]");
    const double dc = (lc_hi - lc_lo) / (nc - 1), dl = (ll_hi - ll_lo) / std::max(nl - 1, 1);
    double tc = tune_c ? lc_lo + dc * best_ic : std::log(c);
    double tl = tune_lambda ? ll_lo + dl * best_il : 0.0;
    if (tune_c && !tune_lambda) {
      tc = golden_section([&](double t) { return criterion(std::exp(t), s, lambda); },
                          std::max(lc_lo, tc - dc), std::min(lc_hi, tc + dc), options.tolerance, tc, best);
    } else if (!tune_c && tune_lambda) {
      tl = golden_section([&](double t) { return criterion(c, s, std::exp(t)); },
                          std::max(ll_lo, tl - dl), std::min(ll_hi, tl + dl), options.tolerance, tl, best);
    } else {
      std::vector<double> x{tc, tl};
      refine(x, {lc_lo, ll_lo}, {lc_hi, ll_hi}, 0.5 * dc,
             [&](const double* p) { return finite(criterion(std::exp(p[0]), s, std::exp(p[1]))); }, options);
      tc = x[0];
      tl = x[1];
    }
    c = std::exp(tc);
    if (tune_lambda) lambda = std::exp(tl);
  }

  // Stage 2: anisotropic scales (c fixed: c and the d scales together have only d degrees of
  // freedom, an overall factor of the kernel changes nothing but the weights' scale).
  if (options.anisotropic && options.scales.empty()) {
    const double r = std::log(options.scale_ratio_max);
    std::vector<double> x(static_cast<std::size_t>(d), 0.0), lo(x.size(), -r), hi(x.size(), r);
    if (tune_lambda) {
      x.push_back(std::log(lambda));
      lo.push_back(ll_lo);
      hi.push_back(ll_hi);
    }
    auto objective = [&](const double* p) {
      VectorXd ss(d);
      for (Index j = 0; j < d; ++j) ss[j] = std::exp(p[j]);
      return finite(criterion(c, ss, tune_lambda ? std::exp(p[d]) : lambda));
    };
    if (x.size() == 1) {
      const double best = objective(x.data());
      x[0] = golden_section([&](double t) { return objective(&t); }, -r, r, options.tolerance, 0.0, best);
    } else {
      refine(x, lo, hi, 0.5, objective, options);
    }
    for (Index j = 0; j < d; ++j) s[j] = std::exp(x[static_cast<std::size_t>(j)]);
    if (tune_lambda) lambda = std::exp(x.back());
  }

  // ---- final solve ---------------------------------------------------------------------------
  const Solve sol = solve(data, c, s, lambda);
  if (!sol.ok)
    throw std::runtime_error("RBF fit: the augmented system is numerically singular at shape " + fmt(c) +
                             " (Cholesky of the reduced matrix failed); give a smaller --shape or use smoothing");
  model.output_mean_ = mean;
  model.output_std_ = stdev;
  model.weights_ = sol.w;
  model.tail_ = sol.b;
  model.shape_ = c;
  model.scales_ = s;
  model.ridge_ = lambda;
  model.finalize();

  // Report: fitted values are the model evaluated at the data (so rounding shows, if any).
  rep.observed = y;
  rep.fitted = model.predict(X);
  rep.loo_predicted = (data.yn - sol.loo_error).array() * stdev + mean;
  const VectorXd res = y - rep.fitted;
  const VectorXd loo = y - rep.loo_predicted;
  const double dn = static_cast<double>(n);
  rep.r2 = 1.0 - res.squaredNorm() / sst;
  rep.rms = std::sqrt(res.squaredNorm() / dn);
  rep.rms_rel = rep.rms / range;
  rep.max_abs_error = res.cwiseAbs().maxCoeff();
  rep.loo_rms = std::sqrt(loo.squaredNorm() / dn);
  rep.loo_r2 = 1.0 - loo.squaredNorm() / sst;
  rep.loo_max_abs_error = loo.cwiseAbs().maxCoeff();
  rep.shape = c;
  rep.scales.assign(s.data(), s.data() + d);
  rep.ridge = lambda;
  rep.criterion_value = options.criterion == Criterion::loo ? sol.loo_mse : sol.gcv;
  rep.evaluations = evaluations;
  if (data.m <= 1500) {
    // Exact 2-norm condition (eigenvalues of the SPD reduced matrix); O(m^3), fine at DOE sizes.
    Eigen::SelfAdjointEigenSolver<MatrixXd> eig(sol.B, Eigen::EigenvaluesOnly);
    const double lo = eig.eigenvalues().minCoeff(), hi = eig.eigenvalues().maxCoeff();
    rep.condition_estimate = lo > 0.0 ? hi / lo : std::numeric_limits<double>::max();
  } else {
    rep.condition_estimate = sol.condition_lower;
  }
  if (!(rep.condition_estimate < options.condition_warning))
    rep.warnings.push_back("ill-conditioned system (condition " + fmt(rep.condition_estimate) +
                           "): weights are sensitive to rounding; consider a smaller shape or smoothing");
  if (sol.rounding > options.max_rounding)
    rep.warnings.push_back("predictions carry rounding errors of about " + fmt(sol.rounding * stdev) +
                           " (large weights that cancel, near the flat limit): use a smaller shape");
  if (tune_c && (c <= options.shape_min * 1.0001 || c >= options.shape_max * 0.9999))
    rep.warnings.push_back("the shape parameter " + fmt(c) + " is at the end of its search range [" +
                           fmt(options.shape_min) + ", " + fmt(options.shape_max) + "]");
  rep.fit_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (report) *report = std::move(rep);
  return model;
}

// ---------------------------------------------------------------------------------------------
// Prediction

void RbfModel::finalize() {
  const Index d = dimension();
  doe::validate(variables_);
  if (response_.empty()) throw std::invalid_argument("response name is empty");
  if (centres_.cols() != d || weights_.size() != centres_.rows() || tail_.size() != d + 1 ||
      scales_.size() != d)
    throw std::invalid_argument("inconsistent sizes: " + std::to_string(centres_.rows()) + " centres of dimension " +
                                std::to_string(centres_.cols()) + ", " + std::to_string(weights_.size()) +
                                " weights, " + std::to_string(tail_.size()) + " tail coefficients, " +
                                std::to_string(scales_.size()) + " scales for " + std::to_string(d) + " variables");
  if (!(std::isfinite(shape_) && shape_ > 0.0)) throw std::invalid_argument("shape must be positive and finite");
  if (!(std::isfinite(output_std_) && output_std_ > 0.0) || !std::isfinite(output_mean_))
    throw std::invalid_argument("output normalisation must be finite with a positive std");
  if (!centres_.allFinite() || !weights_.allFinite() || !tail_.allFinite() || !scales_.allFinite() ||
      !std::isfinite(ridge_))
    throw std::invalid_argument("non-finite model coefficient");
  scaled_centres_ = centres_ * scales_.asDiagonal();
}

namespace {

// acc[p] += sum_i w_i sqrt(c^2 + sum_j (V_j[p] - C_ij)^2) for a block of k points, V column-major
// (leading dimension ld), C the n x d scaled centres (column-major). Points are the innermost loop
// so it vectorises across points; the sum over j and i runs in the same order as the single-point
// predict(), so both give the same bits.
template <int D>
[[gnu::always_inline]] inline void mq_block_fixed(const double* __restrict V, Eigen::Index ld, Eigen::Index k,
                                                  const double* __restrict C, Eigen::Index n,
                                                  const double* __restrict w, double c2, double* __restrict acc) {
  for (Eigen::Index i = 0; i < n; ++i) {
    double ci[D];
    for (int j = 0; j < D; ++j) ci[j] = C[i + j * n];
    const double wi = w[i];
    for (Eigen::Index p = 0; p < k; ++p) {
      double r2 = c2;
      for (int j = 0; j < D; ++j) {
        const double t = V[p + j * ld] - ci[j];
        r2 += t * t;
      }
      acc[p] += wi * std::sqrt(r2);
    }
  }
}

// Runtime-dimension fallback, same arithmetic order (r2 accumulated in a scratch array).
[[gnu::always_inline]] inline void mq_block_any(const double* __restrict V, Eigen::Index ld, Eigen::Index k,
                                                Eigen::Index d, const double* __restrict C, Eigen::Index n,
                                                const double* __restrict w, double c2, double* __restrict acc,
                                                double* __restrict r2) {
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index p = 0; p < k; ++p) r2[p] = c2;
    for (Eigen::Index j = 0; j < d; ++j) {
      const double cij = C[i + j * n];
      for (Eigen::Index p = 0; p < k; ++p) {
        const double t = V[p + j * ld] - cij;
        r2[p] += t * t;
      }
    }
    const double wi = w[i];
    for (Eigen::Index p = 0; p < k; ++p) acc[p] += wi * std::sqrt(r2[p]);
  }
}

// An AVX2 clone is picked at load time where the CPU has it. No FMA in either clone, and the
// vectorisation is across points (no reassociation), so every clone rounds identically.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define PRESTRETCH_RBF_CLONES [[gnu::target_clones("avx2", "default")]]
#else
#define PRESTRETCH_RBF_CLONES
#endif
PRESTRETCH_RBF_CLONES void mq_block(const double* V, Eigen::Index ld, Eigen::Index k,
                                                         Eigen::Index d, const double* C, Eigen::Index n,
                                                         const double* w, double c2, double* acc, double* r2) {
  switch (d) {
    case 1: mq_block_fixed<1>(V, ld, k, C, n, w, c2, acc); break;
    case 2: mq_block_fixed<2>(V, ld, k, C, n, w, c2, acc); break;
    case 3: mq_block_fixed<3>(V, ld, k, C, n, w, c2, acc); break;
    case 4: mq_block_fixed<4>(V, ld, k, C, n, w, c2, acc); break;
    case 5: mq_block_fixed<5>(V, ld, k, C, n, w, c2, acc); break;
    case 6: mq_block_fixed<6>(V, ld, k, C, n, w, c2, acc); break;
    case 7: mq_block_fixed<7>(V, ld, k, C, n, w, c2, acc); break;
    case 8: mq_block_fixed<8>(V, ld, k, C, n, w, c2, acc); break;
    default: mq_block_any(V, ld, k, d, C, n, w, c2, acc, r2); break;
  }
}

}  // namespace

double RbfModel::predict(const VectorXd& x) const {
  const Index d = dimension();
  if (x.size() != d)
    throw std::invalid_argument("point has " + std::to_string(x.size()) + " values, the model has " +
                                std::to_string(d) + " variables");
  VectorXd v(d);
  double f = tail_[0];
  for (Index j = 0; j < d; ++j) {
    const auto& var = variables_[static_cast<std::size_t>(j)];
    const double u = (x[j] - var.lower) * (1.0 / (var.upper - var.lower));
    f += tail_[j + 1] * u;
    v[j] = u * scales_[j];
  }
  const double c2 = shape_ * shape_;
  for (Index i = 0; i < centres_.rows(); ++i) {
    double r2 = c2;
    for (Index j = 0; j < d; ++j) {
      const double t = v[j] - scaled_centres_(i, j);
      r2 += t * t;
    }
    f += weights_[i] * std::sqrt(r2);
  }
  return output_mean_ + output_std_ * f;
}

VectorXd RbfModel::predict(const MatrixXd& X) const {
  const Index d = dimension();
  if (X.cols() != d)
    throw std::invalid_argument("points have " + std::to_string(X.cols()) + " columns, the model has " +
                                std::to_string(d) + " variables");
  VectorXd out(X.rows());
  constexpr Index block = 512;  // one block of scaled points stays in L1 while looping over centres
  const double c2 = shape_ * shape_;
  MatrixXd V(block, d);
  VectorXd acc(block), scratch(block);
  for (Index start = 0; start < X.rows(); start += block) {
    const Index k = std::min(block, X.rows() - start);
    acc.head(k).setConstant(tail_[0]);
    for (Index j = 0; j < d; ++j) {
      const auto& var = variables_[static_cast<std::size_t>(j)];
      const double inv = 1.0 / (var.upper - var.lower);
      for (Index p = 0; p < k; ++p) {
        const double u = (X(start + p, j) - var.lower) * inv;
        acc[p] += tail_[j + 1] * u;
        V(p, j) = u * scales_[j];
      }
    }
    mq_block(V.data(), block, k, d, scaled_centres_.data(), scaled_centres_.rows(), weights_.data(), c2,
             acc.data(), scratch.data());
    for (Index p = 0; p < k; ++p) out[start + p] = output_mean_ + output_std_ * acc[p];
  }
  return out;
}

VectorXd RbfModel::gradient(const VectorXd& x) const {
  const Index d = dimension();
  if (x.size() != d)
    throw std::invalid_argument("point has " + std::to_string(x.size()) + " values, the model has " +
                                std::to_string(d) + " variables");
  VectorXd v(d);
  for (Index j = 0; j < d; ++j) {
    const auto& var = variables_[static_cast<std::size_t>(j)];
    v[j] = (x[j] - var.lower) / (var.upper - var.lower) * scales_[j];
  }
  // d/du_j sqrt(|u - u_i|_s^2 + c^2) = s_j^2 (u_j - u_ij) / phi_i = s_j (v_j - v_ij) / phi_i.
  VectorXd g = tail_.tail(d);
  VectorXd acc = VectorXd::Zero(d);
  const double c2 = shape_ * shape_;
  for (Index i = 0; i < centres_.rows(); ++i) {
    const VectorXd diff = v - scaled_centres_.row(i).transpose();
    const double phi = std::sqrt(c2 + diff.squaredNorm());
    acc += (weights_[i] / phi) * diff;
  }
  g += acc.cwiseProduct(scales_);
  for (Index j = 0; j < d; ++j) {
    const auto& var = variables_[static_cast<std::size_t>(j)];
    g[j] *= output_std_ / (var.upper - var.lower);
  }
  return g;
}

// ---------------------------------------------------------------------------------------------
// Serialisation

namespace {

std::vector<double> to_vector(const VectorXd& v) { return {v.data(), v.data() + v.size()}; }

const nlohmann::json& require(const nlohmann::json& j, const std::string& key, const std::string& where) {
  if (!j.is_object()) throw std::invalid_argument(where + ": expected a JSON object");
  const auto it = j.find(key);
  if (it == j.end()) throw std::invalid_argument("missing key '" + (where.empty() ? key : where + "." + key) + "'");
  return *it;
}

double number(const nlohmann::json& j, const std::string& key, const std::string& where = "") {
  const auto& v = require(j, key, where);
  if (!v.is_number()) throw std::invalid_argument("key '" + (where.empty() ? key : where + "." + key) + "': expected a number");
  return v.get<double>();
}

VectorXd numbers(const nlohmann::json& j, const std::string& key) {
  const auto& v = require(j, key, "");
  if (!v.is_array()) throw std::invalid_argument("key '" + key + "': expected an array of numbers");
  VectorXd out(static_cast<Index>(v.size()));
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!v[i].is_number())
      throw std::invalid_argument("key '" + key + "'[" + std::to_string(i) + "]: expected a number");
    out[static_cast<Index>(i)] = v[i].get<double>();
  }
  return out;
}

}  // namespace

nlohmann::json RbfModel::to_json() const {
  nlohmann::json j;
  j["format"] = "prestretch-rbf";
  j["version"] = 1;
  j["kernel"] = "multiquadric";
  j["tail"] = "linear";
  j["response"] = response_;
  j["variables"] = nlohmann::json::array();
  for (const auto& v : variables_) j["variables"].push_back({{"name", v.name}, {"lower", v.lower}, {"upper", v.upper}});
  j["shape"] = shape_;
  j["scales"] = to_vector(scales_);
  j["ridge"] = ridge_;
  j["output_mean"] = output_mean_;
  j["output_std"] = output_std_;
  j["centres"] = nlohmann::json::array();  // unit-cube coordinates
  for (Index i = 0; i < centres_.rows(); ++i) j["centres"].push_back(to_vector(centres_.row(i).transpose()));
  j["weights"] = to_vector(weights_);
  j["tail_coefficients"] = to_vector(tail_);
  return j;
}

RbfModel RbfModel::from_json(const nlohmann::json& j) {
  if (!j.is_object()) throw std::invalid_argument("expected a JSON object (an RBF model)");
  const auto& format = require(j, "format", "");
  if (!format.is_string() || format.get<std::string>() != "prestretch-rbf")
    throw std::invalid_argument("key 'format': expected \"prestretch-rbf\"");
  if (number(j, "version") != 1) throw std::invalid_argument("key 'version': only version 1 is supported");
  const auto& kernel = require(j, "kernel", "");
  if (!kernel.is_string() || kernel.get<std::string>() != "multiquadric")
    throw std::invalid_argument("key 'kernel': expected \"multiquadric\"");
  RbfModel m;
  const auto& response = require(j, "response", "");
  if (!response.is_string()) throw std::invalid_argument("key 'response': expected a string");
  m.response_ = response.get<std::string>();
  const auto& vars = require(j, "variables", "");
  if (!vars.is_array() || vars.empty()) throw std::invalid_argument("key 'variables': expected a non-empty array");
  for (std::size_t i = 0; i < vars.size(); ++i) {
    const std::string where = "variables[" + std::to_string(i) + "]";
    const auto& name = require(vars[i], "name", where);
    if (!name.is_string()) throw std::invalid_argument("key '" + where + ".name': expected a string");
    m.variables_.push_back({name.get<std::string>(), number(vars[i], "lower", where), number(vars[i], "upper", where)});
  }
  const Index d = static_cast<Index>(m.variables_.size());
  m.shape_ = number(j, "shape");
  m.scales_ = numbers(j, "scales");
  m.ridge_ = number(j, "ridge");
  m.output_mean_ = number(j, "output_mean");
  m.output_std_ = number(j, "output_std");
  m.weights_ = numbers(j, "weights");
  m.tail_ = numbers(j, "tail_coefficients");
  const auto& centres = require(j, "centres", "");
  if (!centres.is_array()) throw std::invalid_argument("key 'centres': expected an array of points");
  m.centres_.resize(static_cast<Index>(centres.size()), d);
  for (std::size_t i = 0; i < centres.size(); ++i) {
    const auto& row = centres[i];
    if (!row.is_array() || static_cast<Index>(row.size()) != d)
      throw std::invalid_argument("key 'centres'[" + std::to_string(i) + "]: expected " + std::to_string(d) + " numbers");
    for (Index k = 0; k < d; ++k) {
      if (!row[static_cast<std::size_t>(k)].is_number())
        throw std::invalid_argument("key 'centres'[" + std::to_string(i) + "]: expected numbers");
      m.centres_(static_cast<Index>(i), k) = row[static_cast<std::size_t>(k)].get<double>();
    }
  }
  m.finalize();
  return m;
}

void RbfModel::save(const std::filesystem::path& path) const {
  doe::write_file_atomic(path, to_json().dump(1) + "\n");
}

RbfModel RbfModel::load(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path.string() + ": cannot open for reading");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(path.string() + ": not valid JSON: " + e.what());
  }
  try {
    return from_json(j);
  } catch (const std::exception& e) {
    throw std::runtime_error(path.string() + ": not an RBF model: " + e.what());
  }
}

// ---------------------------------------------------------------------------------------------
// Report

nlohmann::json AccuracyReport::to_json() const {
  nlohmann::json j;
  j["n_points"] = n_points;
  j["r2"] = r2;
  j["rms"] = rms;
  j["rms_rel"] = rms_rel;
  j["max_abs_error"] = max_abs_error;
  j["loo_rms"] = loo_rms;
  j["loo_r2"] = loo_r2;
  j["loo_max_abs_error"] = loo_max_abs_error;
  j["shape"] = shape;
  j["scales"] = scales;
  j["ridge"] = ridge;
  j["condition_estimate"] = condition_estimate;
  j["criterion"] = criterion;
  j["criterion_value"] = criterion_value;
  j["evaluations"] = evaluations;
  j["fit_seconds"] = fit_seconds;
  j["warnings"] = warnings;
  j["points"] = {{"observed", to_vector(observed)},
                 {"fitted", to_vector(fitted)},
                 {"loo_predicted", to_vector(loo_predicted)}};
  return j;
}

std::string AccuracyReport::report() const {
  std::ostringstream s;
  s.precision(6);
  s << "RBF (multiquadric, linear tail) on " << n_points << " points\n"
    << "  shape c " << shape << ", ridge " << ridge << ", scales [";
  for (std::size_t j = 0; j < scales.size(); ++j) s << (j ? ", " : "") << scales[j];
  s << "]\n"
    << "  training: R2 " << r2 << ", RMS " << rms << " (" << 100.0 * rms_rel << "% of range), max " << max_abs_error << "\n"
    << "  leave-one-out: R2 " << loo_r2 << ", RMS " << loo_rms << ", max " << loo_max_abs_error << "\n"
    << "  criterion " << criterion << " " << criterion_value << " after " << evaluations << " evaluations, "
    << "condition " << condition_estimate << ", " << fit_seconds << " s\n";
  for (const auto& w : warnings) s << "  warning: " << w << "\n";
  return s.str();
}

}  // namespace prestretch::surrogate
