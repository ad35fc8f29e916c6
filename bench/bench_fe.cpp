// bench_fe: the spindle muscle under a 10-increment activation ramp (belly fibres pre-stretched by
// 0.1, then α 0 -> 1), at several mesh sizes. Prints, per size, the time per Newton iteration split
// into assembly / factorization / solve, Newton iterations per increment, the whole solve time and
// the peak resident memory (VmHWM).
//   bench_fe                  5k, 50k and 200k tets
//   bench_fe 5000 50000       chosen target tet counts
//   bench_fe --isotonic ...   the insertion free (default: both tendon ends held, isometric)
//   bench_fe --reuse ...      reuse factorizations as MINRES preconditioners
//                             (SolverOptions::reuse_factorization)
//   bench_fe --no-predictor ...  no tangent predictor (SolverOptions::tangent_predictor; the
//                             activation ramp does not use it, the pre-stretch increment does)
//   bench_fe --no-secant ...  each increment from the last equilibrium (SolverOptions::extrapolate)
//   bench_fe --no-retry-from-last ...  a failed Newton attempt from the secant prediction is not
//                             repeated from the last equilibrium
//                             (SolverOptions::retry_from_last_equilibrium)
//   bench_fe --secant-attempt N ...  that start's iteration budget before the retry
//                             (SolverOptions::secant_attempt_iterations; 0: max_newton_iterations)
//   bench_fe --no-tables ...  every tangent entry searched in its column, no scatter tables
//                             (SolverOptions::scatter_tables; the same tangent bit for bit)
//   bench_fe --pt-decay D ... the pseudo-transient shift's decay per iteration
//                             (SolverOptions::pseudo_transient_decay)
//   bench_fe --crawl N ...    the pseudo-transient crawl test's window
//                             (SolverOptions::crawl_window; 0: off)
//   bench_fe --chord F ...    chord steps below F times the tolerance
//                             (SolverOptions::chord_below; 0: off)
//   bench_fe --volumes nodal|patch ...  the volume averaging (Problem::volume_averaging; default
//                             patch)
//   bench_fe --forcing F ...  the inexact Newton forcing term's largest value
//                             (SolverOptions::forcing_max; 0: exact linear solves)
//   bench_fe --shifted-after N ...  after an indefinite tangent, factor N more shifted without a
//                             plain attempt (SolverOptions::shifted_after_indefinite)
//   bench_fe --threads N ...  assembly threads (SolverOptions::assembly_threads; 0: one per core)
//   bench_fe --profile fusiform|kept-belly ...  the spindle's section (SpindleProfile; default
//                             kept-belly)
//   BENCH_FE_VERBOSE=1 bench_fe ...   also one line per increment on stderr
// The default spindle's belly keeps its section between the transition zones, as the elbow
// model's muscles do. With the fusiform profile, isometric (both ends held): the wide belly pulls
// its narrow ends onto the descending limb of the active force–length curve (λ_s up to 1.55 at
// 25k tets), where the fibre law loses stability (docs/fe.md §8); the ends then snap, in a
// mesh-dependent way. Isotonic (insertion free): the belly shortens by about 13% (λ_s 0.93–0.97,
// the ascending limb), under active compression of the matrix.
#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include "fe_backend/fe/solver.hpp"

using namespace prestretch::fe;

namespace {

double cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + 1e-6 * u.ru_utime.tv_usec + u.ru_stime.tv_sec + 1e-6 * u.ru_stime.tv_usec;
}

long peak_rss_kb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::atol(line.c_str() + 6);
  return -1;
}

Problem spindle_problem(double refinement, SpindleProfile profile, bool isometric) {
  Problem p;
  SpindleOptions o;
  o.refinement = refinement;
  o.profile = profile;
  p.mesh = spindle_mesh(o);
  for (const std::string& name : p.mesh.region_names) {
    RegionSetup r;
    r.name = name;
    r.material = name.rfind("tendon", 0) == 0       ? MaterialParameters::tendon()
                 : name.rfind("transition", 0) == 0 ? MaterialParameters::transition()
                                                    : MaterialParameters::muscle();
    r.fibre = Eigen::Vector3d::UnitZ();
    p.regions.push_back(r);
  }
  DirichletCondition origin, insertion;
  origin.node_set = "origin";
  insertion.node_set = "insertion";
  p.dirichlet = {origin};
  if (isometric) p.dirichlet.push_back(insertion);
  LoadStep pre;
  pre.name = "prestretch";
  pre.fibre["belly"] = FibreLoad{0.1, 0.0};
  pre.increments = 1;
  LoadStep act;
  act.name = "activate";
  act.fibre["belly"] = FibreLoad{0.1, 1.0};
  act.increments = 10;
  p.steps = {pre, act};
  return p;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<double> targets;
  bool isometric = true, reuse = false;
  bool predictor = SolverOptions{}.tangent_predictor, tables = SolverOptions{}.scatter_tables;
  VolumeAveraging averaging = Problem{}.volume_averaging;
  SpindleProfile profile = SpindleProfile::kept_belly;
  bool secant = SolverOptions{}.extrapolate;
  bool retry_from_last = SolverOptions{}.retry_from_last_equilibrium;
  int secant_attempt = SolverOptions{}.secant_attempt_iterations;
  double pt_decay = SolverOptions{}.pseudo_transient_decay;
  int crawl_window = SolverOptions{}.crawl_window;
  double chord_below = SolverOptions{}.chord_below;
  double forcing_max = SolverOptions{}.forcing_max;
  int shifted_after = SolverOptions{}.shifted_after_indefinite;
  int assembly_threads = SolverOptions{}.assembly_threads;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--isotonic") {
      isometric = false;
      continue;
    }
    if (std::string(argv[i]) == "--reuse") {
      reuse = true;
      continue;
    }
    if (std::string(argv[i]) == "--no-predictor") {
      predictor = false;
      continue;
    }
    if (std::string(argv[i]) == "--no-secant") {
      secant = false;
      continue;
    }
    if (std::string(argv[i]) == "--no-retry-from-last") {
      retry_from_last = false;
      continue;
    }
    if (std::string(argv[i]) == "--no-tables") {
      tables = false;
      continue;
    }
    if (std::string(argv[i]) == "--profile" && i + 1 < argc) {
      const auto named = parse_spindle_profile(argv[++i]);
      if (!named) {
        std::fprintf(stderr, "bench_fe: --profile takes fusiform or kept-belly, not '%s'\n", argv[i]);
        return 2;
      }
      profile = *named;
      continue;
    }
    if (std::string(argv[i]) == "--volumes" && i + 1 < argc) {
      const auto named = parse_volume_averaging(argv[++i]);
      if (!named) {
        std::fprintf(stderr, "bench_fe: --volumes takes nodal or patch, not '%s'\n", argv[i]);
        return 2;
      }
      averaging = *named;
      continue;
    }
    if (std::string(argv[i]) == "--secant-attempt" && i + 1 < argc) {
      secant_attempt = std::atoi(argv[++i]);
      continue;
    }
    if (std::string(argv[i]) == "--pt-decay" && i + 1 < argc) {
      pt_decay = std::atof(argv[++i]);
      continue;
    }
    if (std::string(argv[i]) == "--chord" && i + 1 < argc) {
      chord_below = std::atof(argv[++i]);
      continue;
    }
    if (std::string(argv[i]) == "--crawl" && i + 1 < argc) {
      crawl_window = std::atoi(argv[++i]);
      continue;
    }
    if (std::string(argv[i]) == "--forcing" && i + 1 < argc) {
      forcing_max = std::atof(argv[++i]);
      continue;
    }
    if (std::string(argv[i]) == "--shifted-after" && i + 1 < argc) {
      shifted_after = std::atoi(argv[++i]);
      continue;
    }
    if (std::string(argv[i]) == "--threads" && i + 1 < argc) {
      assembly_threads = std::atoi(argv[++i]);
      continue;
    }
    const double n = std::atof(argv[i]);
    if (!(n >= 100)) {
      std::fprintf(stderr, "bench_fe: '%s' is not a tet count (>= 100), --isotonic, --reuse, --no-predictor, --no-secant, --no-retry-from-last, --no-tables, "
                   "--profile P, --secant-attempt N, --volumes V, --pt-decay D, --crawl N, --chord F, --forcing F, --shifted-after N or --threads N\n",
                   argv[i]);
      return 2;
    }
    targets.push_back(n);
  }
  if (targets.empty()) targets = {5000, 50000, 200000};
  std::printf("spindle (%s), %s, %s volumes%s\n", to_string(profile),
              isometric ? "isometric (both ends held)" : "isotonic (insertion free)",
              to_string(averaging), reuse ? ", factorizations reused" : "");
  std::printf("%9s %7s %8s %10s %6s %6s %8s %9s %9s %9s %6s %8s %8s\n", "tets", "nodes", "eqs",
              "nnz(K)", "incr", "newton", "it/incr", "asm s/it", "fac s/it", "sol s/it", "asm%",
              "total s", "VmHWM MB");
  for (double target : targets) {
    // The generator gives about 5k tets at refinement 1, growing like refinement³.
    double refinement = std::cbrt(target / 5000.0);
    Problem p = spindle_problem(refinement, profile, isometric);
    for (int k = 0; k < 3; ++k) {   // calibrate to the target count
      refinement *= std::cbrt(target / p.mesh.num_tets());
      p = spindle_problem(refinement, profile, isometric);
    }
    // The section has 3·refinement rings, a whole number: of the neighbouring ring counts, take
    // the one whose tet count is nearest the target (by ratio).
    const long rings = std::lround(3.0 * refinement);
    double best = std::abs(std::log(p.mesh.num_tets() / target));
    for (const long m : {rings - 1, rings + 1}) {
      if (m < 1) continue;
      Problem q = spindle_problem(m / 3.0, profile, isometric);
      const double miss = std::abs(std::log(q.mesh.num_tets() / target));
      if (miss < best) {
        best = miss;
        p = std::move(q);
      }
    }
    p.volume_averaging = averaging;
    SolverOptions options;
    options.growth_factor = 1.0;   // the ramp stays at its 10 increments
    options.reuse_factorization = reuse;
    options.tangent_predictor = predictor;
    options.scatter_tables = tables;
    options.extrapolate = secant;
    options.retry_from_last_equilibrium = retry_from_last;
    options.secant_attempt_iterations = secant_attempt;
    options.pseudo_transient_decay = pt_decay;
    options.crawl_window = crawl_window;
    options.chord_below = chord_below;
    options.forcing_max = forcing_max;
    options.shifted_after_indefinite = shifted_after;
    options.assembly_threads = assembly_threads;
    options.verbose = std::getenv("BENCH_FE_VERBOSE") != nullptr;   // one line per increment
    const auto t0 = std::chrono::steady_clock::now();
    const double cpu0 = cpu_seconds();
    const SolveSummary s = solve(p, options);
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const double cpu = cpu_seconds() - cpu0;
    const StepSummary& a = s.steps.back();
    int iterations = 0, increments = 0;
    double asm_s = 0, fac_s = 0, sol_s = 0;
    for (const StepSummary& st : s.steps) {
      iterations += st.newton_iterations;
      increments += st.increments;
      asm_s += st.assembly_seconds;
      fac_s += st.factorization_seconds;
      sol_s += st.solve_seconds;
    }
    const double it = std::max(1, iterations);
    std::printf("%9d %7d %8d %10ld %6d %6d %8.2f %9.3f %9.3f %9.3f %6.1f %8.2f %8.1f%s\n",
                s.num_tets, s.num_nodes, s.num_equations, s.matrix_nonzeros, increments, iterations,
                static_cast<double>(iterations) / std::max(1, increments), asm_s / it, fac_s / it,
                sol_s / it, 100.0 * asm_s / std::max(1e-12, asm_s + fac_s + sol_s), total,
                peak_rss_kb() / 1024.0, s.converged ? "" : "  NOT CONVERGED");
    if (!s.converged) std::printf("  %s\n", s.message.c_str());
    std::printf("  activation step: %d increments, %d Newton iterations, max |u| %.3f mm, %d of %d "
                "factorizations were indefinite (shifted Cholesky, %ld MINRES iterations, %d damped steps), %d "
                "tangents solved with an older factor, %d increments needed pseudo-transient continuation; nnz(L) %.1f M; process CPU time "
                "%.2f s (wall %.2f s)\n",
                a.increments, a.newton_iterations, a.max_displacement, a.fallback_factorizations,
                a.factorizations, a.minres_iterations, a.damped_steps, a.reused_factors,
                a.pseudo_transient_increments,
                s.factor_nonzeros / 1e6, cpu, total);
    std::fflush(stdout);
  }
  return 0;
}
