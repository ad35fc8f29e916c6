// The whole Prestretch workflow on a function with known answers (the project's main job for now):
//   1. DOE      150-point maximin Latin hypercube over the Ishigami box [−π, π]³
//   2. backend  evaluate the analytic Ishigami function (a = 7, b = 0.1) at the design points
//   3. RBF      Hardy multiquadric fit, shape by Rippa's leave-one-out; accuracy on 20,000 test points
//   4. Sobol    first-order and total indices ON THE METAMODEL vs the analytic indices
//   5. SLSQP    calibrate toward a target value y = 5 on the metamodel, then verify the optimum with the
//               true function (the paper's F_SM vs F_FM, Table 6)
// Usage: prestretch_example_ishigami [--seed S] [--points N] [--target T]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

#include "doe/sampling.hpp"
#include "doe/sobol_sequence.hpp"
#include "fe_backend/analytic.hpp"
#include "optimizer/slsqp.hpp"
#include "sensitivity/sobol.hpp"
#include "surrogate/rbf.hpp"

using namespace prestretch;

namespace {
double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

int main(int argc, char** argv) {
  std::uint64_t seed = 1;
  int points = 150;
  double target = 5.0;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--seed")) seed = std::strtoull(argv[i + 1], nullptr, 10);
    else if (!std::strcmp(argv[i], "--points")) points = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--target")) target = std::atof(argv[i + 1]);
    else {
      std::fprintf(stderr, "usage: %s [--seed S] [--points N] [--target T]\n", argv[0]);
      return 2;
    }
  }
  try {
    fe_backend::AnalyticBackend ishigami(fe_backend::parse_analytic_spec("ishigami"));
    const auto vars = ishigami.variables();
    const auto names = doe::names(vars);
    const int d = static_cast<int>(vars.size());
    auto truth = [&](const Eigen::MatrixXd& X) {
      Eigen::VectorXd y(X.rows());
      for (Eigen::Index i = 0; i < X.rows(); ++i) y[i] = ishigami.value(X.row(i).transpose());
      return y;
    };

    // 1. DOE
    auto t0 = std::chrono::steady_clock::now();
    doe::Options dopt;
    dopt.method = doe::Method::maximin_lhs;
    dopt.points = points;
    dopt.seed = seed;
    // A fixed iteration budget (not the wall-clock cap) ends the search, so the run is reproducible.
    dopt.max_iterations = 150;
    dopt.time_limit_seconds = 60;
    doe::Summary dsum;
    const Eigen::MatrixXd U = doe::generate(d, dopt, &dsum);
    const Eigen::MatrixXd X = doe::to_physical(U, vars);
    std::printf("[1] DOE: maximin-lhs, %d points x %d variables, min distance (unit cube) %.4f, %d iterations%s, %.2f s\n",
                points, d, dsum.metrics.min_distance, dsum.iterations,
                dsum.time_limit_reached ? " (time limit reached: not reproducible)" : "", seconds_since(t0));

    // 2. Backend evaluations
    t0 = std::chrono::steady_clock::now();
    std::vector<fe_backend::NamedValues> pts(static_cast<std::size_t>(points));
    for (int i = 0; i < points; ++i)
      for (int j = 0; j < d; ++j) pts[static_cast<std::size_t>(i)][names[static_cast<std::size_t>(j)]] = X(i, j);
    const auto ev = ishigami.evaluate_batch(pts);
    Eigen::VectorXd y(points);
    for (int i = 0; i < points; ++i) y[i] = ev[static_cast<std::size_t>(i)].responses.at("y");
    std::printf("[2] backend %s: %d evaluations, y in [%.3f, %.3f], %.3f s\n", ishigami.name().c_str(), points,
                y.minCoeff(), y.maxCoeff(), seconds_since(t0));

    // 3. RBF fit
    t0 = std::chrono::steady_clock::now();
    surrogate::RbfOptions ropt;
    ropt.anisotropic = true;  // x3 enters only through b x3⁴ sin x1: per-variable scales help
    surrogate::AccuracyReport acc;
    const auto model = surrogate::fit_rbf(X, y, vars, "y", ropt, &acc);
    const Eigen::MatrixXd T = doe::to_physical(doe::sobol_sequence(20000, d, true, seed + 100), vars);
    const Eigen::VectorXd yt = truth(T), yp = model.predict(T);
    const double r2_test = 1.0 - (yp - yt).squaredNorm() / (yt.array() - yt.mean()).square().sum();
    std::printf("[3] RBF: shape c = %.4g, LOO R^2 = %.4f, LOO RMS = %.4f, test R^2 (20,000 points) = %.4f, %.2f s\n",
                acc.shape, acc.loo_r2, acc.loo_rms, r2_test, seconds_since(t0));

    // 4. Sobol on the metamodel
    t0 = std::chrono::steady_clock::now();
    sensitivity::SobolOptions sopt;
    sopt.evaluations = 20480;
    sopt.seed = seed;
    sopt.bootstrap = 200;
    const auto idx = sensitivity::sobol_indices(
        [&](const Eigen::MatrixXd& u) { return Eigen::VectorXd(model.predict(doe::to_physical(u, vars))); }, names,
        sopt);
    const auto ref = fe_backend::ishigami_indices();
    std::printf("[4] Sobol on the metamodel (%d evaluations of the RBF, %.2f s) vs analytic:\n", idx.evaluations,
                seconds_since(t0));
    std::printf("      var   first  [95%% CI]           analytic   total  [95%% CI]           analytic\n");
    double worst = 0.0;
    for (int i = 0; i < d; ++i) {
      std::printf("      %-4s %7.4f [%7.4f, %7.4f]  %7.4f   %7.4f [%7.4f, %7.4f]  %7.4f\n", names[i].c_str(), idx.first[i],
                  idx.first_ci(i, 0), idx.first_ci(i, 1), ref.first[i], idx.total[i], idx.total_ci(i, 0),
                  idx.total_ci(i, 1), ref.total[i]);
      worst = std::max({worst, std::abs(idx.first[i] - ref.first[i]), std::abs(idx.total[i] - ref.total[i])});
    }
    std::printf("      largest |metamodel index - analytic| = %.4f (metamodel error, not sampling error)\n", worst);

    // 5. SLSQP toward the target on the metamodel, verified with the true function
    t0 = std::chrono::steady_clock::now();
    optimizer::Problem prob;
    prob.variables = vars;
    prob.responses = {"y"};
    prob.evaluate = [&](const Eigen::VectorXd& x, Eigen::VectorXd& v, Eigen::MatrixXd* J) {
      v = Eigen::VectorXd::Constant(1, model.predict(x));
      if (J) *J = model.gradient(x).transpose();
    };
    prob.evaluate_many = [&](const Eigen::MatrixXd& P) { return Eigen::MatrixXd(model.predict(P)); };
    optimizer::OptimizeOptions oopt;
    oopt.seed = seed;
    oopt.starts = 8;
    oopt.tolerance = 1e-2;
    const auto opt = optimizer::optimize(prob, {{"y", target}}, {}, oopt);
    Eigen::VectorXd xbest(d);
    for (int j = 0; j < d; ++j) xbest[j] = opt.best.at(names[j]);
    const double f_true = std::abs(ishigami.value(xbest) - target);
    std::printf("[5] SLSQP toward y = %g on the metamodel (%d starts, %zu distinct optima, %.2f s):\n", target,
                oopt.starts, opt.optima.size(), seconds_since(t0));
    std::printf("      best x = (%.4f, %.4f, %.4f): F_SM = %.2e (metamodel), F_FM = %.2e (true function)\n", xbest[0],
                xbest[1], xbest[2], opt.objective, f_true);
    std::printf("      near-optimal set (F_SM < %g): %d of %d sampled points\n", oopt.tolerance, opt.near_optimal.count,
                opt.near_optimal.samples);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "ishigami example: error: %s\n", e.what());
    return 1;
  }
}
