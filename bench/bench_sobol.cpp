// Sobol indices of the Ishigami function (a = 7, b = 0.1) against the closed form.
// Target: with <= 20,480 evaluations, the largest absolute error over all first and total indices
// <= 0.006 as the median over 10 seeds (OpenTURNS' best estimator at 20,000: ~0.015 first,
// ~0.021 total). Prints every seed for the default estimators (Janon first, Jansen total) and the
// median for the alternatives, so the choice of the default is visible.
//   bench_sobol [evaluations=20480] [seeds=10]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "doe/design.hpp"
#include "fe_backend/analytic.hpp"
#include "sensitivity/sobol.hpp"

namespace fb = prestretch::fe_backend;
namespace ps = prestretch::sensitivity;

namespace {
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
}  // namespace

int main(int argc, char** argv) {
  const int evaluations = argc > 1 ? std::atoi(argv[1]) : 20480;
  const int seeds = argc > 2 ? std::atoi(argv[2]) : 10;
  fb::AnalyticBackend ishigami(fb::parse_analytic_spec("ishigami"));
  const auto vars = ishigami.variables();
  const auto ref = fb::ishigami_indices();
  auto f = [&](const Eigen::MatrixXd& u) {
    const Eigen::MatrixXd x = prestretch::doe::to_physical(u, vars);
    Eigen::VectorXd y(x.rows());
    for (Eigen::Index i = 0; i < x.rows(); ++i) y[i] = ishigami.value(x.row(i).transpose());
    return y;
  };
  std::printf("Ishigami a=7 b=0.1, budget %d evaluations, %d seeds\n", evaluations, seeds);
  std::printf("reference S = %.4f %.4f %.4f   T = %.4f %.4f %.4f\n", ref.first[0], ref.first[1], ref.first[2],
              ref.total[0], ref.total[1], ref.total[2]);

  struct Variant {
    const char* label;
    ps::FirstOrderEstimator first;
    ps::TotalEstimator total;
  };
  const Variant variants[] = {{"janon / jansen (default)", ps::FirstOrderEstimator::janon, ps::TotalEstimator::jansen},
                              {"janon / janon", ps::FirstOrderEstimator::janon, ps::TotalEstimator::janon},
                              {"saltelli2010 / jansen", ps::FirstOrderEstimator::saltelli2010, ps::TotalEstimator::jansen}};
  for (const auto& v : variants) {
    std::vector<double> err_first, err_total, err_all;
    int used = 0;
    const auto t0 = std::chrono::steady_clock::now();
    for (int s = 1; s <= seeds; ++s) {
      ps::SobolOptions o;
      o.evaluations = evaluations;
      o.seed = static_cast<std::uint64_t>(s);
      o.first_estimator = v.first;
      o.total_estimator = v.total;
      const auto r = ps::sobol_indices(f, {"x1", "x2", "x3"}, o);
      used = r.evaluations;
      const double ef = (r.first - ref.first).cwiseAbs().maxCoeff();
      const double et = (r.total - ref.total).cwiseAbs().maxCoeff();
      err_first.push_back(ef);
      err_total.push_back(et);
      err_all.push_back(std::max(ef, et));
      if (&v == &variants[0])
        std::printf("  seed %2d: S = %.4f %.4f %+.4f  T = %.4f %.4f %.4f  max|err| first %.4f total %.4f all %.4f\n", s,
                    r.first[0], r.first[1], r.first[2], r.total[0], r.total[1], r.total[2], ef, et, std::max(ef, et));
    }
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("%-26s evaluations used %d: median max|err| first %.4f  total %.4f  all %.4f  (target <= 0.006)  "
                "%.3f s/seed\n",
                v.label, used, median(err_first), median(err_total), median(err_all), secs / seeds);
  }
  return 0;
}
