// bench_arm [coarse|medium|fine ...] [--prestretch an=..,...] [--pieces N] [--held] [--reuse]
//           [--max-hinge-step DEG] [--max-turn DEG] [--pt-decay D] [--crawl N] [--volumes nodal|patch] [--ls5-path]
//           [--no-predictor] [--quadratic] [--no-tables] [--pt-sticky] [--no-line-search-retry] [--search]
//           [--sequenced] [--exact-sections] [--follow MM] [--energy-ls ETA]
//           [--gravity-increments N] [--follow-past-elbow MM] [--stall-acceptance F]
//           [--moment-lever MM] [--verbose]
// One design point LS-1 ... LS-6 per mesh level (default: coarse, at the paper's optimal design
// an=0.41137, bi=0.1574, ba=0.35413, br=0.19412, tr=0.4252): the BLAS kernels, wall time, Newton
// iterations, FE solves, peak RSS, and the time per Newton iteration split into assembly,
// factorization and solve. Goals (issue 4): coarse <= 5 s on one core, medium <= 60 s, fine <= 1 h.
// --pieces N: activation changes in N pieces (ProtocolOptions::activation_pieces); --held: no
// free-hinge ramp first (ProtocolOptions::free_ramp = false); --reuse: factorizations reused as
// MINRES preconditioners (SolverOptions::reuse_factorization); --max-hinge-step DEG: the Newton
// steps' trust region on the elbow angle (SolverOptions::max_hinge_step; 0: off); --max-turn DEG:
// the turn budget per increment of a free-hinge solve (SolverOptions::max_turn_per_increment; 0:
// off); --pt-decay D:
// the pseudo-transient shift's decay per iteration (SolverOptions::pseudo_transient_decay);
// --crawl N: the pseudo-transient crawl test's window (SolverOptions::crawl_window; 0: off).
// --follow MM: following frames within MM of the forearm's attachments (ProtocolOptions::
// follow_length_mm; 0: off). --energy-ls ETA: the energy line search's tolerance
// (SolverOptions::energy_line_search; 0: off). --gravity-increments N: LS-3's initial increments
// (ProtocolOptions::gravity_increments; 4 as before 2026-12-21's change). --follow-past-elbow MM:
// ProtocolOptions::follow_past_elbow_mm (0: off, as before the evening of 2026-12-21).
// --stall-acceptance F: SolverOptions::stall_acceptance (0: off, as before 2026-12-21's last change).
// --moment-lever MM: SolverOptions::moment_lever (1: the moment's N·mm weighed as N, as before
// 2026-12-22).
// --volumes nodal|patch: the volume averaging (ProtocolOptions::volume_averaging). --ls5-path:
// LS-5 along its path from LS-4, not from LS-3's state (ProtocolOptions::ls5_from_ls3).
// --no-predictor: no tangent predictor for the first increment of a step that changes no
// activation (SolverOptions::tangent_predictor). --quadratic: the parabola through the last three
// equilibria as well as the secant (SolverOptions::quadratic_extrapolation). --no-tables: no scatter tables
// (SolverOptions::scatter_tables). --pt-sticky: SolverOptions::pseudo_transient_sticky.
// --no-line-search-retry: no line-search attempt after full Newton fails
// (SolverOptions::retry_other_strategy = false). --search: free-hinge steps by the angle search
// alone (ProtocolOptions::free_ramp and release_in_moment_mode off). --sequenced: mesh sequencing
// (run_protocol_sequenced): the protocol on the coarse mesh first, each step here by Newton from
// its equilibrium; the coarse run's time is in the protocol time. --exact-sections: the mesh of
// the level with ArmOptions::exact_sections (the coarse mesh of --sequenced stays plain, so
// `coarse --exact-sections --sequenced` sequences between two meshes of the same topology).
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "fe_backend/arm/arm_model.hpp"
#include "fe_backend/arm/protocol.hpp"
#include "fe_backend/fe/cholmod_solver.hpp"

using namespace prestretch;

int main(int argc, char** argv) {
  std::vector<std::string> levels;
  std::string pre = "an=0.41137,bi=0.1574,ba=0.35413,br=0.19412,tr=0.4252";
  std::string from;   // --from: start from this design point's step states (run_protocol_from)
  bool verbose = false, free_ramp = true, reuse = false;
  bool ls5_from_ls3 = arm::ProtocolOptions{}.ls5_from_ls3;
  bool predictor = arm::ProtocolOptions{}.solver.tangent_predictor;
  bool quadratic = arm::ProtocolOptions{}.solver.quadratic_extrapolation;
  bool tables = arm::ProtocolOptions{}.solver.scatter_tables;
  bool sticky = arm::ProtocolOptions{}.solver.pseudo_transient_sticky;
  bool line_search_retry = arm::ProtocolOptions{}.solver.retry_other_strategy, search_only = false;
  bool sequenced = false, exact_sections = false;
  fe::VolumeAveraging averaging = arm::ProtocolOptions{}.volume_averaging;
  int pieces = arm::ProtocolOptions{}.activation_pieces;
  double max_hinge_step_deg = arm::ProtocolOptions{}.solver.max_hinge_step * 180.0 / M_PI;
  double max_turn_deg = arm::ProtocolOptions{}.solver.max_turn_per_increment * 180.0 / M_PI;
  double pt_decay = arm::ProtocolOptions{}.solver.pseudo_transient_decay;
  int crawl_window = arm::ProtocolOptions{}.solver.crawl_window;
  double follow_mm = arm::ProtocolOptions{}.follow_length_mm;
  double follow_past_elbow_mm = arm::ProtocolOptions{}.follow_past_elbow_mm;
  bool regularize = arm::ProtocolOptions{}.solver.regularize_pivots;
  int max_regularized = arm::ProtocolOptions{}.solver.max_regularized_pivots;
  double energy_ls = arm::ProtocolOptions{}.solver.energy_line_search;
  double stall_acceptance = arm::ProtocolOptions{}.solver.stall_acceptance;
  double chord_below = arm::ProtocolOptions{}.solver.chord_below;
  double moment_lever = arm::ProtocolOptions{}.solver.moment_lever;
  int gravity_increments = arm::ProtocolOptions{}.gravity_increments;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--prestretch" && i + 1 < argc) pre = argv[++i];
    else if (a == "--from" && i + 1 < argc) from = argv[++i];
    else if (a == "--verbose") verbose = true;
    else if (a == "--pieces" && i + 1 < argc) pieces = std::atoi(argv[++i]);
    else if (a == "--held") free_ramp = false;
    else if (a == "--ls5-path") ls5_from_ls3 = false;
    else if (a == "--no-predictor") predictor = false;
    else if (a == "--quadratic") quadratic = true;
    else if (a == "--no-tables") tables = false;
    else if (a == "--pt-sticky") sticky = true;
    else if (a == "--no-line-search-retry") line_search_retry = false;
    else if (a == "--search") search_only = true;
    else if (a == "--sequenced") sequenced = true;
    else if (a == "--exact-sections") exact_sections = true;
    else if (a == "--reuse") reuse = true;
    else if (a == "--max-hinge-step" && i + 1 < argc) max_hinge_step_deg = std::atof(argv[++i]);
    else if (a == "--max-turn" && i + 1 < argc) max_turn_deg = std::atof(argv[++i]);
    else if (a == "--pt-decay" && i + 1 < argc) pt_decay = std::atof(argv[++i]);
    else if (a == "--crawl" && i + 1 < argc) crawl_window = std::atoi(argv[++i]);
    else if (a == "--follow" && i + 1 < argc) follow_mm = std::atof(argv[++i]);
    else if (a == "--energy-ls" && i + 1 < argc) energy_ls = std::atof(argv[++i]);
    else if (a == "--stall-acceptance" && i + 1 < argc) stall_acceptance = std::atof(argv[++i]);
    else if (a == "--chord" && i + 1 < argc) chord_below = std::atof(argv[++i]);
    else if (a == "--moment-lever" && i + 1 < argc) moment_lever = std::atof(argv[++i]);
    else if (a == "--gravity-increments" && i + 1 < argc) gravity_increments = std::atoi(argv[++i]);
    else if (a == "--follow-past-elbow" && i + 1 < argc) follow_past_elbow_mm = std::atof(argv[++i]);
    else if (a == "--regularized-pivots" && i + 1 < argc) {
      max_regularized = std::atoi(argv[++i]);
      regularize = max_regularized > 0;
    }
    else if (a == "--volumes" && i + 1 < argc) {
      const auto named = fe::parse_volume_averaging(argv[++i]);
      if (!named) {
        std::fprintf(stderr, "bench_arm: --volumes takes nodal or patch, not '%s'\n", argv[i]);
        return 2;
      }
      averaging = *named;
    }
    else levels.push_back(a);
  }
  if (levels.empty()) levels = {"coarse"};
  // The BLAS kernels set the factorization's speed, and their rounding the Newton path
  // (fe::blas_kernels).
  std::printf("bench_arm BLAS kernels %s\n", fe::blas_kernels().c_str());
  try {
    const arm::Prestretch p = arm::parse_prestretch(pre);
    for (const std::string& level : levels) {
      const auto t0 = std::chrono::steady_clock::now();
      arm::ArmOptions o;
      o.level = arm::parse_mesh_level(level);
      o.exact_sections = exact_sections;
      const arm::ArmModel model = arm::build_arm(o);
      const double build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      arm::ProtocolOptions po;
      po.solver.verbose = verbose;   // one line per increment on stderr
      po.activation_pieces = pieces;
      po.free_ramp = free_ramp;
      po.solver.reuse_factorization = reuse;
      po.solver.max_hinge_step = max_hinge_step_deg * M_PI / 180.0;
      po.solver.max_turn_per_increment = max_turn_deg * M_PI / 180.0;
      po.solver.pseudo_transient_decay = pt_decay;
      po.solver.crawl_window = crawl_window;
      po.follow_length_mm = follow_mm;
      po.follow_past_elbow_mm = follow_past_elbow_mm;
      po.solver.regularize_pivots = regularize;
      if (regularize) po.solver.max_regularized_pivots = max_regularized;
      po.solver.energy_line_search = energy_ls;
      po.solver.stall_acceptance = stall_acceptance;
      po.solver.chord_below = chord_below;
      po.solver.moment_lever = moment_lever;
      po.gravity_increments = gravity_increments;
      po.volume_averaging = averaging;
      po.ls5_from_ls3 = ls5_from_ls3;
      po.solver.tangent_predictor = predictor;
      po.solver.quadratic_extrapolation = quadratic;
      po.solver.scatter_tables = tables;
      po.solver.pseudo_transient_sticky = sticky;
      po.solver.retry_other_strategy = line_search_retry;
      if (search_only) po.free_ramp = po.release_in_moment_mode = false;
      arm::ArmModel coarse;
      if (sequenced) coarse = arm::build_arm(arm::ArmOptions{});
      // --from: the neighbour's protocol first (not timed in the lines below), then this point's
      // from its step states.
      arm::StepStates neighbour;
      if (!from.empty()) {
        const arm::ProtocolSummary n = arm::run_protocol(model, arm::parse_prestretch(from), po, "", &neighbour);
        std::printf("bench_arm %-6s neighbour %s: r %.4f  newton %d  protocol %.2f s  converged %s\n", level.c_str(),
                    from.c_str(), n.r, n.newton_iterations(), n.wall_seconds, n.converged ? "yes" : "NO");
        if (!n.converged) return 1;
      }
      const arm::ProtocolSummary s =
          sequenced ? arm::run_protocol_sequenced(model, coarse, p, po)
          : from.empty() ? arm::run_protocol(model, p, po)
                         : arm::run_protocol_from(model, p, neighbour, po);
      const int newton = s.newton_iterations();
      int solves = 0, factorizations = 0;
      double assembly = 0, factorization = 0, solve = 0;
      for (const auto& st : s.steps) {
        solves += st.angle_solves;
        assembly += st.assembly_seconds;
        factorization += st.factorization_seconds;
        solve += st.solve_seconds;
        factorizations += st.factorizations;
      }
      rusage ru{};
      getrusage(RUSAGE_SELF, &ru);
      std::printf("%s", s.report().c_str());
      std::printf("bench_arm %-6s tets %7d  equations %7d  build %.2f s  protocol %.2f s  newton %d  "
                  "FE solves %d  factorizations %d  converged %s  peak RSS %.1f MB\n",
                  level.c_str(), s.num_tets, s.num_equations, build_s, s.wall_seconds, newton, solves, factorizations,
                  s.converged ? "yes" : "NO", ru.ru_maxrss / 1024.0);
      // Where the time goes on this mesh (the coarse run of --sequenced apart); the rest of the
      // protocol time is contact search, penetration reports, insertion forces and the
      // bookkeeping between solves.
      const double per = 1.0 / std::max(1, newton);
      const double own_seconds = s.wall_seconds - s.coarse.wall_seconds;
      std::printf("bench_arm %-6s per Newton iteration: assembly %.4f s  factorization %.4f s  solve %.4f s  "
                  "other %.4f s (totals %.1f / %.1f / %.1f / %.1f s)\n",
                  level.c_str(), assembly * per, factorization * per, solve * per,
                  (own_seconds - assembly - factorization - solve) * per, assembly, factorization, solve,
                  own_seconds - assembly - factorization - solve);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_arm: %s\n", e.what());
    return 1;
  }
  return 0;
}
