// bench_doe: 150 points x 5 variables. maximin-lhs (ESE on phi_p, then the maximin phase)
// against plain LHS and scrambled Sobol', all measured in the unit cube; medians over seeds.
// Target (issue 2): maximin-lhs min distance >= 0.40 within 5 s on one core.
// Peers, same machine class: OpenTURNS SimulatedAnnealingLHS 0.372 in 2 s, scipy LHS
// (random-cd) 0.184, scrambled Sobol' 0.191.
//
//   bench_doe [seeds = 5]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include "doe/metrics.hpp"
#include "doe/sampling.hpp"

namespace doe = prestretch::doe;

namespace {

struct Row {
  double min_distance, phi_p, cd2, wall, cpu;
};

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const auto n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

void run(const std::string& label, doe::Options o, int seeds) {
  std::vector<double> dmin, phi, cd2, wall, cpu;
  int limited = 0;
  for (int s = 1; s <= seeds; ++s) {
    o.seed = static_cast<std::uint64_t>(s);
    doe::Summary summary;
    const auto c0 = std::clock();
    const auto t0 = std::chrono::steady_clock::now();
    const auto x = doe::generate(5, o, &summary);
    limited += summary.time_limit_reached;
    const double w = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double c = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    const auto m = doe::design_metrics(x, 50);
    std::printf("  %-22s seed %d  min_distance %.4f  phi_p %.4f  cd2 %.4f  %.2f s wall  %.2f s cpu\n", label.c_str(), s,
                m.min_distance, m.phi_p, m.cd2, w, c);
    dmin.push_back(m.min_distance), phi.push_back(m.phi_p), cd2.push_back(m.cd2), wall.push_back(w), cpu.push_back(c);
  }
  std::printf("%-24s median   min_distance %.4f  phi_p %.4f  cd2 %.4f  %.2f s wall  %.2f s cpu  (worst min_distance %.4f)\n",
              label.c_str(), median(dmin), median(phi), median(cd2), median(wall), median(cpu),
              *std::min_element(dmin.begin(), dmin.end()));
  std::printf("%-24s %d of %d runs stopped by the %.0f s wall-clock limit (a loaded machine)\n\n", "", limited, seeds,
              o.time_limit_seconds);
}

}  // namespace

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::max(1, std::atoi(argv[1])) : 5;
  std::printf("bench_doe: 150 points x 5 variables, unit cube, p = 50, %d seeds\n\n", seeds);
  doe::Options o;
  o.points = 150;
  o.method = doe::Method::maximin_lhs;
  o.time_limit_seconds = 5;
  run("maximin-lhs", o, seeds);
  o.maximin_polish = false;
  run("maximin-lhs (ESE only)", o, seeds);
  o.maximin_polish = true;
  o.max_iterations = 200;  // a third of the default budget
  run("maximin-lhs 200 iter", o, seeds);
  doe::Options lhs;
  lhs.points = 150;
  lhs.method = doe::Method::lhs;
  run("lhs", lhs, seeds);
  doe::Options sobol = lhs;
  sobol.method = doe::Method::sobol;
  run("sobol (scrambled)", sobol, seeds);
  std::printf("target: maximin-lhs min_distance >= 0.40 within 5 s (OpenTURNS SimulatedAnnealingLHS 0.372 in 2 s;\n"
              "scipy LHS random-cd 0.184; scrambled Sobol' 0.191)\n");
  return 0;
}
