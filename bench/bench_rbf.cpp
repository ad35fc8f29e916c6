// Friedman #1 benchmark of the multiquadric RBF (issue 2 targets):
//   f(x) = 10 sin(pi x1 x2) + 20 (x3 - 0.5)^2 + 10 x4 + 5 x5 on [0,1]^5 (Friedman 1991),
//   150 maximin-LHS design points (doe::generate, seeds 1..5), R^2 on 20,000 uniform test points, fit time including tuning, time of
//   1e6 predictions on one core; isotropic and anisotropic.
// Targets: R^2 >= 0.9995 (scipy RBFInterpolator multiquadric at its best epsilon: 0.9993; a GP
// with ARD: 0.99999), fit <= 1 s, 1e6 predictions <= 1 s.
// Modes: isotropic; anisotropic; anisotropic with max_rounding 1e-6 (lets the tuning go closer to
// the flat limit at the price of ~1e-6 std rounding in predictions; the default is 1e-10).
// Usage: bench_rbf [points=150] [design seeds=5]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

#include "doe/design.hpp"
#include "doe/sampling.hpp"
#include "surrogate/rbf.hpp"

using namespace prestretch;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

double friedman(const double* x) {
  const double pi = 3.14159265358979323846;
  return 10.0 * std::sin(pi * x[0] * x[1]) + 20.0 * (x[2] - 0.5) * (x[2] - 0.5) + 10.0 * x[3] + 5.0 * x[4];
}

VectorXd evaluate(const MatrixXd& X) {
  VectorXd y(X.rows());
  for (Eigen::Index i = 0; i < X.rows(); ++i) {
    double x[5];
    for (int j = 0; j < 5; ++j) x[j] = X(i, j);
    y[i] = friedman(x);
  }
  return y;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  const int points = argc > 1 ? std::atoi(argv[1]) : 150;
  const int seeds = argc > 2 ? std::atoi(argv[2]) : 5;
  std::vector<doe::Variable> vars;
  for (int j = 0; j < 5; ++j) vars.push_back({"x" + std::to_string(j + 1), 0.0, 1.0});

  std::mt19937_64 rng(20260101);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  MatrixXd Xt(20000, 5);
  for (Eigen::Index i = 0; i < Xt.rows(); ++i)
    for (int j = 0; j < 5; ++j) Xt(i, j) = u(rng);
  const VectorXd yt = evaluate(Xt);
  const double sst = (yt.array() - yt.mean()).square().sum();

  MatrixXd Xp(1000000, 5);
  for (Eigen::Index i = 0; i < Xp.rows(); ++i)
    for (int j = 0; j < 5; ++j) Xp(i, j) = u(rng);

  std::vector<MatrixXd> designs;
  double design_seconds = 0.0;
  for (int seed = 1; seed <= seeds; ++seed) {
    doe::Options doe_options;
    doe_options.method = doe::Method::maximin_lhs;
    doe_options.points = points;
    doe_options.seed = static_cast<std::uint64_t>(seed);
    const auto t0 = std::chrono::steady_clock::now();
    designs.push_back(doe::generate(5, doe_options));
    design_seconds += seconds_since(t0);
  }
  std::printf("Friedman #1, %d maximin-LHS points in [0,1]^5 (%.2f s per design, not in the fit time), "
              "R2 on 20000 uniform test points\n", points, design_seconds / seeds);
  std::printf("%-12s %5s %10s %10s %9s %9s %6s %9s  %s\n", "mode", "seed", "R2_test", "LOO_R2", "fit_s",
              "1e6pred_s", "evals", "shape", "scales");
  for (int mode = 0; mode < 3; ++mode) {
    const bool aniso = mode > 0;
    const char* label = mode == 0 ? "isotropic" : mode == 1 ? "anisotropic" : "aniso-1e-6";
    std::vector<double> r2s, fits;
    double predict_seconds = 0.0;
    for (int seed = 1; seed <= seeds; ++seed) {
      const MatrixXd& X = designs[static_cast<std::size_t>(seed - 1)];
      const VectorXd y = evaluate(X);
      surrogate::RbfOptions options;
      options.anisotropic = aniso;
      if (mode == 2) options.max_rounding = 1e-6;
      surrogate::AccuracyReport report;
      auto t0 = std::chrono::steady_clock::now();
      const auto model = surrogate::fit_rbf(X, y, vars, "f", options, &report);
      const double fit = seconds_since(t0);
      const double r2 = 1.0 - (model.predict(Xt) - yt).squaredNorm() / sst;
      if (seed == 1) {
        t0 = std::chrono::steady_clock::now();
        const VectorXd p = model.predict(Xp);
        predict_seconds = seconds_since(t0);
        if (!std::isfinite(p.sum())) std::printf("non-finite prediction\n");
      }
      r2s.push_back(r2);
      fits.push_back(fit);
      std::printf("%-12s %5d %10.6f %10.6f %9.3f %9s %6d %9.4g  [", label, seed, r2,
                  report.loo_r2, fit, seed == 1 ? std::to_string(predict_seconds).substr(0, 6).c_str() : "-",
                  report.evaluations, report.shape);
      for (std::size_t j = 0; j < report.scales.size(); ++j) std::printf("%s%.3g", j ? " " : "", report.scales[j]);
      std::printf("]%s\n", report.warnings.empty() ? "" : (" warning: " + report.warnings[0]).c_str());
    }
    std::sort(r2s.begin(), r2s.end());
    std::sort(fits.begin(), fits.end());
    std::printf("%-12s median R2 %.6f (min %.6f), median fit %.3f s (max %.3f s), 1e6 predictions %.3f s\n",
                label, r2s[r2s.size() / 2], r2s.front(), fits[fits.size() / 2],
                fits.back(), predict_seconds);
  }
  std::printf("targets: R2 >= 0.9995 (scipy multiquadric best epsilon 0.9993, GP-ARD 0.99999), "
              "fit <= 1 s, 1e6 predictions <= 1 s\n");
  return 0;
}
